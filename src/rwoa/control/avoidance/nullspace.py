"""The paper's body avoidance through the null space of the EE task (Eq 15-24), and the
plain task-only solve, compiled (numba).

:func:`command` is Eq 22-24 at the body's critical point, Eq 23 with damped inverses
(the kernels of :mod:`rwoa.control.nullspace`), then the joint limits: position-limit
saturation with a re-solve over the free joints (after Flacco, De Luca & Khatib 2012)
and velocity scaling (``priority``, the default, or ``uniform``,
:mod:`rwoa.control.limits`), and last the posture term (beyond the paper): the joints
drawn back toward a rest posture in the null space of the EE task, in what the limits
leave, and only while no obstacle is within ``influence_distance``
(:func:`rwoa.control.nullspace.posture_weight`). Without a critical point (``body_on``
false) it is the task-only solve ``J^# x_dot`` with the same limits: :class:`TaskOnly`,
the strategy of the ``none`` and ``ds`` methods (without the posture term).

numba's disk cache is invalidated by changes to this file only: at import,
:func:`rwoa._numba.drop_stale_cache` deletes it when a source it calls into changes.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from rwoa import _layout
from rwoa._layout import ANGULAR_VELOCITY, CENTER, LINEAR_VELOCITY
from rwoa._numba import drop_stale_cache, jit
from rwoa.control import limits, nullspace
from rwoa.control.limits import outside, position_bounds, scale_to_limits, velocity_scale
from rwoa.control.nullspace import (
    _damped_pinv,
    _nullspace_avoidance,
    _nullspace_projection,
    cosine_blend,
    delta_v,
    posture_weight,
)
from rwoa.control.params import ControllerParams
from rwoa.control.strategy import Command, DistanceNeeds
from rwoa.errors import InvalidInput
from rwoa.obstacles import Obstacle

if TYPE_CHECKING:
    from rwoa.robot.model import KinematicState, RobotModel

# numba twins of the Python scalar rules (one source, so the same arithmetic)
_cosine_blend = jit(cosine_blend)
_delta_v = jit(delta_v)
_posture_weight = jit(posture_weight)

_new_tuple = tuple.__new__
"""Builds a Command without its Python-level ``__new__`` (0.2 us instead of 0.45 us; see
``rwoa.control.controller._new_tuple`` for the latency budget this is part of)."""

NO_VECTOR = np.zeros(3)
"""(3,) placeholder for an absent critical point's vectors, never read (writable, like
the arrays it stands for: one compiled specialization)."""
NO_JACOBIAN = np.zeros((3, 0))
"""Point Jacobian of an absent critical point, never read."""


@jit
def _columns(matrix: np.ndarray, mask: np.ndarray) -> np.ndarray:  # pragma: no cover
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


@jit
def _entries(vector: np.ndarray, mask: np.ndarray) -> np.ndarray:  # pragma: no cover
    """``vector[mask]`` (a copy)."""
    return _columns(vector.reshape(1, vector.shape[0]), mask)[0]


@jit
def _solve(
    jacobian: np.ndarray,
    x_dot: np.ndarray,
    body_on: bool,
    normal: np.ndarray,
    point_jacobian: np.ndarray,
    v0: float,
    blend: float,
    s: np.record,
) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:  # pragma: no cover - compiled
    """Eq 23 on ``jacobian`` (6, k): the task part ``J^# x_dot`` (k,), the homogeneous
    part (k,), the damping of ``J^#`` and ``J^#`` (k, 6); ``s`` is the settings record."""
    pinv, damping, _ = _damped_pinv(jacobian, s.damping, s.singular_threshold)
    task = np.zeros(pinv.shape[0])  # pinv @ x_dot by loops (a BLAS call costs more here)
    for i in range(pinv.shape[0]):
        for j in range(pinv.shape[1]):
            task[i] += pinv[i, j] * x_dot[j]
    if not body_on or blend <= 0.0:
        return task, np.zeros_like(task), damping, pinv
    null = _nullspace_avoidance(
        pinv, jacobian, task, point_jacobian, normal, v0, blend, s.nullspace_damping
    )
    return task, null, damping, pinv


