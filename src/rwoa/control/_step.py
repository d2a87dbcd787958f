"""The controller step after ``robot.evaluate`` as one compiled (numba) call (Eq 2-3,
20-28 and the joint limits).

:func:`fused_step` does what :meth:`rwoa.control.WholeBodyController.step` does after
the kinematics, in the same order and with the same arithmetic as its numpy reference
(``WholeBodyController(..., fused=False)``; ``tests/test_controller.py`` checks that
they agree to rounding):

1. re-anchoring of the reference xi_d (Eq 28's reference, ``max_tracking_error``);
2. the DS velocity f(xi_d) (Eq 1) for a :class:`rwoa.ds.LinearDS` (other DS are called
   from Python and their velocity is passed in), capped at ``max_ee_speed``;
3. the modulation of Eq 3 (the kernel of :mod:`rwoa._kernels`);
4. omega_d = k_o log(R_goal R^T), capped at ``max_ee_angular_speed``;
5. the safety velocity (Eq 25-26) and the task velocity of Eq 28;
6. Eq 22-24 at the body's critical point and Eq 23 with damped inverses (the kernels of
   :mod:`rwoa.control.nullspace`);
7. joint position-limit saturation and velocity scaling (``uniform`` or ``priority``,
   :mod:`rwoa.control.limits`);
8. the integration of the reference (Eq 2).

The controller parameters travel as one float64 row (:func:`pack_settings`), in the
layout of the constants below; booleans are stored as 0.0 / 1.0.

numba's disk cache is invalidated by changes to this file only, but the compiled step
contains the kernels it calls from :mod:`rwoa._kernels`, :mod:`rwoa.control.nullspace`
and :mod:`rwoa.control.limits`: at import, :func:`rwoa._numba.drop_stale_cache`
deletes this module's cache when one of those sources has changed.
"""

from __future__ import annotations

import math

import numpy as np

from rwoa import _kernels, _layout
from rwoa._layout import ANGULAR_VELOCITY, CENTER, LINEAR_VELOCITY, ROW_SIZE
from rwoa._numba import drop_stale_cache
from rwoa._numba import jit as _jit
from rwoa.control import limits, nullspace
from rwoa.control.limits import outside, position_bounds, velocity_scale
from rwoa.control.nullspace import (
    _damped_pinv,
    _nullspace_avoidance,
    cosine_blend,
    delta_v,
)
from rwoa.control.params import ControllerParams
from rwoa.modulation import DEFAULT_ESCAPE_SPEED, modulate_point

# columns of the settings row (pack_settings)
CRITICAL_DISTANCE = 0
INFLUENCE_DISTANCE = 1
NOMINAL_VELOCITY = 2
MAX_DELTA_V = 3
TRACK_OBSTACLE_VELOCITY = 4
MAX_CRITICAL_SPEED = 5
SAFETY_VELOCITY = 6
SAFETY_DISTANCE = 7
SAFETY_INFLUENCE_DISTANCE = 8
POSITION_GAIN = 9
ORIENTATION_GAIN = 10
MAX_TRACKING_ERROR = 11
MAX_EE_SPEED = 12
MAX_EE_ANGULAR_SPEED = 13
DAMPING = 14
SINGULAR_THRESHOLD = 15
NULLSPACE_DAMPING = 16
JOINT_VELOCITY_LIMITS = 17
JOINT_POSITION_LIMITS = 18
PRIORITY = 19
POSITION_LIMIT_BUFFER = 20
ESCAPE_SPEED = 21
SETTINGS_SIZE = 22

# fused_step's output array: four vectors, then the n joint velocities
REFERENCE = slice(0, 3)
"""xi_d (3,) before this step's integration [m]."""
TASK_VELOCITY = slice(3, 9)
"""x_dot (6,) of Eq 28 [m/s, rad/s]."""
SAFETY = slice(9, 12)
"""x_dot_b (3,) of Eq 25 [m/s]."""
NEXT_REFERENCE = slice(12, 15)
"""xi_d (3,) integrated over dt (Eq 2) [m]."""
JOINT_VELOCITY = slice(15, None)
"""dq (n,) [rad/s]."""
VECTORS_SIZE = 15

