"""The public functions of the modulation (Eq 3, 8-11), each a thin layer over the
compiled kernels of :mod:`rwoa.modulation._kernels`: inputs checked here, math there.

Points are ``(..., 3)`` arrays, batch axes first.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import NamedTuple

import numpy as np

from rwoa import _layout
from rwoa._layout import ANGULAR_VELOCITY, CENTER, LINEAR_VELOCITY, ROTATION
from rwoa._numba import drop_stale_cache, jit
from rwoa._validate import finite_array, nonnegative_scalar, points
from rwoa.errors import InvalidInput, NonFiniteResult
from rwoa.modulation import _kernels
from rwoa.modulation.rows import PackedObstacles, obstacle_rows
from rwoa.obstacles import MAX_SPEED, Obstacle

DEFAULT_ESCAPE_SPEED = 0.1
"""Default floor [m/s] of the escape speed inside a margin (see :mod:`rwoa.modulation`)."""

MAX_POSITION = 1e9
"""[m]: the largest ``|c_i|`` of an obstacle center that the modulation accepts, as
large as the largest semi-axis (``rwoa.obstacles.AXIS_RANGE``). A center of 1e300 m
spinning at 1e9 rad/s gave NaN velocities at points near it (``w x c`` of Eq 11
overflows); centers from ``Obstacle.with_pose`` or packed rows may be anything, NaN
included."""

Obstacles = Iterable[Obstacle] | PackedObstacles
"""N obstacle snapshots in the order of the product of Eq 10, or their pack_obstacles."""


# --- the obstacles' poses, checked: the one part of a row no constructor checks ----------


@jit
def _first_bad_pose(rows: np.ndarray, max_position: float, max_speed: float) -> int:
    """The first obstacle of ``rows`` (N, ROW_SIZE) whose center is not within
    ``max_position`` [m], whose rotation is not finite or whose velocities are not within
    ``max_speed`` (NaN is in no range); -1 for none. 0.2 us for 10 rows, against 1.4 us
    for numpy's ``abs`` and ``max`` of the centers alone (loaded 2-core project machine)."""
    for k in range(rows.shape[0]):
        for i in range(3):
            if not (
                abs(rows[k, CENTER + i]) <= max_position
                and abs(rows[k, LINEAR_VELOCITY + i]) <= max_speed
                and abs(rows[k, ANGULAR_VELOCITY + i]) <= max_speed
            ):
                return k
        for i in range(9):
            if not math.isfinite(rows[k, ROTATION + i]):
                return k
    return -1


def _checked_rows(obstacles: Obstacles) -> np.ndarray:
    """The kernels' rows of ``obstacles`` (:func:`obstacle_rows`), their poses checked:
    :class:`InvalidInput` naming the first obstacle's field that is out of range."""
    rows = obstacle_rows(obstacles)
    k = _first_bad_pose(rows, MAX_POSITION, MAX_SPEED)
    if k < 0:
        return rows
    row = rows[k]
    for name, column, bound, unit in (
        ("center", CENTER, MAX_POSITION, "m"),
        ("linear_velocity", LINEAR_VELOCITY, MAX_SPEED, "m/s"),
        ("angular_velocity", ANGULAR_VELOCITY, MAX_SPEED, "rad/s"),
    ):
        values = row[column : column + 3]
        if not np.all(np.abs(values) <= bound):
            raise InvalidInput(
                f"obstacles[{k}].{name}",
                values,
                f"3 finite values of magnitude <= {bound:g} [{unit}]",
            )
    raise InvalidInput(
        f"obstacles[{k}].rotation", row[ROTATION : ROTATION + 9], "a finite rotation matrix"
    )


def _not_finite(field: str, where: str) -> NonFiniteResult:
    return NonFiniteResult(
        field,
        where,
        "x, f_x and the obstacles are each within their ranges, but together they leave "
        "the float range (e.g. |x| or |f_x| near 1e308, or a smoothing rho of 1e300)",
    )


