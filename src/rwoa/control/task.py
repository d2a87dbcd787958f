"""The desired task velocity of one control step, compiled (numba): Eq 1-3, 25-28.

:func:`task_velocity` is everything the controller computes between the kinematics and
the avoidance strategy, in this order:

1. re-anchoring of the reference xi_d (Eq 28's reference, ``max_tracking_error``);
2. the DS velocity f(xi_d) (Eq 1) for a :class:`rwoa.ds.LinearDS` (other DS are called
   from Python and their velocity is passed in), capped at ``max_ee_speed``;
3. the modulation of Eq 3 (``rwoa.modulation.modulate_point``);
4. omega_d = k_o log(R_goal R^T) (:func:`rwoa.rotations.log_so3_array`, compiled here),
   capped at ``max_ee_angular_speed``;
5. the safety velocity (Eq 25-26) and the task velocity x_dot of Eq 28.

The strategy then gives the joint velocity and the task scale s; the next call
integrates the reference, ``xi_d + x_dot_e s dt`` (Eq 2), from this call's output.

numba's disk cache is invalidated by changes to this file only, but the compiled code
contains what it calls from other files: at import, :func:`rwoa._numba.drop_stale_cache`
deletes this module's cache when one of those sources has changed.
"""

from __future__ import annotations

import math
import sys

import numpy as np

from rwoa import _layout, rotations
from rwoa._layout import ROW_SIZE
from rwoa._numba import drop_stale_cache, jit
from rwoa.control import nullspace
from rwoa.control.nullspace import cosine_blend
from rwoa.modulation import modulate_point
from rwoa.rotations import log_so3_array

# numba twins of the Python functions (one source, so the same arithmetic)
_cosine_blend = jit(cosine_blend)
_log_so3 = jit(log_so3_array)

# Placeholders for absent inputs, never read. Writable like the arrays they stand for
# (numba compiles read-only arrays as another type: a second specialization).
NO_VECTOR = np.zeros(3)
"""(3,) for an absent critical point's normal, DS attractor or DS velocity."""
NO_MATRIX = np.zeros((3, 3))
"""(3, 3) for an absent DS matrix."""
NO_OBSTACLES = np.zeros((0, ROW_SIZE))
"""(0, ROW_SIZE) obstacle rows, read-only like those of ``rwoa.modulation`` (one
compiled specialization)."""
NO_OBSTACLES.flags.writeable = False

# the output vector of task_velocity: four 3-vectors (x_dot takes two), at these offsets
REFERENCE = 0
"""xi_d (3,) [m], re-anchored, before this step's integration."""
TASK_VELOCITY = 3
"""x_dot (6,) of Eq 28 [m/s, rad/s]."""
SAFETY = 9
"""x_dot_b (3,) of Eq 25 [m/s]."""
EE_VELOCITY = 12
"""x_dot_e (3,) of Eq 27 [m/s]: the velocity the reference is integrated with (Eq 2)."""
VECTORS_SIZE = 15


@jit
def reanchored(
    reference: np.ndarray, ee_position: np.ndarray, max_tracking_error: float
) -> np.ndarray:  # pragma: no cover - compiled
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


@jit
def task_velocity(
    ee_position: np.ndarray,
    ee_rotation: np.ndarray,
    goal_rotation: np.ndarray,
    previous: np.ndarray,
    step_scale: float,
    linear_ds: bool,
    ds_matrix: np.ndarray,
    ds_attractor: np.ndarray,
    ds_velocity: np.ndarray,
    modulate: bool,
    obstacles: np.ndarray,
    safety_on: bool,
    ee_distance: float,
    ee_normal: np.ndarray,
    escape_speed: float,
    settings: np.ndarray,
    out: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """The desired task velocity of Eq 28 from the measured EE pose.

    Args:
        ee_position, ee_rotation: xi_r (3,) [m] and R (3, 3) (world <- EE).
        goal_rotation: R_goal (3, 3).
        previous, step_scale: the last step's output (VECTORS_SIZE,) and its s dt [s]:
            the reference is ``xi_d + x_dot_e s dt`` from it (Eq 2).
        linear_ds: f(x) = -A (x - x*) with ``ds_matrix`` A (3, 3) [1/s] and
            ``ds_attractor`` x* (3,) [m] is evaluated here, and the reference is
            re-anchored here. Otherwise the reference is already re-anchored
            (:func:`reanchored`) and ``ds_velocity`` (3,) [m/s] is f there.
        modulate: apply Eq 3 with the obstacle rows ``obstacles`` (N, ROW_SIZE) (N may be 0).
        safety_on: the EE portion's critical point (``ee_distance`` [m], unit
            ``ee_normal`` (3,)) gives the safety velocity of Eq 25.
        escape_speed: the modulation's escape speed [m/s] inside an obstacle.
        settings: ``rwoa.control.params.pack_settings`` of the controller parameters.
        out: (VECTORS_SIZE,) float64, written: xi_d at REFERENCE, x_dot at
            TASK_VELOCITY, x_dot_b at SAFETY, x_dot_e at EE_VELOCITY. (One array
            written in place: returning four arrays costs 1.5 us more per call.)
    """
    s = settings[0]
    # Eq 2: the reference integrated with the last commanded EE velocity (before feedback)
    reference = np.empty(3)
    for i in range(3):
        reference[i] = previous[REFERENCE + i] + previous[EE_VELOCITY + i] * step_scale
    # the reference (Eq 28's xi_d), re-anchored when the tracking error is too large
    if linear_ds:
        reference = reanchored(reference, ee_position, s.max_tracking_error)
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
    if s.max_ee_speed > 0.0:
        speed = math.sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2])
        if speed > s.max_ee_speed:
            f = f * (s.max_ee_speed / speed)
    if modulate and obstacles.shape[0] > 0:
        xi_dot = modulate_point(reference, f, obstacles, escape_speed)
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
    omega = s.orientation_gain * _log_so3(relative)
    omega_norm = math.sqrt(omega[0] * omega[0] + omega[1] * omega[1] + omega[2] * omega[2])
    if omega_norm > s.max_ee_angular_speed:
        omega = omega * (s.max_ee_angular_speed / omega_norm)

    # Eq 25-27: the safety velocity from the EE portion's clearance
    safety = np.zeros(3)
    if safety_on:
        sigma = _cosine_blend(ee_distance, s.safety_distance, s.safety_influence_distance)
        safety = (sigma * s.safety_velocity) * ee_normal
    linear_e = xi_dot + safety
    out[REFERENCE : REFERENCE + 3] = reference
    # Eq 28: x_dot = x_dot_e + K_a (xi_d - xi_r)
    out[TASK_VELOCITY : TASK_VELOCITY + 3] = linear_e + s.position_gain * error
    out[TASK_VELOCITY + 3 : TASK_VELOCITY + 6] = omega
    out[SAFETY : SAFETY + 3] = safety
    out[EE_VELOCITY : EE_VELOCITY + 3] = linear_e


drop_stale_cache(
    __file__,
    task_velocity,
    (_layout, rotations, nullspace, sys.modules[modulate_point.py_func.__module__]),
)
