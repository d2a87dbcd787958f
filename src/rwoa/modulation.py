"""Modulation of a dynamical system around N moving convex obstacles (paper Eq 3, 7-11).

The end effector's velocity is (Eq 3)

    x_dot = M(x) (f(x) - s(x)) + s(x) [+ e(x) inside a margin, see below]

with ``M`` the ordered product of one modulation matrix per obstacle (Eq 10) and ``s`` the
net velocity shift of the moving obstacles (Eq 11). How we read the paper (design.md §3):

* **Closed-form matrix (Eq 7-8).** One obstacle's matrix is
  ``M_k = lambda_t I + (lambda_r - lambda_t) n n^T`` with ``n`` the unit normal of Eq 6.
  It equals the printed ``E D E^-1`` wherever the printed basis is invertible and is
  defined where it is not (``n_1 = 0``, e.g. straight above an obstacle).
* **Eigenvalues (Eq 8), as in [14]:** ``lambda_r = 1 - a``, ``lambda_t = 1 + a`` with
  ``a = omega / Gamma^(1/sigma)``: the weight ``omega`` of Eq 9 scales *all* eigenvalues.
* **Tail effect (Eq 8).** ``lambda_r = 1`` when the velocity that is being modulated,
  ``u = f - s`` (the DS velocity relative to the net shift of Eq 11), does not approach
  the obstacle: ``n^T u >= 0``. On a margin surface ``s`` is that obstacle's surface
  point velocity, so this is the relative-velocity test of design.md.
* **Weights (Eq 9)** are the printed product; ``omega = 1`` for a single obstacle.
* **Velocity shift (Eq 11)** sums over the N obstacles the velocity of each obstacle's
  material point at ``x``, ``v_k + w_k x (x - c_k)``, weighted by
  ``exp(-(Gamma_k - 1) / rho_k) omega_k``.
* **Margin (Eq 8).** Every ``Gamma`` and normal is evaluated on ``x~ / eta``
  (:meth:`rwoa.Obstacle.gamma` with ``with_margin=True``).

On or inside a margin-scaled surface (``Gamma_k <= 1``, which Eq 8-9 do not cover):

* the obstacle with the smallest ``Gamma`` (the first on ties) gets weight 1, all others
  0 (the limit of Eq 9 on a surface);
* ``Gamma`` is clamped to 1 in the eigenvalues and in the smoothing term of Eq 11, so the
  matrix keeps its surface value (normal component removed when approaching, tangential
  component doubled) and the shift is that obstacle's surface point velocity;
* an outward *escape velocity* ``e = delta * max(|u|, escape_speed) n`` is added, with
  ``delta = 1 - Gamma^(1/sigma)``: 0 on the surface (so the output is continuous there),
  1 at the center. The output's normal velocity relative to the obstacle's material point
  is then ``max(n^T u, 0) + delta * max(|u|, escape_speed) > 0``, and
  ``|x_dot - v_point| <= 3 |u| + escape_speed``;
* at the exact center, where the normal is undefined, ``n`` is the obstacle's shortest
  (margin-scaled) axis, the shortest way out.

Two implementations follow these rules and are tested against each other:

* compiled kernels (:mod:`rwoa._kernels`, numba) that loop over the obstacles with scalar
  math, for :func:`modulated_velocity` (every control step) and
  :func:`modulated_velocity_batch`. They take the obstacles as one ``(N, 29)`` array, a
  row per snapshot (``rwoa.Obstacle.kernel_row``, built with the snapshot), so a list of
  snapshots is packed by one array call. They compile on first use (seconds; then
  cached on disk, so later processes load them in a fraction of a second): call
  :func:`modulated_velocity` once before a real-time loop starts.
* the vectorized numpy reference over points (``_reference_evaluation``), which gives
  every term of Eq 3 (:func:`modulation_terms`, :func:`velocity_shift`,
  :func:`obstacle_weights`).

Pass either a sequence of :class:`rwoa.Obstacle` snapshots or their
:class:`PackedObstacles` (:func:`pack_obstacles`, which also builds the reference's
arrays). Points are ``(..., 3)`` arrays, batch axes first.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from rwoa import _kernels, _layout
from rwoa._kernels import modulate_point
from rwoa._validate import finite_array, nonnegative_scalar, points
from rwoa.errors import InvalidInput
from rwoa.obstacles import Obstacle

DEFAULT_ESCAPE_SPEED = 0.1
"""Default floor [m/s] of the escape speed inside a margin (see the module docstring)."""

_GAMMA_MAX = _kernels.GAMMA_MAX  # Gamma is clamped here far away (Eq 9 never meets inf / inf)
_CHUNK_ELEMENTS = 1 << 18  # points x obstacles per chunk of the vectorized reference


# --- packing ----------------------------------------------------------------------------


class PackedObstacles(NamedTuple):
    """N obstacle snapshots stacked into arrays; build once per control step with
    :func:`pack_obstacles` and pass to every function of this module.

    ``parameters`` holds everything (the kernels' input); the other fields are views of it
    or derived from it for the vectorized reference, and hold no other information.
    """

    parameters: np.ndarray  # (N, 29) one Obstacle.kernel_row per obstacle (rwoa._kernels)
    centers: np.ndarray  # (N, 3) [m], world frame
    rotations: np.ndarray  # (N, 3, 3) world <- obstacle
    scaled_axes: np.ndarray  # (N, 3) [m] eta * a: semi-axes of the margin surface Gamma = 1
    powers: np.ndarray  # (N, 3) int, p_i of Eq 5
    linear_velocities: np.ndarray  # (N, 3) [m/s] (Eq 11, ^L xi_c)
    angular_velocities: np.ndarray  # (N, 3) [rad/s], world frame (Eq 11, ^R xi_c)
    reactivity: np.ndarray  # (N,) sigma (Eq 8)
    smoothing: np.ndarray  # (N,) rho (Eq 11)
    any_moving: bool  # some obstacle has a non-zero velocity
    to_unit: np.ndarray  # (N, 3, 3) R diag(1 / (eta a)): u = x~ / (eta a) = (x - c) @ to_unit
    gradient: np.ndarray  # (N, 3, 3) R diag(2 p / (eta a)): Eq 6 normal = gradient @ u^(2p-1)
    power_rows: tuple[tuple[int, np.ndarray], ...]  # (p, rows i * N + k of u with p_ki = p > 1)
    twists: np.ndarray | None  # (N, 9) [v | w | w x c]; None when nothing moves
    unit_reactivity: bool  # every sigma = 1
    neg_inv_reactivity: np.ndarray  # (N,) -1 / sigma
    neg_inv_smoothing: np.ndarray  # (N,) -1 / rho


def _pack_arrays(parameters: np.ndarray) -> PackedObstacles:
    """Derive the reference's arrays from the (N, 29) rows."""
    n = len(parameters)
    centers = parameters[:, _layout.CENTER : _layout.CENTER + 3]
    rotations = parameters[:, _layout.ROTATION : _layout.ROTATION + 9].reshape(n, 3, 3)
    linear_velocities = parameters[:, _layout.LINEAR_VELOCITY : _layout.LINEAR_VELOCITY + 3]
    angular_velocities = parameters[:, _layout.ANGULAR_VELOCITY : _layout.ANGULAR_VELOCITY + 3]
    scaled_axes = parameters[:, _layout.SCALED_AXES : _layout.SCALED_AXES + 3]
    powers = parameters[:, _layout.POWERS : _layout.POWERS + 3].astype(int)
    reactivity = parameters[:, _layout.REACTIVITY]
    smoothing = parameters[:, _layout.SMOOTHING]
    inv_axes = 1.0 / scaled_axes  # (N, 3)
    twice_powers = 2.0 * powers
    row_powers = powers.T.ravel().tolist()  # component-major: row i * N + k
    rows_of: dict[int, list[int]] = {}
    for row, power in enumerate(row_powers):
        if power > 1:
            rows_of.setdefault(power, []).append(row)
    any_moving = bool(linear_velocities.any() or angular_velocities.any())
    twists = None
    if any_moving:
        w_cross_c = [
            (wy * cz - wz * cy, wz * cx - wx * cz, wx * cy - wy * cx)
            for (wx, wy, wz), (cx, cy, cz) in zip(
                angular_velocities.tolist(), centers.tolist(), strict=True
            )
        ]
        twists = np.concatenate([linear_velocities, angular_velocities, w_cross_c], axis=1)
    sigmas = reactivity.tolist()
    return PackedObstacles(
        parameters=parameters,
        centers=centers,
        rotations=rotations,
        scaled_axes=scaled_axes,
        powers=powers,
        linear_velocities=linear_velocities,
        angular_velocities=angular_velocities,
        reactivity=reactivity,
        smoothing=smoothing,
        any_moving=any_moving,
        to_unit=rotations * inv_axes[:, None, :],
        gradient=rotations * (twice_powers * inv_axes)[:, None, :],
        power_rows=tuple((power, np.array(rows)) for power, rows in sorted(rows_of.items())),
        twists=twists,
        unit_reactivity=all(sigma == 1.0 for sigma in sigmas),
        neg_inv_reactivity=np.array([-1.0 / sigma for sigma in sigmas]),
        neg_inv_smoothing=np.array([-1.0 / rho for rho in smoothing.tolist()]),
    )


def _stack_rows(obstacles: Sequence[Obstacle]) -> np.ndarray:
    """(N, 29) read-only parameter rows of snapshots that are known to be rwoa.Obstacle.

    The rows are joined as bytes: one C call, several times faster than np.array or
    np.concatenate on a list of small arrays. Read-only, like every parameter array given
    to the kernels (one compiled specialization).
    """
    if not obstacles:
        return _NO_PARAMETERS
    rows = [o.kernel_row for o in obstacles]  # (29,) C-contiguous float64 each
    joined = b"".join(rows)  # type: ignore[arg-type]  # ndarrays are buffers
    return np.frombuffer(joined).reshape(len(obstacles), _layout.ROW_SIZE)


_NO_PARAMETERS = np.zeros((0, _layout.ROW_SIZE))
_NO_PARAMETERS.flags.writeable = False


def _checked_obstacles(obstacles) -> tuple[Obstacle, ...]:
    if isinstance(obstacles, Obstacle):
        raise InvalidInput("obstacles", obstacles, "a sequence of rwoa.Obstacle (not one)")
    try:
        obstacles = tuple(obstacles)
    except TypeError as exc:
        raise InvalidInput("obstacles", obstacles, "a sequence of rwoa.Obstacle") from exc
    for obstacle in obstacles:
        if not isinstance(obstacle, Obstacle):
            raise InvalidInput("obstacles", obstacle, "rwoa.Obstacle snapshots")
    return obstacles


def obstacle_rows(obstacles: Sequence[Obstacle] | PackedObstacles) -> np.ndarray:
    """The kernels' (N, 29) input; for a list or tuple of snapshots a few C calls."""
    kind = type(obstacles)
    if kind is list or kind is tuple:
        rows = [o.kernel_row for o in obstacles if isinstance(o, Obstacle)]
        if rows and len(rows) == len(obstacles):
            joined = b"".join(rows)  # type: ignore[arg-type]  # as in _stack_rows
            return np.frombuffer(joined).reshape(len(rows), _layout.ROW_SIZE)
    if isinstance(obstacles, PackedObstacles):
        return obstacles.parameters
    return _stack_rows(_checked_obstacles(obstacles))


def pack_obstacles(obstacles: Sequence[Obstacle] | PackedObstacles) -> PackedObstacles:
    """Stack obstacle snapshots (validated by :class:`rwoa.Obstacle`) into arrays.

    A :class:`PackedObstacles` is returned unchanged. The order of ``obstacles`` is the
    order of the product of Eq 10.
    """
    if isinstance(obstacles, PackedObstacles):
        return obstacles
    obstacles = _checked_obstacles(obstacles)
    if not obstacles:
        return _EMPTY
    return _pack_arrays(_stack_rows(obstacles))


_EMPTY = _pack_arrays(_NO_PARAMETERS)


# --- Eq 5-6 over all obstacles, vectorized over points ------------------------------------
# Layout: points last. (3, N, P) holds component i of obstacle k at point p, so that
# per-component arithmetic runs on contiguous (N, P) blocks.


class _Geometry(NamedTuple):
    x: np.ndarray  # (P, 3)
    unit: np.ndarray  # (3, N, P) u = x~ / (eta a)
    raised: np.ndarray  # (3, N, P) u^(2p-1)
    gammas: np.ndarray  # (N, P) Eq 5 with margin, clamped to _GAMMA_MAX


def _raise_odd(unit: np.ndarray, power_rows: tuple[tuple[int, np.ndarray], ...]) -> np.ndarray:
    """``u^(2p-1)`` for (3N, P) rows, by multiplication (a float power costs ~50 times more);
    ``power_rows`` lists the rows of each power p > 1."""
    result = unit.copy()
    square = unit * unit
    for power, rows in power_rows:
        factor = square[rows]
        raised = factor
        for _ in range(power - 2):
            raised = raised * factor
        result[rows] = unit[rows] * raised
    return result


def _geometry(x: np.ndarray, packed: PackedObstacles) -> _Geometry:
    """Eq 5 at points (P, 3) for all N obstacles. Call under np.errstate(over="ignore")."""
    count, n_obstacles = len(x), len(packed.reactivity)
    # from x - c, so that u = 0 exactly at a center
    offsets = x[None, :, :] - packed.centers[:, None, :]  # (N, P, 3)
    unit = np.ascontiguousarray((offsets @ packed.to_unit).transpose(2, 0, 1))  # (3, N, P)
    unit = unit.reshape(3 * n_obstacles, count)
    raised = _raise_odd(unit, packed.power_rows) if packed.power_rows else unit
    squares = (raised * unit).reshape(3, n_obstacles, count)
    gammas = np.minimum(squares[0] + squares[1] + squares[2], _GAMMA_MAX)
    shape = (3, n_obstacles, count)
    return _Geometry(x, unit.reshape(shape), raised.reshape(shape), gammas)


def _unit_normals(geometry: _Geometry, packed: PackedObstacles) -> np.ndarray:
    """Unit world normals (Eq 6 normalized) -> (3, N, P). Call under np.errstate.

    Where the gradient under- or overflows it is recomputed in log scale; at an exact
    center it is the obstacle's shortest axis (the shortest way out).
    """
    raised = geometry.raised.transpose(1, 0, 2)  # (N, 3, P)
    normals = np.ascontiguousarray((packed.gradient @ raised).transpose(1, 0, 2))  # (3, N, P)
    length = np.sqrt(normals[0] * normals[0] + normals[1] * normals[1] + normals[2] * normals[2])
    good = (length > 1e-150) & (length < 1e150)
    normals /= np.where(good, length, 1.0)
    if not good.all():
        obstacle, point = np.nonzero(~good)
        unit = geometry.unit[:, obstacle, point].T  # (B, 3)
        powers, axes = packed.powers[obstacle], packed.scaled_axes[obstacle]
        # log |d Gamma / d x~_j| = log(2 p / (eta a)) + (2 p - 1) log |u_j|
        log_size = np.log(2 * powers / axes) + (2 * powers - 1) * np.log(np.abs(unit))
        top = log_size.max(axis=1, keepdims=True)
        at_center = ~np.isfinite(top[:, 0])
        top[at_center] = 0.0
        local = np.sign(unit) * np.exp(log_size - top)
        local[at_center] = 0.0
        local[at_center, np.argmin(axes[at_center], axis=1)] = 1.0
        world = np.einsum("bij,bj->bi", packed.rotations[obstacle], local)
        normals[:, obstacle, point] = (world / np.linalg.norm(world, axis=1, keepdims=True)).T
    return normals


# --- Eq 9 -------------------------------------------------------------------------------


def _eq9(excess: np.ndarray) -> np.ndarray:
    """Eq 9 for ``excess = Gamma - 1 > 0`` (N, P) -> (N, P)."""
    n_obstacles, count = excess.shape
    if n_obstacles * count <= 4096:  # few points: one broadcast product over (N, N, P)
        # ratio[k, i] = g_i / (g_k + g_i); its diagonal is 1/2
        ratio = excess[None, :, :] / (excess[:, None, :] + excess[None, :, :])
        return 2.0 * ratio.prod(axis=1)
    weights = np.full_like(excess, 2.0)
    for row in excess:  # no (N, N, P) array for many points
        weights *= row / (excess + row)
    return weights


def _weights(gammas: np.ndarray) -> np.ndarray:
    """Eq 9 with the rule on or inside a margin (module docstring). (N, P) -> (N, P)."""
    n_obstacles = gammas.shape[0]
    if n_obstacles == 1:
        return np.ones_like(gammas)
    excess = gammas - 1.0
    inside = excess.min(axis=0) <= 0.0  # (P,)
    if not inside.any():
        return _eq9(excess)
    weights = _eq9(np.where(inside, 1.0, excess))
    deepest = gammas[:, inside].argmin(axis=0)
    weights[:, inside] = np.arange(n_obstacles)[:, None] == deepest
    return weights


def obstacle_weights(gammas: np.ndarray) -> np.ndarray:
    """Weights ``omega_k`` of Eq 9 from the obstacles' ``Gamma`` values (..., N) -> (..., N).

    ``omega_k = prod_{i != k} (Gamma_i - 1) / ((Gamma_k - 1) + (Gamma_i - 1))``; 1 for a
    single obstacle. Where some ``Gamma_k <= 1`` (on or inside a margin) the obstacle with
    the smallest ``Gamma`` (the first on ties) gets 1 and the others 0, the limit of Eq 9
    on a surface. ``+inf`` (far away) is allowed.
    """
    array = np.asarray(gammas, dtype=float)
    if array.ndim == 0 or np.any(np.isnan(array)) or np.any(array < 0):
        raise InvalidInput("gammas", gammas, "values >= 0 of shape (..., N), no NaN")
    if array.shape[-1] == 0:
        return np.zeros_like(array)
    flat = np.minimum(array, _GAMMA_MAX).reshape(-1, array.shape[-1])
    return _weights(flat.T).T.reshape(array.shape)


# --- Eq 7-8, 10 -------------------------------------------------------------------------


def modulation_matrix(
    normal: np.ndarray,
    gamma: np.ndarray | float,
    weight: np.ndarray | float = 1.0,
    reactivity: np.ndarray | float = 1.0,
    relative_velocity: np.ndarray | None = None,
) -> np.ndarray:
    """One obstacle's modulation matrix (Eq 7-8 in closed form) -> (..., 3, 3).

    ``M = lambda_t I + (lambda_r - lambda_t) n n^T`` with ``n = normal / |normal|``,
    ``lambda_r = 1 - a``, ``lambda_t = 1 + a``, ``a = weight / Gamma^(1/reactivity)``
    (Gamma clamped to >= 1). Tail effect: ``lambda_r = 1`` where
    ``n^T relative_velocity >= 0``; without ``relative_velocity`` the point is taken as
    approaching.

    Args:
        normal: Outward normal (Eq 6), any non-zero length, (..., 3).
        gamma: ``Gamma`` of Eq 5 (with margin) at the point, (...), >= 0.
        weight: ``omega`` of Eq 9, (...), in [0, 1].
        reactivity: ``sigma > 0``, scalar or (...).
        relative_velocity: The velocity being modulated, ``f - s`` (Eq 3), (..., 3).
    """
    normal = points("normal", normal)
    length = np.linalg.norm(normal, axis=-1, keepdims=True)
    if np.any(length == 0):
        raise InvalidInput("normal", normal, "non-zero vectors (..., 3)")
    unit = normal / length
    gamma = finite_array("gamma", gamma)
    weight = finite_array("weight", weight)
    reactivity = finite_array("reactivity", reactivity)
    if np.any(gamma < 0):
        raise InvalidInput("gamma", gamma, "values >= 0")
    if np.any(weight < 0) or np.any(weight > 1):
        raise InvalidInput("weight", weight, "values in [0, 1]")
    if np.any(reactivity <= 0):
        raise InvalidInput("reactivity", reactivity, "values > 0")
    offset = weight / np.maximum(gamma, 1.0) ** (1.0 / reactivity)
    approaching = True
    if relative_velocity is not None:
        relative_velocity = points("relative_velocity", relative_velocity)
        approaching = np.sum(unit * relative_velocity, axis=-1) < 0
    radial = np.where(approaching, 1.0 - offset, 1.0)
    tangential = 1.0 + offset
    outer = unit[..., :, None] * unit[..., None, :]
    return (
        np.asarray(tangential)[..., None, None] * np.eye(3)
        + np.asarray(radial - tangential)[..., None, None] * outer
    )


def combined_modulation_matrix(matrices: np.ndarray) -> np.ndarray:
    """Eq 10: the ordered product ``M_1 M_2 ... M_N`` of (N, 3, 3) matrices -> (3, 3).

    The identity for N = 0.
    """
    matrices = finite_array("matrices", matrices)
    if matrices.ndim != 3 or matrices.shape[1:] != (3, 3):
        raise InvalidInput("matrices", matrices.shape, "an array of shape (N, 3, 3)")
    product = np.eye(3)
    for matrix in matrices:
        product = product @ matrix
    return product


# --- Eq 11 ------------------------------------------------------------------------------


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross products of (P, 3) rows (np.cross is several times slower)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def _shift(geometry: _Geometry, weights: np.ndarray, packed: PackedObstacles) -> np.ndarray:
    """Eq 11 -> (3, P): sum_k exp(-(max(Gamma_k, 1) - 1) / rho_k) omega_k v_point_k."""
    if packed.twists is None:
        return np.zeros((3, weights.shape[1]))
    excess = np.maximum(geometry.gammas, 1.0) - 1.0
    factor = weights * np.exp(excess * packed.neg_inv_smoothing[:, None])  # (N, P)
    # sum_k f_k (v_k + w_k x (x - c_k)) = F v + (F w) x x - F (w x c)
    weighted = factor.T @ packed.twists  # (P, 9)
    shift = weighted[:, :3] + _cross(weighted[:, 3:6], geometry.x) - weighted[:, 6:]
    return shift.T


def velocity_shift(x: np.ndarray, obstacles: Sequence[Obstacle] | PackedObstacles) -> np.ndarray:
    """Net velocity shift of Eq 11 at points (..., 3) -> (..., 3) [m/s].

    ``sum_k exp(-(Gamma_k - 1) / rho_k) omega_k (v_k + w_k x (x - c_k))``, with Gamma
    (margin-scaled) clamped to >= 1 in the smoothing term and the weights of
    :func:`obstacle_weights`. Zero without obstacles.
    """
    x = points("x", x)
    packed = pack_obstacles(obstacles)
    if len(packed.reactivity) == 0:
        return np.zeros_like(x)
    with np.errstate(over="ignore"):
        geometry = _geometry(x.reshape(-1, 3), packed)
    return _shift(geometry, _weights(geometry.gammas), packed).T.reshape(x.shape)


# --- Eq 3: the vectorized reference ------------------------------------------------------


class ModulationTerms(NamedTuple):
    """Every term of Eq 3 at one point, for N obstacles (see :func:`modulation_terms`)."""

    gammas: np.ndarray  # (N,) Gamma_k with margin (Eq 5, 8)
    normals: np.ndarray  # (N, 3) unit normals (Eq 6)
    weights: np.ndarray  # (N,) omega_k (Eq 9)
    approaching: np.ndarray  # (N,) bool: n_k^T (f - s) < 0, so lambda_r < 1 (Eq 8)
    radial: np.ndarray  # (N,) lambda_r
    tangential: np.ndarray  # (N,) lambda_t
    matrices: np.ndarray  # (N, 3, 3) M_k (Eq 8)
    combined_matrix: np.ndarray  # (3, 3) M_1 ... M_N (Eq 10)
    shift: np.ndarray  # (3,) [m/s] s (Eq 11)
    escape: np.ndarray  # (3,) [m/s] outward escape velocity; zero outside every margin
    velocity: np.ndarray  # (3,) [m/s] M (f - s) + s + escape (Eq 3)


class _Evaluation(NamedTuple):
    gammas: np.ndarray  # (N, P)
    normals: np.ndarray  # (3, N, P) unit
    weights: np.ndarray  # (N, P)
    approaching: np.ndarray  # (N, P) bool
    radial: np.ndarray  # (N, P) lambda_r
    tangential: np.ndarray  # (N, P) lambda_t
    shift: np.ndarray  # (3, P)
    escape: np.ndarray  # (3, P)
    velocity: np.ndarray  # (3, P)


def _reference_evaluation(
    x: np.ndarray, f_x: np.ndarray, packed: PackedObstacles, escape_speed: float
) -> _Evaluation:
    """Eq 3 at points (P, 3) with DS velocities (P, 3), N >= 1 obstacles, vectorized over
    points and obstacles (the reference of rwoa._kernels)."""
    with np.errstate(over="ignore", under="ignore", invalid="ignore", divide="ignore"):
        geometry = _geometry(x, packed)
        normals = _unit_normals(geometry, packed)  # (3, N, P)
    gammas = geometry.gammas
    weights = _weights(gammas)
    shift = _shift(geometry, weights, packed)
    relative = f_x.T - shift  # (3, P): the velocity being modulated
    approaching = normals[0] * relative[0] + normals[1] * relative[1] + normals[2] * relative[2] < 0
    clamped = np.maximum(gammas, 1.0)
    if packed.unit_reactivity:
        offset = weights / clamped  # a of Eq 8
    else:
        offset = weights * clamped ** packed.neg_inv_reactivity[:, None]
    radial = np.where(approaching, 1.0 - offset, 1.0)
    tangential = 1.0 + offset
    # M_1 (M_2 (... (M_N u))) with M_k v = lambda_t v + (lambda_r - lambda_t) (n . v) n
    coefficient = radial - tangential
    modulated = relative
    for k in range(gammas.shape[0] - 1, -1, -1):
        normal = normals[:, k]  # (3, P)
        along = normal[0] * modulated[0] + normal[1] * modulated[1] + normal[2] * modulated[2]
        modulated = tangential[k] * modulated + (coefficient[k] * along) * normal
    escape = np.zeros_like(relative)
    inside = gammas.min(axis=0) <= 1.0
    if inside.any():
        point = np.flatnonzero(inside)
        deepest = gammas[:, point].argmin(axis=0)
        depth = 1.0 - gammas[deepest, point] ** (1.0 / packed.reactivity[deepest])
        speed = np.maximum(np.sqrt((relative[:, point] ** 2).sum(axis=0)), escape_speed)
        escape[:, point] = depth * speed * normals[:, deepest, point]
    return _Evaluation(
        gammas=gammas,
        normals=normals,
        weights=weights,
        approaching=approaching,
        radial=radial,
        tangential=tangential,
        shift=shift,
        escape=escape,
        velocity=modulated + shift + escape,
    )


def _check_escape_speed(escape_speed: float) -> float:
    if escape_speed == DEFAULT_ESCAPE_SPEED:
        return escape_speed
    return nonnegative_scalar("escape_speed", escape_speed)


def modulation_terms(
    x: np.ndarray,
    f_x: np.ndarray,
    obstacles: Sequence[Obstacle] | PackedObstacles,
    escape_speed: float = DEFAULT_ESCAPE_SPEED,
) -> ModulationTerms:
    """All terms of Eq 3 at one point: Gamma, normals, weights, eigenvalues, each ``M_k``,
    the combined matrix of Eq 10, the shift of Eq 11 and the velocity (for inspection
    and tests, from the vectorized reference; :func:`modulated_velocity` is the fast
    path)."""
    x = finite_array("x", x, (3,))
    f_x = finite_array("f_x", f_x, (3,))
    packed = pack_obstacles(obstacles)
    escape_speed = _check_escape_speed(escape_speed)
    if len(packed.reactivity) == 0:
        return ModulationTerms(
            gammas=np.zeros(0),
            normals=np.zeros((0, 3)),
            weights=np.zeros(0),
            approaching=np.zeros(0, dtype=bool),
            radial=np.zeros(0),
            tangential=np.zeros(0),
            matrices=np.zeros((0, 3, 3)),
            combined_matrix=np.eye(3),
            shift=np.zeros(3),
            escape=np.zeros(3),
            velocity=f_x.copy(),
        )
    result = _reference_evaluation(x[None], f_x[None], packed, escape_speed)
    normals = result.normals[:, :, 0].T  # (N, 3)
    radial, tangential = result.radial[:, 0], result.tangential[:, 0]
    outer = normals[:, :, None] * normals[:, None, :]
    matrices = tangential[:, None, None] * np.eye(3) + (radial - tangential)[:, None, None] * outer
    return ModulationTerms(
        gammas=result.gammas[:, 0],
        normals=normals,
        weights=result.weights[:, 0],
        approaching=result.approaching[:, 0],
        radial=radial,
        tangential=tangential,
        matrices=matrices,
        combined_matrix=combined_modulation_matrix(matrices),
        shift=result.shift[:, 0],
        escape=result.escape[:, 0],
        velocity=result.velocity[:, 0],
    )


def _reference_velocities(
    x: np.ndarray, f_x: np.ndarray, packed: PackedObstacles, escape_speed: float
) -> np.ndarray:
    """Eq 3 from the vectorized reference at points (P, 3) -> (P, 3), in chunks of
    _CHUNK_ELEMENTS points x obstacles (what the kernels are tested against)."""
    n_obstacles = len(packed.reactivity)
    if n_obstacles == 0:
        return f_x.copy()
    out = np.empty_like(x)
    chunk = max(1, _CHUNK_ELEMENTS // n_obstacles)
    for start in range(0, len(x), chunk):
        stop = start + chunk
        out[start:stop] = _reference_evaluation(
            x[start:stop], f_x[start:stop], packed, escape_speed
        ).velocity.T
    return out


# --- Eq 3: the compiled kernels ---------------------------------------------------------


def modulated_velocity_batch(
    x: np.ndarray,
    f_x: np.ndarray,
    obstacles: Sequence[Obstacle] | PackedObstacles,
    escape_speed: float = DEFAULT_ESCAPE_SPEED,
) -> np.ndarray:
    """:func:`modulated_velocity` at many points at once: (..., 3), (..., 3) -> (..., 3)."""
    x = points("x", x)
    f_x = points("f_x", f_x)
    if f_x.shape != x.shape:
        raise InvalidInput("f_x", f_x.shape, f"the shape of x, {x.shape}")
    parameters = obstacle_rows(obstacles)
    escape_speed = _check_escape_speed(escape_speed)
    flat_x = np.array(x.reshape(-1, 3), order="C")  # a writable C array: one specialization
    flat_f = np.array(f_x.reshape(-1, 3), order="C")
    velocity = _kernels.modulate_points(flat_x, flat_f, parameters, escape_speed)
    return velocity.reshape(x.shape)


def modulated_velocity(
    x: np.ndarray,
    f_x: np.ndarray,
    obstacles: Sequence[Obstacle] | PackedObstacles,
    escape_speed: float = DEFAULT_ESCAPE_SPEED,
) -> np.ndarray:
    """The modulated DS velocity of Eq 3 at one point -> (3,) [m/s].

    ``M(x) (f_x - s(x)) + s(x)`` with the combined matrix of Eq 10 and the shift of
    Eq 11, plus the escape velocity on or inside a margin (module docstring). Always
    finite for finite inputs. The first call in a process compiles the kernel or loads
    it from the disk cache (module docstring).

    Args:
        x: End-effector position [m], (3,).
        f_x: Original DS velocity at ``x`` [m/s], (3,).
        obstacles: Obstacle snapshots (packed with one array call), or their
            :func:`pack_obstacles`. Empty: returns ``f_x``.
        escape_speed: Floor [m/s] of the escape speed inside a margin, >= 0.
    """
    x = np.ascontiguousarray(x, dtype=float)
    f_x = np.ascontiguousarray(f_x, dtype=float)
    if x.shape != (3,):
        raise InvalidInput("x", x, "a position of shape (3,)")
    if f_x.shape != (3,):
        raise InvalidInput("f_x", f_x, "a velocity of shape (3,)")
    parameters = obstacle_rows(obstacles)
    if escape_speed != DEFAULT_ESCAPE_SPEED:
        escape_speed = nonnegative_scalar("escape_speed", escape_speed)
    try:
        return _kernels.modulate_point(x, f_x, parameters, escape_speed)
    except ValueError:  # the kernel found a non-finite input: name it
        finite_array("x", x)
        finite_array("f_x", f_x)
        raise


__all__ = [
    "DEFAULT_ESCAPE_SPEED",
    "ModulationTerms",
    "PackedObstacles",
    "combined_modulation_matrix",
    "modulated_velocity",
    "modulated_velocity_batch",
    "modulation_matrix",
    "modulate_point",
    "modulation_terms",
    "obstacle_rows",
    "obstacle_weights",
    "pack_obstacles",
    "velocity_shift",
]
