"""The public functions of the modulation (Eq 3, 8-11), each a thin layer over the
compiled kernels of :mod:`rwoa.modulation._kernels`: inputs checked here, math there.

Points are ``(..., 3)`` arrays, batch axes first.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import NamedTuple

import numpy as np

from rwoa._validate import finite_array, nonnegative_scalar, points
from rwoa.errors import InvalidInput
from rwoa.modulation import _kernels
from rwoa.modulation.rows import PackedObstacles, obstacle_rows
from rwoa.obstacles import Obstacle

DEFAULT_ESCAPE_SPEED = 0.1
"""Default floor [m/s] of the escape speed inside a margin (see :mod:`rwoa.modulation`)."""

Obstacles = Iterable[Obstacle] | PackedObstacles
"""N obstacle snapshots in the order of the product of Eq 10, or their pack_obstacles."""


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
    Always finite for finite inputs. The first call in a process compiles the kernel or
    loads it from the disk cache: call it once before a real-time loop starts.

    Args:
        x: End-effector position [m], (3,).
        f_x: Original DS velocity at ``x`` [m/s], (3,).
        obstacles: Obstacle snapshots (packed with one array call), or their
            :func:`pack_obstacles`. Empty: returns ``f_x``.
        escape_speed: Floor [m/s] of the escape speed inside a margin, >= 0.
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
    rows = obstacle_rows(obstacles)
    escape_speed = nonnegative_scalar("escape_speed", escape_speed)
    try:
        return _kernels.modulate_point(x, f_x, rows, escape_speed)
    except ValueError:  # the kernel found a non-finite input: name it
        finite_array("x", x)
        finite_array("f_x", f_x)
        raise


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
    rows = obstacle_rows(obstacles)
    escape_speed = nonnegative_scalar("escape_speed", escape_speed)
    flat_x = np.array(x.reshape(-1, 3), order="C")  # a writable C array: one specialization
    flat_f = np.array(f_x.reshape(-1, 3), order="C")
    return _kernels.modulate_points(flat_x, flat_f, rows, escape_speed).reshape(x.shape)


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
    rows = obstacle_rows(obstacles)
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
    rows = obstacle_rows(obstacles)
    if len(rows) == 0:
        return np.zeros_like(x)
    return _kernels.shifts(np.array(x.reshape(-1, 3), order="C"), rows).reshape(x.shape)