# numba twins of the Python scalar rules (same source, so the same arithmetic)
_cosine_blend = _jit(cosine_blend)
_delta_v = _jit(delta_v)

# Placeholders for absent inputs, never read. Writable like the arrays they stand for
# (numba compiles read-only arrays as another type: a second specialization).
NO_VECTOR = np.zeros(3)
"""(3,) for an absent critical point's vectors, DS attractor or DS velocity."""
NO_MATRIX = np.zeros((3, 3))
"""(3, 3) for an absent DS matrix."""
NO_JACOBIAN = np.zeros((3, 0))
"""Point Jacobian of an absent critical point."""
NO_OBSTACLES = np.zeros((0, ROW_SIZE))
"""(0, ROW_SIZE) obstacle rows, read-only like those of ``rwoa.modulation`` (one
compiled specialization)."""
NO_OBSTACLES.flags.writeable = False


def pack_settings(params: ControllerParams) -> np.ndarray:
    """The controller parameters as one read-only float64 row (SETTINGS_SIZE,)."""
    row = np.zeros(SETTINGS_SIZE)
    row[CRITICAL_DISTANCE] = params.critical_distance
    row[INFLUENCE_DISTANCE] = params.influence_distance
    row[NOMINAL_VELOCITY] = params.nominal_velocity
    row[MAX_DELTA_V] = params.max_delta_v
    row[TRACK_OBSTACLE_VELOCITY] = float(params.track_obstacle_velocity)
    row[MAX_CRITICAL_SPEED] = params.max_critical_speed
    row[SAFETY_VELOCITY] = params.safety_velocity
    row[SAFETY_DISTANCE] = params.safety_distance
    row[SAFETY_INFLUENCE_DISTANCE] = params.safety_influence_distance
    row[POSITION_GAIN] = params.position_gain
    row[ORIENTATION_GAIN] = params.orientation_gain
    row[MAX_TRACKING_ERROR] = params.max_tracking_error
    row[MAX_EE_SPEED] = params.max_ee_speed
    row[MAX_EE_ANGULAR_SPEED] = params.max_ee_angular_speed
    row[DAMPING] = params.damping
    row[SINGULAR_THRESHOLD] = params.singular_threshold
    row[NULLSPACE_DAMPING] = params.nullspace_damping
    row[JOINT_VELOCITY_LIMITS] = float(params.joint_velocity_limits)
    row[JOINT_POSITION_LIMITS] = float(params.joint_position_limits)
    row[PRIORITY] = float(params.limit_mode == "priority")
    row[POSITION_LIMIT_BUFFER] = params.position_limit_buffer
    row[ESCAPE_SPEED] = DEFAULT_ESCAPE_SPEED
    row.flags.writeable = False
    return row


# --- SO(3) -----------------------------------------------------------------------------


@_jit
def log_so3(rotation):  # pragma: no cover - compiled
    """Rotation matrix (3, 3) -> axis-angle vector (3,) [rad], angle in [0, pi]: the
    arithmetic of :func:`rwoa.rotations.log_so3`, including its branch near pi."""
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
        # (R + R^T) / 2 - cos(a) I = (1 - cos(a)) axis axis^T: the column of the largest
        # diagonal entry (the first on ties)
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


@_jit
def reanchored(reference, ee_position, max_tracking_error):  # pragma: no cover - compiled
    """xi_d (3,) moved onto the segment toward the measured xi_r when it is farther than
    ``max_tracking_error`` [m] (the reference of Eq 28); a new array."""
    e0 = reference[0] - ee_position[0]
    e1 = reference[1] - ee_position[1]
    e2 = reference[2] - ee_position[2]
    error_norm = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
    out = reference.copy()
    if error_norm > max_tracking_error:
        ratio = max_tracking_error / error_norm
        out[0] = ee_position[0] + e0 * ratio
        out[1] = ee_position[1] + e1 * ratio
        out[2] = ee_position[2] + e2 * ratio
    return out


# --- Eq 23 and the limits ---------------------------------------------------------------