# --- Eq 3 -------------------------------------------------------------------------------


def modulated_velocity(
    x: np.ndarray,
    f_x: np.ndarray,
    obstacles: Obstacles,
    escape_speed: float = DEFAULT_ESCAPE_SPEED,
) -> np.ndarray:
    """The modulated DS velocity of Eq 3 at one point -> (3,) [m/s].

    ``M(x) (f_x - s(x)) + s(x)`` with the combined matrix of Eq 10 and the shift of
    Eq 11, plus the escape velocity on or inside a margin (:mod:`rwoa.modulation`).
    The first call in a process compiles the kernel or loads it from the disk cache:
    call it once before a real-time loop starts.

    Args:
        x: End-effector position [m], (3,).
        f_x: Original DS velocity at ``x`` [m/s], (3,).
        obstacles: Obstacle snapshots (packed with one array call), or their
            :func:`pack_obstacles`; any iterable. Empty: returns ``f_x``.
        escape_speed: Floor [m/s] of the escape speed inside a margin, >= 0.

    Raises:
        InvalidInput: ``x`` or ``f_x`` is not a finite (3,) vector, or an obstacle's pose
            is out of range: its center beyond ``MAX_POSITION`` (1e9 m), a velocity beyond
            ``MAX_SPEED`` or a rotation not finite (``Obstacle.with_pose`` and packed rows
            do not check theirs). The same for every function of this module.
        NonFiniteResult: inputs within their ranges gave a velocity that is not finite
            (``|x|`` or ``|f_x|`` near the end of the float range).
    """
    try:
        x = np.ascontiguousarray(x, dtype=float)
        f_x = np.ascontiguousarray(f_x, dtype=float)
    except (TypeError, ValueError):  # strings, None, complex: name which
        x = finite_array("x", x)
        f_x = finite_array("f_x", f_x)
    if x.shape != (3,):
        raise InvalidInput("x", x, "a position of shape (3,)")
    if f_x.shape != (3,):
        raise InvalidInput("f_x", f_x, "a velocity of shape (3,)")
    rows = _checked_rows(obstacles)
    escape_speed = nonnegative_scalar("escape_speed", escape_speed)
    try:
        velocity = _kernels.modulate_point(x, f_x, rows, escape_speed)
    except ValueError:  # the kernel found a non-finite input: name it
        finite_array("x", x)
        finite_array("f_x", f_x)
        raise
    # a sum is finite only if every term is (0.1 us); one that overflowed is checked again
    if not math.isfinite(sum(velocity.tolist())) and not np.isfinite(velocity).all():
        raise _not_finite("velocity", "modulated_velocity")
    return velocity


def modulated_velocity_batch(
    x: np.ndarray,
    f_x: np.ndarray,
    obstacles: Obstacles,
    escape_speed: float = DEFAULT_ESCAPE_SPEED,
) -> np.ndarray:
    """:func:`modulated_velocity` at many points at once: (..., 3), (..., 3) -> (..., 3)."""
    x = points("x", x)
    f_x = points("f_x", f_x)
    if f_x.shape != x.shape:
        raise InvalidInput("f_x", f_x.shape, f"the shape of x, {x.shape}")
    rows = _checked_rows(obstacles)
    escape_speed = nonnegative_scalar("escape_speed", escape_speed)
    flat_x = np.array(x.reshape(-1, 3), order="C")  # a writable C array: one specialization
    flat_f = np.array(f_x.reshape(-1, 3), order="C")
    velocity = _kernels.modulate_points(flat_x, flat_f, rows, escape_speed)
    if not np.isfinite(velocity).all():
        raise _not_finite("velocity", "modulated_velocity_batch")
    return velocity.reshape(x.shape)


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


