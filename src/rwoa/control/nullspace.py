"""Null-space velocity control (paper Eq 15-26) and the posture term beyond it, as pure
functions on arrays.

Shapes: ``J`` is (6, n) or (3, n); ``J0`` (3, n); joint vectors (n,).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from rwoa._numba import jit as _jit


class DampedInverse(NamedTuple):
    """A damped least-squares inverse of a Jacobian and the damping it used."""

    pinv: np.ndarray  # (n, m)
    damping: float  # lambda [-], 0 away from singularities
    min_singular_value: float  # smallest singular value of J


@_jit
def _symmetric_eigen(matrix: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover
    """Eigenvalues (ascending) and eigenvectors (columns) of a small symmetric matrix by
    cyclic Jacobi rotations (Golub & Van Loan, Matrix Computations, 8.5): a few µs for
    6 x 6, where numba's LAPACK call costs several times more in copies and workspace."""
    m = matrix.shape[0]
    a = matrix.copy()
    v = np.zeros((m, m))
    for i in range(m):
        v[i, i] = 1.0
    scale = 0.0
    for i in range(m):
        for j in range(m):
            scale += a[i, j] * a[i, j]
    for _ in range(60):
        off = 0.0
        for i in range(m):
            for j in range(i + 1, m):
                off += a[i, j] * a[i, j]
        if off <= 1e-32 * scale:
            break
        for p in range(m - 1):
            for q in range(p + 1, m):
                apq = a[p, q]
                if apq == 0.0:
                    continue
                theta = (a[q, q] - a[p, p]) / (2.0 * apq)
                t = 1.0 / (abs(theta) + math.sqrt(theta * theta + 1.0))
                if theta < 0.0:
                    t = -t
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                for k in range(m):  # columns p, q of A J
                    akp, akq = a[k, p], a[k, q]
                    a[k, p] = c * akp - s * akq
                    a[k, q] = s * akp + c * akq
                for k in range(m):  # rows p, q of J^T (A J)
                    apk, aqk = a[p, k], a[q, k]
                    a[p, k] = c * apk - s * aqk
                    a[q, k] = s * apk + c * aqk
                for k in range(m):
                    vkp, vkq = v[k, p], v[k, q]
                    v[k, p] = c * vkp - s * vkq
                    v[k, q] = s * vkp + c * vkq
    values = np.empty(m)
    for i in range(m):
        values[i] = a[i, i]
    order = np.argsort(values)
    vectors = np.empty((m, m))
    for j in range(m):
        for i in range(m):
            vectors[i, j] = v[i, order[j]]
    return values[order], vectors


@_jit
def _damped_pinv(
    jacobian: np.ndarray, max_damping: float, threshold: float
) -> tuple[np.ndarray, float, float]:  # pragma: no cover - compiled
    m, n = jacobian.shape
    gram = np.zeros((m, m))  # J J^T, by loops (a BLAS call costs more at this size)
    for i in range(m):
        for j in range(i, m):
            total = 0.0
            for k in range(n):
                total += jacobian[i, k] * jacobian[j, k]
            gram[i, j] = total
            gram[j, i] = total
    eigenvalues, eigenvectors = _symmetric_eigen(gram)
    smallest = max(eigenvalues[0], 0.0)
    lam2 = 0.0
    if smallest < threshold * threshold:
        lam2 = (1.0 - smallest / (threshold * threshold)) * max_damping * max_damping
    inverse = np.zeros((m, m))  # V diag(1 / (e + lambda^2)) V^T
    for e in range(m):
        weight = 1.0 / max(eigenvalues[e] + lam2, 1e-12)
        for i in range(m):
            vi = eigenvectors[i, e] * weight
            for j in range(m):
                inverse[i, j] += vi * eigenvectors[j, e]
    pinv = np.zeros((n, m))  # J^T (J J^T + lambda^2 I)^-1
    for i in range(n):
        for j in range(m):
            total = 0.0
            for k in range(m):
                total += jacobian[k, i] * inverse[k, j]
            pinv[i, j] = total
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
    pinv: np.ndarray,
    jacobian: np.ndarray,
    q_dot_task: np.ndarray,
    point_jacobian: np.ndarray,
    normal: np.ndarray,
    v0: float,
    blend: float,
    damping: float,
) -> np.ndarray:  # pragma: no cover - compiled
    if blend <= 0.0:
        return np.zeros_like(q_dot_task)
    n, m = pinv.shape
    j_d0 = np.zeros(n)  # n0^T J0 (Eq 21), by loops (BLAS calls cost more at this size)
    for i in range(n):
        for c in range(3):
            j_d0[i] += normal[c] * point_jacobian[c, i]
    through = np.zeros(m)  # J_d0 J^#
    for j in range(m):
        for i in range(n):
            through[j] += j_d0[i] * pinv[i, j]
    row = j_d0.copy()  # J_d0 N = J_d0 - (J_d0 J^#) J
    for i in range(n):
        for j in range(m):
            row[i] -= through[j] * jacobian[j, i]
    denominator = damping * damping
    along = 0.0
    for i in range(n):
        denominator += row[i] * row[i]
        along += j_d0[i] * q_dot_task[i]
    if denominator < 1e-12:
        return np.zeros_like(q_dot_task)
    return (blend * (v0 - along) / denominator) * row


def posture_weight(clearance: float, influence_distance: float, fade_distance: float) -> float:
    """The posture term's weight w (beyond the paper): 0 while the closest obstacle is
    within d_i (``clearance <= influence_distance`` [m]), 1 beyond ``d_i +
    fade_distance``, one minus the cosine blend of Eq 24 between. So the term fades out
    smoothly as an obstacle comes near, and is off wherever the body term can act.
    (Self-contained, so that numba can compile it: ``rwoa.control.avoidance.nullspace``.)"""
    if clearance <= influence_distance:
        return 0.0
    if clearance >= influence_distance + fade_distance:
        return 1.0
    return 0.5 * (1.0 - math.cos(math.pi * (clearance - influence_distance) / fade_distance))


def nullspace_projection(pinv: np.ndarray, jacobian: np.ndarray, velocity: np.ndarray):
    """``N v = v - J^# (J v)`` (n,) for ``J`` (m, n), ``J^#`` (n, m) and ``v`` (n,): the
    part of a joint velocity that does not move the task (exactly, where ``J^#`` is
    undamped). The posture term is ``w k_p N (q_rest - q)``."""
    return _nullspace_projection(
        np.ascontiguousarray(pinv, dtype=np.float64),
        np.ascontiguousarray(jacobian, dtype=np.float64),
        np.ascontiguousarray(velocity, dtype=np.float64),
    )


@_jit
def _nullspace_projection(
    pinv: np.ndarray, jacobian: np.ndarray, velocity: np.ndarray
) -> np.ndarray:  # pragma: no cover - compiled
    n, m = pinv.shape
    task_rate = np.zeros(m)  # J v, then v - J^# (J v), by loops (BLAS costs more here)
    for j in range(m):
        for i in range(n):
            task_rate[j] += jacobian[j, i] * velocity[i]
    out = velocity.copy()
    for i in range(n):
        for j in range(m):
            out[i] -= pinv[i, j] * task_rate[j]
    return out