@_jit
def _columns(matrix, mask):  # pragma: no cover - compiled
    """``matrix[:, mask]`` as a C-contiguous copy."""
    count = 0
    for j in range(mask.shape[0]):
        if mask[j]:
            count += 1
    out = np.empty((matrix.shape[0], count))
    k = 0
    for j in range(mask.shape[0]):
        if mask[j]:
            for i in range(matrix.shape[0]):
                out[i, k] = matrix[i, j]
            k += 1
    return out


@_jit
def _entries(vector, mask):  # pragma: no cover - compiled
    """``vector[mask]`` (a copy)."""
    return _columns(vector.reshape(1, vector.shape[0]), mask)[0]


@_jit
def _solve(
    jacobian, x_dot, body_on, normal, point_jacobian, v0, blend, settings
):  # pragma: no cover - compiled
    """Eq 23 on ``jacobian`` (6, k): the task part ``J^# x_dot`` (k,), the homogeneous
    part (k,) and the damping of ``J^#``."""
    pinv, damping, _ = _damped_pinv(jacobian, settings[DAMPING], settings[SINGULAR_THRESHOLD])
    task = np.zeros(pinv.shape[0])  # pinv @ x_dot by loops (a BLAS call costs more here)
    for i in range(pinv.shape[0]):
        for j in range(pinv.shape[1]):
            task[i] += pinv[i, j] * x_dot[j]
    if not body_on or blend <= 0.0:
        return task, np.zeros_like(task), damping
    null = _nullspace_avoidance(
        pinv,
        jacobian,
        task,
        point_jacobian,
        normal,
        v0,
        blend,
        settings[NULLSPACE_DAMPING],
    )
    return task, null, damping


@_jit
def _saturate(
    q, q_lower, q_upper, dt, task, null, jacobian, x_dot, body_on, normal, point_jacobian, v0,
    blend, settings,
):  # fmt: skip  # pragma: no cover - compiled
    """Saturate joints that would cross a position bound and re-solve with the others:
    (task, null, saturated mask), saturated joints carry their bound in the task part."""
    n = q.shape[0]
    lo, hi = position_bounds(q, q_lower, q_upper, settings[POSITION_LIMIT_BUFFER], dt)
    saturated = np.zeros(n, dtype=np.bool_)
    if not outside(task + null, lo, hi).any():  # the common case: nothing to saturate
        return task, null, saturated
    fixed = np.zeros(n)
    for _ in range(n):
        dq = task + null
        violating = outside(dq, lo, hi)
        if not violating.any():
            break
        for i in range(n):
            if violating[i] and not saturated[i]:
                fixed[i] = min(max(dq[i], lo[i]), hi[i])
        saturated |= violating
        free = ~saturated
        task, null = fixed.copy(), np.zeros(n)
        if not free.any():
            break
        fixed_saturated = _entries(fixed, saturated)
        residual = x_dot - _columns(jacobian, saturated) @ fixed_saturated
        v0_free = v0
        if body_on:
            v0_free = v0 - normal @ (_columns(point_jacobian, saturated) @ fixed_saturated)
        free_point_jacobian = _columns(point_jacobian, free) if body_on else point_jacobian
        task_free, null_free, _ = _solve(
            _columns(jacobian, free),
            residual,
            body_on,
            normal,
            free_point_jacobian,
            v0_free,
            blend,
            settings,
        )
        k = 0
        for i in range(n):
            if free[i]:
                task[i] = task_free[k]
                null[i] = null_free[k]
                k += 1
    # scaling toward zero keeps every joint inside [lo, hi] (both contain 0)
    dq = task + null
    if outside(dq, lo, hi).any():
        for i in range(n):
            dq[i] = min(max(dq[i], lo[i]), hi[i])
        task, null = dq, np.zeros(n)
    return task, null, saturated


@_jit
def _scale(task, null, dq_max, settings):  # pragma: no cover - compiled
    """Joint velocity limits (``uniform`` or ``priority``): (dq, task scale)."""
    dq = task + null
    if settings[JOINT_VELOCITY_LIMITS] == 0.0:
        return dq, 1.0
    if settings[PRIORITY] == 0.0:
        scale = velocity_scale(dq, dq_max)
        return dq * scale, scale
    scale = velocity_scale(task, dq_max)
    task = task * scale
    fraction = 1.0  # the largest fraction of the null-space part that every joint allows
    for i in range(null.shape[0]):
        if null[i] > 1e-12:
            fraction = min(fraction, (dq_max[i] - task[i]) / null[i])
        elif null[i] < -1e-12:
            fraction = min(fraction, (-dq_max[i] - task[i]) / null[i])
    fraction = min(max(fraction, 0.0), 1.0)
    return task + fraction * null, scale