def modulation_terms(
    x: np.ndarray,
    f_x: np.ndarray,
    obstacles: Obstacles,
    escape_speed: float = DEFAULT_ESCAPE_SPEED,
) -> ModulationTerms:
    """All terms of Eq 3 at one point: Gamma, normals, weights, eigenvalues, each
    ``M_k``, the combined matrix of Eq 10, the shift of Eq 11 and the velocity, from the
    kernel of :func:`modulated_velocity` (whose velocity it returns to the last bit)."""
    x = finite_array("x", x, (3,))
    f_x = finite_array("f_x", f_x, (3,))
    rows = _checked_rows(obstacles)
    escape_speed = nonnegative_scalar("escape_speed", escape_speed)
    if len(rows) == 0:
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
    work, (velocity, shift, escape) = _kernels.terms(
        np.ascontiguousarray(x), np.ascontiguousarray(f_x), rows, escape_speed
    )
    if not np.isfinite(velocity).all():
        raise _not_finite("velocity", "modulation_terms")
    normals = work[_kernels.NORMAL : _kernels.NORMAL + 3].T.copy()  # (N, 3)
    radial, tangential = work[_kernels.RADIAL], work[_kernels.TANGENTIAL]
    matrices = _matrices(normals, radial, tangential)
    return ModulationTerms(
        gammas=work[_kernels.GAMMA],
        normals=normals,
        weights=work[_kernels.WEIGHT],
        approaching=work[_kernels.APPROACHING] == 1.0,
        radial=radial,
        tangential=tangential,
        matrices=matrices,
        combined_matrix=combined_modulation_matrix(matrices),
        shift=shift,
        escape=escape,
        velocity=velocity,
    )


# --- Eq 8, 10 ---------------------------------------------------------------------------


def _matrices(unit: np.ndarray, radial: np.ndarray, tangential: np.ndarray) -> np.ndarray:
    """``lambda_t I + (lambda_r - lambda_t) n n^T`` for unit n (..., 3) -> (..., 3, 3)."""
    outer = unit[..., :, None] * unit[..., None, :]
    return tangential[..., None, None] * np.eye(3) + (radial - tangential)[..., None, None] * outer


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
        relative_velocity: The velocity being modulated, ``f - s`` (Eq 3) [m/s], (..., 3).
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
    approaching = np.ones(unit.shape[:-1], dtype=bool)
    if relative_velocity is not None:
        relative_velocity = points("relative_velocity", relative_velocity)
        approaching = np.sum(unit * relative_velocity, axis=-1) < 0
    shape = np.broadcast_shapes(gamma.shape, weight.shape, reactivity.shape, approaching.shape)
    flat = [np.broadcast_to(a, shape).ravel() for a in (gamma, weight, reactivity, approaching)]
    radial, tangential = _kernels.eigenvalues(*flat)
    unit = np.broadcast_to(unit, (*shape, 3))
    return _matrices(unit, radial.reshape(shape), tangential.reshape(shape))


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


# --- Eq 9, 11 ---------------------------------------------------------------------------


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
    flat = np.ascontiguousarray(array.reshape(-1, array.shape[-1]))
    return _kernels.weights(flat).reshape(array.shape)


def velocity_shift(x: np.ndarray, obstacles: Obstacles) -> np.ndarray:
    """Net velocity shift of Eq 11 at points (..., 3) -> (..., 3) [m/s].

    ``sum_k exp(-(Gamma_k - 1) / rho_k) omega_k (v_k + w_k x (x - c_k))``, with Gamma
    (margin-scaled) clamped to >= 1 in the smoothing term and the weights of
    :func:`obstacle_weights`. Zero without obstacles.
    """
    x = points("x", x)
    rows = _checked_rows(obstacles)
    if len(rows) == 0:
        return np.zeros_like(x)
    shift = _kernels.shifts(np.array(x.reshape(-1, 3), order="C"), rows)
    if not np.isfinite(shift).all():
        raise _not_finite("shift", "velocity_shift")
    return shift.reshape(x.shape)


drop_stale_cache(__file__, _first_bad_pose, (_layout,))
