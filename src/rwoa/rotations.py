"""Rotation helpers on plain arrays: quaternions (w, x, y, z), matrices, SO(3) exp/log.

Pure numpy so that the control math does not depend on a kinematics backend;
:func:`log_so3_array` is also compiled into the control step (one source).
"""

from __future__ import annotations

import math

import numpy as np

from rwoa.errors import InvalidInput


def quat_wxyz_to_matrix(quaternion: np.ndarray) -> np.ndarray:
    """Unit quaternion ``(w, x, y, z)`` -> rotation matrix (3, 3). Normalizes its input."""
    q = np.asarray(quaternion, dtype=float)
    norm = np.linalg.norm(q)
    if q.shape != (4,) or not np.isfinite(norm) or norm < 1e-9:
        raise InvalidInput("orientation", quaternion, "a non-zero finite quaternion (w, x, y, z)")
    w, x, y, z = q / norm
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_quat_wxyz(rotation: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) -> unit quaternion ``(w, x, y, z)`` with ``w >= 0``."""
    m = np.asarray(rotation, dtype=float)
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    if trace > 0:
        s = 2.0 * np.sqrt(trace + 1.0)
        q = np.array(
            [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
        )
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = np.array(
            [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
        )
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = np.array(
            [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
        )
    else:
        s = 2.0 * np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = np.array(
            [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
        )
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q


def as_rotation_matrix(orientation: np.ndarray) -> np.ndarray:
    """Accept a quaternion ``(w, x, y, z)`` or a rotation matrix; return a matrix (3, 3).

    A matrix must be orthonormal with determinant +1 (to 1e-6).
    """
    value = np.asarray(orientation, dtype=float)
    if value.shape == (4,):
        return quat_wxyz_to_matrix(value)
    if value.shape == (3, 3):
        if not np.all(np.isfinite(value)):
            raise InvalidInput("orientation", orientation, "a finite rotation matrix")
        if np.abs(value.T @ value - np.eye(3)).max() > 1e-6 or np.linalg.det(value) < 0:
            raise InvalidInput("orientation", orientation, "an orthonormal matrix, det = +1")
        return value
    raise InvalidInput("orientation", orientation, "a quaternion (w, x, y, z) or a 3x3 matrix")


def skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrix: ``skew(v) @ u == cross(v, u)``."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def exp_so3(rotation_vector: np.ndarray) -> np.ndarray:
    """Rodrigues' formula: axis-angle vector [rad] -> rotation matrix (3, 3)."""
    w = np.asarray(rotation_vector, dtype=float)
    angle = float(np.linalg.norm(w))
    k = skew(w)
    if angle < 1e-9:
        return np.eye(3) + k + 0.5 * k @ k
    return np.eye(3) + (np.sin(angle) / angle) * k + ((1 - np.cos(angle)) / angle**2) * (k @ k)


def log_so3(rotation: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) -> axis-angle vector (3,) [rad] with angle in [0, pi].

    Any array-like input; the arithmetic is :func:`log_so3_array`'s (compiled into the
    control step as well, so both do the same float operations).
    """
    return log_so3_array(np.asarray(rotation, dtype=float))


def log_so3_array(rotation: np.ndarray) -> np.ndarray:
    """:func:`log_so3` of a float64 array (3, 3), in scalar arithmetic that numba
    compiles (``rwoa.control.task`` does; the one source of the SO(3) log).

    atan2 keeps full precision near 0 and pi, where arccos of the trace loses half the
    digits. Near pi the antisymmetric part vanishes and the axis comes from the
    symmetric part, ``(R + R^T) / 2 - cos(a) I = (1 - cos(a)) axis axis^T``: the column
    of its largest diagonal entry (the first on ties).
    """
    m00, m01, m02 = rotation[0, 0], rotation[0, 1], rotation[0, 2]
    m10, m11, m12 = rotation[1, 0], rotation[1, 1], rotation[1, 2]
    m20, m21, m22 = rotation[2, 0], rotation[2, 1], rotation[2, 2]
    v0, v1, v2 = m21 - m12, m02 - m20, m10 - m01  # 2 sin(a) axis
    vee_norm = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
    cos_angle = (m00 + m11 + m22 - 1.0) / 2.0
    angle = math.atan2(0.5 * vee_norm, cos_angle)
    out = np.empty(3)
    if angle < 1e-6:
        out[0], out[1], out[2] = 0.5 * v0, 0.5 * v1, 0.5 * v2
        return out
    if math.pi - angle < 1e-2:
        s00, s11, s22 = m00 - cos_angle, m11 - cos_angle, m22 - cos_angle
        s01, s02, s12 = 0.5 * (m01 + m10), 0.5 * (m02 + m20), 0.5 * (m12 + m21)
        a0, a1, a2 = s00, s01, s02
        if s11 > s00:
            a0, a1, a2 = s01, s11, s12
            if s22 > s11:
                a0, a1, a2 = s02, s12, s22
        elif s22 > s00:
            a0, a1, a2 = s02, s12, s22
        norm = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
        sign = -1.0 if v0 * a0 + v1 * a1 + v2 * a2 < 0 else 1.0
        scale = sign * angle / norm
        out[0], out[1], out[2] = scale * a0, scale * a1, scale * a2
        return out
    scale = angle / vee_norm
    out[0], out[1], out[2] = scale * v0, scale * v1, scale * v2
    return out