@_jit
def _approach_speed(obstacles, k, point_on_obstacle, normal):  # pragma: no cover - compiled
    """Speed [m/s] of obstacle ``k``'s material point at the witness point toward the
    robot along n0: ``n0 . (v + w x (p - c))`` (the obstacle's kernel row)."""
    r0 = point_on_obstacle[0] - obstacles[k, CENTER]
    r1 = point_on_obstacle[1] - obstacles[k, CENTER + 1]
    r2 = point_on_obstacle[2] - obstacles[k, CENTER + 2]
    v = obstacles[k, LINEAR_VELOCITY : LINEAR_VELOCITY + 3]
    w = obstacles[k, ANGULAR_VELOCITY : ANGULAR_VELOCITY + 3]
    v0, v1, v2 = v[0], v[1], v[2]
    w0, w1, w2 = w[0], w[1], w[2]
    return (
        normal[0] * (v0 + w1 * r2 - w2 * r1)
        + normal[1] * (v1 + w2 * r0 - w0 * r2)
        + normal[2] * (v2 + w0 * r1 - w1 * r0)
    )


# --- the step ---------------------------------------------------------------------------


@_jit
def fused_step(
    q, dt, q_lower, q_upper, dq_max,
    ee_position, ee_rotation, ee_jacobian, goal_rotation, reference,
    linear_ds, ds_matrix, ds_attractor, ds_velocity,
    modulate, obstacles,
    safety_on, ee_distance, ee_normal,
    body_on, body_distance, body_normal, body_jacobian, body_point_on_obstacle, body_obstacle,
    settings, out, saturated,
):  # fmt: skip  # pragma: no cover - compiled
    """One controller step after the kinematics, into ``out`` and ``saturated``.

    Args:
        q: Joint positions (n,) [rad]; ``dt`` the control period [s]; ``q_lower``,
            ``q_upper`` (n,) [rad], ``dq_max`` (n,) [rad/s] the robot's limits.
        ee_position, ee_rotation, ee_jacobian: xi_r (3,) [m], R (3, 3), J (6, n).
        goal_rotation: R_goal (3, 3); ``reference``: xi_d (3,) [m] from the last step.
        linear_ds: f(x) = -A (x - x*) with ``ds_matrix`` A (3, 3) [1/s] and
            ``ds_attractor`` x* (3,) [m] is evaluated here, and ``reference`` is
            re-anchored here. Otherwise ``reference`` is already re-anchored
            (:func:`reanchored`) and ``ds_velocity`` (3,) [m/s] is f there.
        modulate: apply Eq 3 with the obstacle rows ``obstacles`` (N, ROW_SIZE) (N may be 0).
        safety_on: the EE portion's critical point (``ee_distance`` [m], unit
            ``ee_normal`` (3,)) gives the safety velocity of Eq 25.
        body_on: the body's critical point (``body_distance`` [m], ``body_normal``
            (3,), ``body_jacobian`` J_0 (3, n), ``body_point_on_obstacle`` (3,) [m],
            row ``body_obstacle`` of ``obstacles``) drives the null-space term.
        settings: :func:`pack_settings` of the controller parameters.
        out: (VECTORS_SIZE + n,) float64, written: the vectors at REFERENCE,
            TASK_VELOCITY, SAFETY, NEXT_REFERENCE and JOINT_VELOCITY.
        saturated: (n,) bool, written: the joints saturated at a position bound.

    Returns:
        ``(scale, delta_h, delta_v, v0, damping)``: the velocity scale (of the task
        part in priority mode), Eq 24, Eq 22, Eq 22's v0 (+ approach speed) [m/s] and
        the damping of J^#.
    """
    jacobian = np.ascontiguousarray(ee_jacobian)

    # the reference (Eq 28's xi_d), re-anchored when the tracking error is too large
    if linear_ds:
        reference = reanchored(reference, ee_position, settings[MAX_TRACKING_ERROR])
    error = reference - ee_position

    # Eq 1 and 3 at the reference
    if linear_ds:
        f = np.empty(3)
        for i in range(3):
            f[i] = -(
                (reference[0] - ds_attractor[0]) * ds_matrix[i, 0]
                + (reference[1] - ds_attractor[1]) * ds_matrix[i, 1]
                + (reference[2] - ds_attractor[2]) * ds_matrix[i, 2]
            )
    else:
        f = ds_velocity.copy()
    max_speed = settings[MAX_EE_SPEED]
    if max_speed > 0.0:
        speed = math.sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2])
        if speed > max_speed:
            f = f * (max_speed / speed)
    if modulate and obstacles.shape[0] > 0:
        xi_dot = modulate_point(reference, f, obstacles, settings[ESCAPE_SPEED])
    else:
        xi_dot = f

    # the rotational part of x_dot_d: toward the goal orientation
    relative = np.empty((3, 3))  # R_goal R^T
    for i in range(3):
        for j in range(3):
            relative[i, j] = (
                goal_rotation[i, 0] * ee_rotation[j, 0]
                + goal_rotation[i, 1] * ee_rotation[j, 1]
                + goal_rotation[i, 2] * ee_rotation[j, 2]
            )
    omega = settings[ORIENTATION_GAIN] * log_so3(relative)
    omega_norm = math.sqrt(omega[0] * omega[0] + omega[1] * omega[1] + omega[2] * omega[2])
    if omega_norm > settings[MAX_EE_ANGULAR_SPEED]:
        omega = omega * (settings[MAX_EE_ANGULAR_SPEED] / omega_norm)

    # Eq 25-27: the safety velocity from the EE portion's clearance
    safety = np.zeros(3)
    if safety_on:
        sigma = _cosine_blend(
            ee_distance, settings[SAFETY_DISTANCE], settings[SAFETY_INFLUENCE_DISTANCE]
        )
        safety = (sigma * settings[SAFETY_VELOCITY]) * ee_normal
    linear_e = xi_dot + safety
    # Eq 28: x_dot = x_dot_e + K_a (xi_d - xi_r)
    x_dot = np.empty(6)
    x_dot[:3] = linear_e + settings[POSITION_GAIN] * error
    x_dot[3:] = omega

    # Eq 22 and 24 at the body's critical point
    blend = dv = v0 = 0.0
    if body_on:
        blend = _cosine_blend(
            body_distance, settings[CRITICAL_DISTANCE], settings[INFLUENCE_DISTANCE]
        )
        dv = _delta_v(body_distance, settings[CRITICAL_DISTANCE], settings[MAX_DELTA_V])
        v0 = dv * settings[NOMINAL_VELOCITY]
        if settings[TRACK_OBSTACLE_VELOCITY] != 0.0 and blend > 0.0:
            approach = _approach_speed(
                obstacles, body_obstacle, body_point_on_obstacle, body_normal
            )
            v0 += max(approach, 0.0)
        v0 = min(v0, settings[MAX_CRITICAL_SPEED])
    point_jacobian = np.ascontiguousarray(body_jacobian)

    # Eq 23, then the joint limits
    task, null, damping = _solve(
        jacobian, x_dot, body_on, body_normal, point_jacobian, v0, blend, settings
    )
    saturated[:] = False
    if settings[JOINT_POSITION_LIMITS] != 0.0:
        task, null, mask = _saturate(
            q, q_lower, q_upper, dt, task, null, jacobian, x_dot, body_on, body_normal,
            point_jacobian, v0, blend, settings,
        )  # fmt: skip
        saturated[:] = mask
    dq, scale = _scale(task, null, dq_max, settings)

    out[0:3] = reference  # the slices REFERENCE, TASK_VELOCITY, ... (module constants)
    out[3:9] = x_dot
    out[9:12] = safety
    # Eq 2: integrate the reference with the commanded EE velocity (before feedback)
    out[12:15] = reference + linear_e * (scale * dt)
    out[VECTORS_SIZE:] = dq
    return scale, blend, dv, v0, damping


drop_stale_cache(__file__, fused_step, (_kernels, _layout, limits, nullspace))