@jit
def _saturate(
    q: np.ndarray,
    q_lower: np.ndarray,
    q_upper: np.ndarray,
    dt: float,
    task: np.ndarray,
    null: np.ndarray,
    jacobian: np.ndarray,
    x_dot: np.ndarray,
    body_on: bool,
    normal: np.ndarray,
    point_jacobian: np.ndarray,
    v0: float,
    blend: float,
    s: np.record,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # pragma: no cover - compiled
    """Saturate joints that would cross a position bound and re-solve with the others:
    (task, null, saturated mask), saturated joints carry their bound in the task part."""
    n = q.shape[0]
    lo, hi = position_bounds(q, q_lower, q_upper, s.position_limit_buffer, dt)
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
        task_free, null_free, _, _ = _solve(
            _columns(jacobian, free), residual, body_on, normal, free_point_jacobian,
            v0_free, blend, s,
        )  # fmt: skip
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


@jit
def _add_within(
    dq: np.ndarray, extra: np.ndarray, lo: np.ndarray, hi: np.ndarray
) -> np.ndarray:  # pragma: no cover - compiled
    """``dq + f extra`` (n,) with the largest ``f <= 1`` that keeps every joint within
    ``[lo, hi]`` (``dq`` is within them, so an ``f >= 0`` exists); the clip removes
    rounding only."""
    n = dq.shape[0]
    fraction = 1.0
    for i in range(n):
        if extra[i] > 1e-12:
            fraction = min(fraction, (hi[i] - dq[i]) / extra[i])
        elif extra[i] < -1e-12:
            fraction = min(fraction, (lo[i] - dq[i]) / extra[i])
    fraction = max(fraction, 0.0)
    out = np.empty(n)
    for i in range(n):
        out[i] = min(max(dq[i] + fraction * extra[i], lo[i]), hi[i])
    return out


@jit
def _posture(
    q: np.ndarray,
    rest: np.ndarray,
    weight: float,
    jacobian: np.ndarray,
    pinv: np.ndarray,
    saturated: np.ndarray,
    s: np.record,
) -> np.ndarray:  # pragma: no cover - compiled
    """The posture term ``w k_p N (q_rest - q)`` (n,) [rad/s], ``N = I - J^# J`` over the
    joints not saturated at a position bound (zero on those; none when no more joints
    are free than the task has rows); ``pinv`` is J^# of all joints."""
    n, m = q.shape[0], jacobian.shape[0]
    out = np.zeros(n)
    free = ~saturated
    count = free.sum()
    if count <= m:
        return out
    sub_jacobian = jacobian
    if count < n:  # the saturated joints' columns out, and J^# of the rest
        sub_jacobian = _columns(jacobian, free)
        pinv, _, _ = _damped_pinv(sub_jacobian, s.damping, s.singular_threshold)
    pull = np.empty(count)
    k = 0
    for i in range(n):
        if free[i]:
            pull[k] = weight * s.posture_gain * (rest[i] - q[i])
            k += 1
    projected = _nullspace_projection(pinv, sub_jacobian, pull)
    k = 0
    for i in range(n):
        if free[i]:
            out[i] = projected[k]
            k += 1
    return out


@jit
def _bounds(
    q: np.ndarray,
    q_lower: np.ndarray,
    q_upper: np.ndarray,
    dq_max: np.ndarray,
    dt: float,
    s: np.record,
) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover - compiled
    """The joint-velocity bounds (lo, hi) (n,) [rad/s] of the limits that are on."""
    n = q.shape[0]
    lo, hi = np.full(n, -np.inf), np.full(n, np.inf)
    if s.joint_position_limits:
        lo, hi = position_bounds(q, q_lower, q_upper, s.position_limit_buffer, dt)
    if s.joint_velocity_limits:
        lo, hi = np.maximum(lo, -dq_max), np.minimum(hi, dq_max)
    return lo, hi


@jit
def _prioritized(
    q: np.ndarray,
    q_lower: np.ndarray,
    q_upper: np.ndarray,
    dq_max: np.ndarray,
    dt: float,
    jacobian: np.ndarray,
    x_dot: np.ndarray,
    body_on: bool,
    normal: np.ndarray,
    point_jacobian: np.ndarray,
    v0: float,
    blend: float,
    s: np.record,
    dq: np.ndarray,
    saturated: np.ndarray,
) -> tuple[float, float, np.ndarray]:  # pragma: no cover - compiled
    """The ``priority`` limits: the EE task first, the body term in what is left.

    1. The task part ``J^# x_dot`` alone is saturated at the position bounds (re-solved
       over the free joints) and scaled for the velocity limits: exactly the command of
       the task-only solve (the ``ds`` method) under the same limits.
    2. Eq 23's homogeneous term at the body's critical point, in the null space of the
       free joints' Jacobian (zero on the saturated ones; none when no more joints are
       free than the task has rows), for the scaled task.
    3. The largest fraction ``<= 1`` of it that keeps every joint within both bounds
       (the task part alone is within them, so a fraction >= 0 exists).

    (:func:`command` then adds the posture term the same way.)

    Writes ``dq`` and ``saturated`` (n,); returns ``(task scale, damping of J^#, J^#)``.
    """
    n = q.shape[0]
    task, _, damping, pinv = _solve(jacobian, x_dot, False, normal, point_jacobian, v0, blend, s)
    mask = np.zeros(n, dtype=np.bool_)
    if s.joint_position_limits:
        task, _, mask = _saturate(
            q, q_lower, q_upper, dt, task, np.zeros(n), jacobian, x_dot, False, normal,
            point_jacobian, v0, blend, s,
        )  # fmt: skip
    scale = 1.0
    if s.joint_velocity_limits:
        scale = velocity_scale(task, dq_max)
        task = task * scale  # toward zero: still within the position bounds
    lo, hi = _bounds(q, q_lower, q_upper, dq_max, dt, s)
    saturated[:] = mask
    null = np.zeros(n)
    free = ~mask
    # with no more free joints than task rows there is no null space; a damped J^# of a
    # square, near-singular J would let the body term leak into the EE velocity
    if body_on and blend > 0.0 and not mask.any():  # all joints free: J^# as it is
        null = _nullspace_avoidance(
            pinv, jacobian, task, point_jacobian, normal, v0, blend, s.nullspace_damping
        )
    elif body_on and blend > 0.0 and free.sum() > jacobian.shape[0]:
        free_jacobian = _columns(jacobian, free)
        free_pinv, _, _ = _damped_pinv(free_jacobian, s.damping, s.singular_threshold)
        v0_free = v0 - normal @ (_columns(point_jacobian, mask) @ _entries(task, mask))
        null_free = _nullspace_avoidance(
            free_pinv, free_jacobian, _entries(task, free), _columns(point_jacobian, free),
            normal, v0_free, blend, s.nullspace_damping,
        )  # fmt: skip
        k = 0
        for i in range(n):
            if free[i]:
                null[i] = null_free[k]
                k += 1
    dq[:] = _add_within(task, null, lo, hi)  # the largest fraction every joint allows
    return scale, damping, pinv


@jit
def approach_speed(
    obstacles: np.ndarray, k: int, point_on_obstacle: np.ndarray, normal: np.ndarray
) -> float:  # pragma: no cover - compiled
    """Speed [m/s] of obstacle ``k``'s material point at the witness point toward the
    robot along n0: ``n0 . (v + w x (p - c))`` (the obstacle's kernel row)."""
    r0 = point_on_obstacle[0] - obstacles[k, CENTER]
    r1 = point_on_obstacle[1] - obstacles[k, CENTER + 1]
    r2 = point_on_obstacle[2] - obstacles[k, CENTER + 2]
    v0 = obstacles[k, LINEAR_VELOCITY]
    v1 = obstacles[k, LINEAR_VELOCITY + 1]
    v2 = obstacles[k, LINEAR_VELOCITY + 2]
    w0 = obstacles[k, ANGULAR_VELOCITY]
    w1 = obstacles[k, ANGULAR_VELOCITY + 1]
    w2 = obstacles[k, ANGULAR_VELOCITY + 2]
    return (
        normal[0] * (v0 + w1 * r2 - w2 * r1)
        + normal[1] * (v1 + w2 * r0 - w0 * r2)
        + normal[2] * (v2 + w0 * r1 - w1 * r0)
    )


@jit
def command(
    q: np.ndarray,
    dt: float,
    q_lower: np.ndarray,
    q_upper: np.ndarray,
    dq_max: np.ndarray,
    ee_jacobian: np.ndarray,
    x_dot: np.ndarray,
    body_on: bool,
    body_distance: float,
    body_normal: np.ndarray,
    body_jacobian: np.ndarray,
    body_point_on_obstacle: np.ndarray,
    body_obstacle: int,
    obstacles: np.ndarray,
    posture_on: bool,
    rest: np.ndarray,
    clearance: float,
    settings: np.ndarray,
    dq: np.ndarray,
    saturated: np.ndarray,
) -> tuple[float, float, float, float, float]:  # pragma: no cover - compiled
    """Joint velocities for the task velocity ``x_dot`` (6,) (Eq 22-24, 23 and limits).

    Args:
        q: Joint positions (n,) [rad]; ``dt`` the control period [s]; ``q_lower``,
            ``q_upper`` (n,) [rad], ``dq_max`` (n,) [rad/s] the robot's limits.
        ee_jacobian: J (6, n), world-aligned at the EE point.
        body_on: the body's critical point (``body_distance`` [m], ``body_normal``
            (3,), ``body_jacobian`` J_0 (3, n), ``body_point_on_obstacle`` (3,) [m],
            row ``body_obstacle`` of ``obstacles`` (N, ROW_SIZE)) drives the null-space
            term; otherwise the task-only solve.
        posture_on: the posture term toward ``rest`` (n,) [rad] is added last, weighted
            by :func:`posture_weight` of ``clearance`` [m], the distance of the
            closest obstacle to the robot (inf: none near); otherwise ``rest`` is not
            read.
        settings: ``rwoa.control.params.pack_settings`` of the controller parameters.
        dq: (n,) float64, written: the joint velocity [rad/s].
        saturated: (n,) bool, written: the joints saturated at a position bound.
            (Written in place: returning the two arrays costs 0.7 us more per call.)

    Returns:
        ``(scale, delta_h, delta_v, v0, damping)``: the velocity scale (of the task
        part in priority mode), Eq 24, Eq 22, Eq 22's v0 (+ approach speed) [m/s] and
        the damping of J^#.
    """
    s = settings[0]
    jacobian = np.ascontiguousarray(ee_jacobian)

    # Eq 22 and 24 at the body's critical point
    blend = dv = v0 = 0.0
    if body_on:
        blend = _cosine_blend(body_distance, s.critical_distance, s.influence_distance)
        dv = _delta_v(body_distance, s.critical_distance, s.max_delta_v)
        v0 = dv * s.nominal_velocity
        if s.track_obstacle_velocity and blend > 0.0:
            approach = approach_speed(obstacles, body_obstacle, body_point_on_obstacle, body_normal)
            v0 += max(approach, 0.0)
        v0 = min(v0, s.max_critical_speed)
    point_jacobian = np.ascontiguousarray(body_jacobian)

    if s.priority:  # the joint limits keep the task before the body term
        scale, damping, pinv = _prioritized(
            q, q_lower, q_upper, dq_max, dt, jacobian, x_dot, body_on, body_normal,
            point_jacobian, v0, blend, s, dq, saturated,
        )  # fmt: skip
    else:  # uniform: Eq 23, then the joint limits on the whole command
        task, null, damping, pinv = _solve(
            jacobian, x_dot, body_on, body_normal, point_jacobian, v0, blend, s
        )
        saturated[:] = False
        if s.joint_position_limits:
            task, null, mask = _saturate(
                q, q_lower, q_upper, dt, task, null, jacobian, x_dot, body_on, body_normal,
                point_jacobian, v0, blend, s,
            )  # fmt: skip
            saturated[:] = mask
        dq[:], scale = scale_to_limits(task + null, dq_max, s.joint_velocity_limits)

    # the posture term, last and in what the limits leave (in either mode)
    if posture_on and s.posture_gain > 0.0:
        weight = _posture_weight(clearance, s.influence_distance, s.posture_fade_distance)
        if weight > 0.0:
            lo, hi = _bounds(q, q_lower, q_upper, dq_max, dt, s)
            dq[:] = _add_within(dq, _posture(q, rest, weight, jacobian, pinv, saturated, s), lo, hi)
    return scale, blend, dv, v0, damping


class NullSpaceAvoidance:
    """The paper's body avoidance (Eq 15-24): the body's critical point C0 is pushed
    along n0 at v0 (Eq 22) through the null space of the EE task, blended in by
    delta_h (Eq 24), with damped inverses and the joint limits; then the posture term
    toward :attr:`rest_posture` (``ControllerParams.posture_gain``, beyond the paper)."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        """Forget the rest posture (``WholeBodyController.reset``): the next step's
        joints become it, unless ``ControllerParams.rest_posture`` names one."""
        self._start: np.ndarray | None = None
        self._rest: np.ndarray | None = None
        self._rest_of: ControllerParams | None = None  # the params _rest was made for

    @property
    def rest_posture(self) -> np.ndarray | None:
        """q_rest (n,) [rad] of the last step, or None before the first step."""
        return None if self._rest is None else self._rest.copy()

    def distances(self, params: ControllerParams) -> DistanceNeeds:
        """The critical points within d_i (``influence_distance``), and, while the
        posture term is on, within the band where it fades in
        (``posture_fade_distance`` more)."""
        reach = params.influence_distance
        if params.posture_gain > 0.0:
            reach += params.posture_fade_distance
        return DistanceNeeds(reach, pairs=False)

    def _rest_posture(self, robot: RobotModel, params: ControllerParams, q: np.ndarray):
        """q_rest (n,): ``params.rest_posture``, else the joints of the first step."""
        if self._start is None:
            self._start = q.copy()
        if self._rest_of is not params:  # first step, or the params were replaced
            rest = self._start
            if params.rest_posture is not None:
                rest = np.array(params.rest_posture, dtype=float)
                if rest.shape != (robot.dof,):
                    raise InvalidInput(
                        "rest_posture", params.rest_posture, f"{robot.dof} joint positions [rad]"
                    )
            self._rest, self._rest_of = rest, params
        return self._rest

    def command(
        self,
        robot: RobotModel,
        params: ControllerParams,
        state: KinematicState,
        q: np.ndarray,
        dt: float,
        obstacles: Sequence[Obstacle],
        rows: np.ndarray,
        x_dot: np.ndarray,
    ) -> Command:
        """Eq 23 at the body's critical point ``state.body`` (task only without one),
        then the posture term, weighted by the closer of the body and EE critical
        points."""
        body, ee = state.body, state.ee
        rest = self._rest_posture(robot, params, q)
        clearance = math.inf
        if body is not None:
            clearance = body.distance
        if ee is not None and ee.distance < clearance:
            clearance = ee.distance
        dq, saturated = np.empty(robot.dof), np.empty(robot.dof, dtype=np.bool_)
        if body is None:
            scale, delta_h, delta_v_, v0, damping = command(
                q, dt, robot.q_lower, robot.q_upper, robot.dq_max, state.ee_jacobian, x_dot,
                False, 0.0, NO_VECTOR, NO_JACOBIAN, NO_VECTOR, 0, rows, True, rest, clearance,
                params.settings, dq, saturated,
            )  # fmt: skip
        else:
            scale, delta_h, delta_v_, v0, damping = command(
                q, dt, robot.q_lower, robot.q_upper, robot.dq_max, state.ee_jacobian, x_dot,
                True, body.distance, body.normal, body.jacobian, body.point_on_obstacle,
                body.obstacle_index, rows, True, rest, clearance, params.settings, dq,
                saturated,
            )  # fmt: skip
        return _new_tuple(Command, (dq, saturated, scale, body, delta_h, delta_v_, v0, damping))


class TaskOnly:
    """No body avoidance: ``J^# x_dot`` with a damped inverse and the joint limits (the
    ``none`` and ``ds`` methods; avoidance, if any, is in the task velocity)."""

    def distances(self, params: ControllerParams) -> DistanceNeeds:
        """No distances."""
        return DistanceNeeds(0.0, pairs=False)

    def command(
        self,
        robot: RobotModel,
        params: ControllerParams,
        state: KinematicState,
        q: np.ndarray,
        dt: float,
        obstacles: Sequence[Obstacle],
        rows: np.ndarray,
        x_dot: np.ndarray,
    ) -> Command:
        """Eq 23 without its homogeneous term."""
        return _task_only(robot, params, state, q, dt, rows, x_dot)


def _task_only(
    robot: RobotModel,
    params: ControllerParams,
    state: KinematicState,
    q: np.ndarray,
    dt: float,
    rows: np.ndarray,
    x_dot: np.ndarray,
) -> Command:
    """:func:`command` without a critical point."""
    dq, saturated = np.empty(robot.dof), np.empty(robot.dof, dtype=np.bool_)
    scale, delta_h, delta_v_, v0, damping = command(
        q, dt, robot.q_lower, robot.q_upper, robot.dq_max, state.ee_jacobian, x_dot,
        False, 0.0, NO_VECTOR, NO_JACOBIAN, NO_VECTOR, 0, rows, False, q, math.inf,
        params.settings, dq, saturated,
    )  # fmt: skip
    return _new_tuple(Command, (dq, saturated, scale, None, delta_h, delta_v_, v0, damping))


drop_stale_cache(__file__, command, (_layout, limits, nullspace))
