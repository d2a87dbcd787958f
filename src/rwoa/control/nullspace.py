"""Null-space velocity control (paper Eq 15-26), as pure functions on arrays.

Shapes: ``J`` is (6, n) or (3, n); ``J0`` (3, n); joint vectors (n,).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from rwoa._kernels import _jit


class DampedInverse(NamedTuple):
    """A damped least-squares inverse of a Jacobian and the damping it used."""

    pinv: np.ndarray  # (n, m)
    damping: float  # lambda [-], 0 away from singularities
    min_singular_value: float  # smallest singular value of J


@_jit
def _damped_pinv(jacobian, max_damping, threshold):  # pragma: no cover - compiled
    gram = jacobian @ jacobian.T
    eigenvalues, eigenvectors = np.linalg.eigh(gram)
    smallest = max(eigenvalues[0], 0.0)
    lam2 = 0.0
    if smallest < threshold * threshold:
        lam2 = (1.0 - smallest / (threshold * threshold)) * max_damping * max_damping
    m = gram.shape[0]
    scaled = np.empty_like(eigenvectors)
    for j in range(m):
        inverse = 1.0 / max(eigenvalues[j] + lam2, 1e-12)
        for i in range(m):
            scaled[i, j] = eigenvectors[i, j] * inverse
    pinv = jacobian.T @ (scaled @ eigenvectors.T)
    return pinv, math.sqrt(lam2), math.sqrt(smallest)


def damped_pinv(jacobian: np.ndarray, max_damping: float, threshold: float) -> DampedInverse:
    """``J^# = J^T (J J^T + lambda^2 I)^-1`` (Eq 15 with damped least squares).

    lambda is 0 while the smallest singular value s_min of J is >= ``threshold`` and grows
    smoothly to ``max_damping`` as s_min -> 0: ``lambda^2 = (1 - (s_min/threshold)^2)
    max_damping^2`` (Nakamura & Hanafusa 1986; Maciejewski & Klein 1988). With
    ``max_damping = 0`` it is the Moore-Penrose inverse of a full-rank J. Compiled
    (numba): it runs every control step.
    """
    jacobian = np.ascontiguousarray(jacobian, dtype=np.float64)
    pinv, damping, smallest = _damped_pinv(jacobian, float(max_damping), float(threshold))
    return DampedInverse(pinv, damping, smallest)


def cosine_blend(distance: float, full_distance: float, zero_distance: float) -> float:
    """1 for ``d <= full``, 0 for ``d >= zero``, ``(1 + cos(pi (d - full)/(zero - full)))/2``
    between: the smoothing factor delta_h of Eq 24 and sigma_v of Eq 25."""
    if distance <= full_distance:
        return 1.0
    if distance >= zero_distance:
        return 0.0
    return 0.5 * (
        1.0 + math.cos(math.pi * (distance - full_distance) / (zero_distance - full_distance))
    )


def delta_v(distance: float, critical_distance: float, max_value: float = math.inf) -> float:
    """Eq 22: ``(d_m/|d0|)^2 - 1`` for ``|d0| < d_m``, else 0; capped at ``max_value``.

    A distance <= 0 (penetration) gives ``max_value``.
    """
    if distance >= critical_distance:
        return 0.0
    if distance <= 0.0:
        return max_value
    return min((critical_distance / distance) ** 2 - 1.0, max_value)


def safety_velocity(
    normal: np.ndarray, distance: float, nominal_speed: float, d_s: float, d_k: float
) -> np.ndarray:
    """Eq 25: ``x_dot_b = sigma_v v_b d_e/|d_e|`` (3,) [m/s]; ``normal`` is d_e/|d_e|."""
    return cosine_blend(distance, d_s, d_k) * nominal_speed * normal


def nullspace_avoidance(
    pinv: np.ndarray,
    jacobian: np.ndarray,
    q_dot_task: np.ndarray,
    point_jacobian: np.ndarray,
    normal: np.ndarray,
    v0: float,
    blend: float,
    damping: float,
) -> np.ndarray:
    """The homogeneous term of Eq 23: ``delta_h (J_d0 N)^# (v0 - J_d0 q_dot_task)`` (n,).

    ``J_d0 = n0^T J0`` (Eq 21), ``N = I - J^# J`` (Eq 15), and the 1 x n row
    ``J_d0 N`` is inverted with damping: ``(J_d0 N)^T / (|J_d0 N|^2 + damping^2)``.
    ``q_dot_task = J^# x_dot`` is the task solution, so ``J_d0 q_dot_task`` is the velocity
    of the critical point along n0 caused by the EE motion (the paper writes x_dot_e here;
    using the commanded x_dot makes the critical point's normal speed exactly v0 when
    blend = 1 and damping = 0).
    """
    return _nullspace_avoidance(
        pinv,
        np.ascontiguousarray(jacobian, dtype=np.float64),
        q_dot_task,
        np.ascontiguousarray(point_jacobian, dtype=np.float64),
        normal,
        float(v0),
        float(blend),
        float(damping),
    )


@_jit
def _nullspace_avoidance(
    pinv, jacobian, q_dot_task, point_jacobian, normal, v0, blend, damping
):  # pragma: no cover - compiled
    if blend <= 0.0:
        return np.zeros_like(q_dot_task)
    j_d0 = normal @ point_jacobian  # (n,)
    row = j_d0 - (j_d0 @ pinv) @ jacobian  # J_d0 N, (n,)
    denominator = row @ row + damping * damping
    if denominator < 1e-12:
        return np.zeros_like(q_dot_task)
    return (blend * (v0 - j_d0 @ q_dot_task) / denominator) * row
