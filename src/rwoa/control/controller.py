"""The whole-body controller of the paper (Section V, Eq 23-28) and its two baselines.

One class, three configurations (``make_controller``):

* ``"rwoa"``: modulated DS at the EE (Eq 3), safety velocity (Eq 25-27), pose feedback
  (Eq 28) and null-space avoidance of the body's critical point (Eq 20-24).
* ``"ds"``: the DS-only method of the paper's [25]: modulated DS + pose feedback, no
  null-space term, no safety velocity.
* ``"none"``: task-space tracking of the original, unmodulated DS.

Per step (``step(q, t, obstacles, dt)``):

1. Kinematics and distances at q (``robot.evaluate``): EE pose, J (6, n), the critical
   points of the body and EE portions.
2. The reference ``xi_d`` (Eq 2) is integrated from the commanded EE velocity. It is
   re-anchored onto the segment toward the measured position when
   ``|xi_d - xi_r| > max_tracking_error``, so a blocked arm does not wind up the
   reference.
3. ``xi_dot = M(xi_d)(f(xi_d) - xi_dot_c) + xi_dot_c`` (Eq 3) at the reference,
   ``omega_d = k_o log(R_goal R^T)``; ``x_dot_d = [xi_dot, omega_d]``.
4. ``x_dot_e = x_dot_d + x_dot_br`` (Eq 26-27); ``x_dot = x_dot_e + K_a [xi_d - xi_r; 0]``
   (Eq 28 read as CLIK; the rotational error is already in omega_d).
5. ``q_dot = J^# x_dot + delta_h (J_d0 N)^# (v0 - J_d0 J^# x_dot)`` (Eq 23) with damped
   inverses, then joint position and velocity limits (``rwoa.control.limits``).

Steps 2-5 run as one compiled call (``rwoa.control._step``, numba) unless the
controller is built with ``fused=False``, which runs the numpy reference of the same
math (``_reference_step``; the two agree to rounding). The peer methods replace
``_command`` and always run the reference. For a :class:`rwoa.ds.LinearDS` the DS is
evaluated inside the compiled call; any other DS is called from Python.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from rwoa._validate import finite_array
from rwoa.control import _step
from rwoa.control.limits import outside, position_bounds, velocity_scale
from rwoa.control.nullspace import (
    cosine_blend,
    damped_pinv,
    delta_v,
    nullspace_avoidance,
    safety_velocity,
)
from rwoa.control.params import ControllerParams
from rwoa.ds.base import DynamicalSystem, LinearDS
from rwoa.errors import InvalidInput
from rwoa.modulation import modulated_velocity, obstacle_rows
from rwoa.obstacles import Obstacle
from rwoa.rotations import as_rotation_matrix, log_so3

_FLOAT64 = np.dtype(np.float64)
_new_tuple = tuple.__new__

METHODS = ("none", "ds", "rwoa")
"""The paper's three methods (Section VI)."""
ALL_METHODS = (*METHODS, "apf", "neo")
"""With the peer methods of rwoa.control.peers."""


class StepInfo(NamedTuple):
    """What one control step computed (for logs and plots)."""

    ee_position: np.ndarray  # (3,) measured xi_r [m]
    reference: np.ndarray  # (3,) xi_d before this step's integration [m]
    task_velocity: np.ndarray  # (6,) x_dot of Eq 28 [m/s, rad/s]
    safety_velocity: np.ndarray  # (3,) x_dot_b of Eq 25 [m/s]
    ee: Any  # EE-portion critical point (rwoa.robot CriticalPoint) or None
    velocity_scale: float  # factor applied to the command (its task part in priority mode)
    saturated: np.ndarray  # (n,) bool: joints saturated at a position bound
    body: Any  # body critical point used by the null-space term, or None
    delta_h: float  # Eq 24
    delta_v: float  # Eq 22
    v0: float  # Eq 22 (+ obstacle approach speed if enabled) [m/s]
    damping: float  # damping used in J^#


class WholeBodyController:
    """Task-space DS tracking with optional EE modulation, safety velocity and null-space
    body avoidance. Use :func:`make_controller` to get the paper's three methods.

    ``fused=True`` runs everything after ``robot.evaluate`` as one compiled call (the
    first step in a process compiles it or loads it from numba's disk cache: seconds,
    or a fraction of a second); ``fused=False`` runs the numpy reference.
    """

    def __init__(
        self,
        robot,
        ds: DynamicalSystem,
        params: ControllerParams | None = None,
        *,
        modulate: bool,
        avoid_body: bool,
        safety: bool,
        target_orientation=None,
        name: str = "custom",
        fused: bool = True,
    ):
        if not callable(ds) or not hasattr(ds, "attractor"):
            raise InvalidInput("ds", ds, "a DynamicalSystem: callable with an attractor")
        if np.asarray(ds.attractor).shape != (3,):
            raise InvalidInput("ds.attractor", ds.attractor, "a 3-D position [m]")
        self.robot = robot
        self.ds = ds
        self.params = params if params is not None else ControllerParams()
        if not isinstance(self.params, ControllerParams):
            raise InvalidInput("params", params, "a ControllerParams or None")
        self.modulate = modulate
        self.avoid_body = avoid_body
        self.safety = safety
        self.name = name
        self.fused = bool(fused)
        self.target_rotation = (
            None
            if target_orientation is None
            else np.array(as_rotation_matrix(target_orientation), dtype=float, order="C")
        )
        p = self.params
        self._distance_range = max(p.influence_distance, p.safety_influence_distance)
        self._uses_distances = avoid_body or safety
        self._q_shape = (robot.dof,)
        self._wants_pairs = False  # peer methods that use every near pair set this
        # the compiled step is the base class's _command; peers replace _command
        self._fusable = type(self)._command is WholeBodyController._command
        self._settings = _step.pack_settings(self.params)  # the params as one row
        self._settings_of = self.params  # the params that _settings was packed from
        self.last: StepInfo | None = None
        self.reset()

    def reset(self) -> None:
        """Forget the reference; the next step re-anchors it at the measured pose."""
        self._reference: np.ndarray | None = None
        self._goal_rotation = self.target_rotation
        self.last = None

    # ------------------------------------------------------------------------------------
    def step(self, q, t: float, obstacles: Sequence[Obstacle], dt: float) -> np.ndarray:
        """Joint-velocity command (n,) [rad/s] for measured joints ``q`` (n,) at time ``t``
        [s], with obstacle snapshots at ``t``, for a control period ``dt`` [s]."""
        robot = self.robot
        if not (  # a C-contiguous float64 array (robot.evaluate rejects NaN and inf)
            type(q) is np.ndarray
            and q.dtype is _FLOAT64
            and q.shape == self._q_shape
            and q.flags.c_contiguous
        ):  # the fast check failed: the full one
            q = np.ascontiguousarray(q, dtype=float)
            if q.shape != (robot.dof,) or not np.isfinite(q).all():
                raise InvalidInput("q", q, f"{robot.dof} finite joint positions [rad]")
        if not dt > 0 or not math.isfinite(dt):
            raise InvalidInput("dt", dt, "a finite control period > 0 [s]")

        # the obstacles' kernel rows, packed once for the distances and the modulation
        rows = obstacle_rows(obstacles) if obstacles else _step.NO_OBSTACLES
        state = robot.evaluate(
            q,
            obstacles if self._uses_distances else (),
            self._distance_range,
            pairs=self._wants_pairs,
            rows=rows if self._uses_distances else None,
        )
        if self._reference is None:
            self._reference = state.ee_position.copy()
        if self._goal_rotation is None:
            self._goal_rotation = state.ee_rotation.copy()
        if self.fused and self._fusable:
            return self._fused_step(q, state, self._reference, obstacles, rows, float(dt))
        return self._reference_step(q, state, self._reference, obstacles, dt)

    def _fused_step(
        self, q, state, reference: np.ndarray, obstacles, rows: np.ndarray, dt: float
    ) -> np.ndarray:
        """Steps 2-5 of the module docstring as one call of ``_step.fused_step``, from the
        last step's reference ``xi_d`` (3,) [m]."""
        p, robot = self.params, self.robot
        if self._settings_of is not p:  # params were replaced
            self._settings, self._settings_of = _step.pack_settings(p), p
        ee_position, ee_rotation, ee_jacobian, body, ee, _ = state
        ds = self.ds
        if type(ds) is LinearDS and ds.attractor.shape == (3,):  # evaluated in the kernel
            linear, matrix, attractor, f = True, ds._matrix, ds.attractor, _step.NO_VECTOR
        else:
            reference = _step.reanchored(reference, ee_position, p.max_tracking_error)
            linear, matrix, attractor = False, _step.NO_MATRIX, _step.NO_VECTOR
            f = _ds_velocity(ds, reference)
        if not self.avoid_body:
            body = None
        safety = self.safety and ee is not None
        n = len(q)
        out, saturated = np.empty(_step.VECTORS_SIZE + n), np.empty(n, dtype=bool)
        scale, delta_h, delta_v_, v0, damping = _step.fused_step(
            q,
            dt,
            robot.q_lower,
            robot.q_upper,
            robot.dq_max,
            ee_position,
            ee_rotation,
            ee_jacobian,
            self._goal_rotation,
            reference,
            linear,
            matrix,
            attractor,
            f,
            self.modulate,
            rows,
            safety,
            ee.distance if safety else 0.0,
            ee.normal if safety else _step.NO_VECTOR,
            body is not None,
            0.0 if body is None else body.distance,
            _step.NO_VECTOR if body is None else body.normal,
            _step.NO_JACOBIAN if body is None else body.jacobian,
            _step.NO_VECTOR if body is None else body.point_on_obstacle,
            0 if body is None else body.obstacle_index,
            self._settings,
            out,
            saturated,
        )
        self._reference = out[_step.NEXT_REFERENCE]
        self.last = _new_tuple(  # a StepInfo, without its Python-level __new__
            StepInfo,
            (
                ee_position,
                out[_step.REFERENCE],
                out[_step.TASK_VELOCITY],
                out[_step.SAFETY],
                ee,
                scale,
                saturated,
                body,
                delta_h,
                delta_v_,
                v0,
                damping,
            ),
        )
        return out[_step.JOINT_VELOCITY]

    def _reference_step(self, q, state, reference: np.ndarray, obstacles, dt) -> np.ndarray:
        """Steps 2-5 of the module docstring in numpy: the reference of ``_fused_step``
        and the path of the peer methods (their own ``_command``)."""
        p = self.params
        xi_r = state.ee_position

        # Re-anchor the reference when tracking error grows too large (Eq 28's xi_d).
        error = reference - xi_r
        error_norm = math.sqrt(float(error @ error))
        if error_norm > p.max_tracking_error:
            reference = xi_r + error * (p.max_tracking_error / error_norm)
            error = reference - xi_r

        # Eq 1 and 3 at the reference.
        f = _ds_velocity(self.ds, reference)
        if p.max_ee_speed > 0:
            speed = math.sqrt(float(f @ f))
            if speed > p.max_ee_speed:
                f = f * (p.max_ee_speed / speed)
        xi_dot = modulated_velocity(reference, f, obstacles) if self.modulate and obstacles else f

        # Rotational part of x_dot_d: toward the goal orientation.
        omega = p.orientation_gain * log_so3(self._goal_rotation @ state.ee_rotation.T)
        omega_norm = math.sqrt(float(omega @ omega))
        if omega_norm > p.max_ee_angular_speed:
            omega = omega * (p.max_ee_angular_speed / omega_norm)

        # Eq 25-27: safety velocity from the EE portion's clearance.
        safety = np.zeros(3)
        if self.safety and state.ee is not None:
            safety = safety_velocity(
                state.ee.normal,
                state.ee.distance,
                p.safety_velocity,
                p.safety_distance,
                p.safety_influence_distance,
            )
        linear_e = xi_dot + safety
        # Eq 28: x_dot = x_dot_e + K_a (xi_d - xi_r).
        x_dot = np.concatenate((linear_e + p.position_gain * error, omega))

        dq, saturated, scale, info = self._command(q, state, x_dot, obstacles, dt)

        # Eq 2: integrate the reference with the commanded EE velocity (before feedback).
        self._reference = reference + linear_e * (scale * dt)
        self.last = StepInfo(xi_r, reference, x_dot, safety, state.ee, scale, saturated, *info)
        return dq

    def _command(self, q, state, x_dot, obstacles, dt):
        """Joint velocities for the task velocity ``x_dot`` (Eq 20-24 and the limits).

        Returns ``(dq, saturated, scale, (body, delta_h, delta_v, v0, damping))``.
        Subclasses (the peer methods) replace this.
        """
        p, robot = self.params, self.robot
        body = state.body if self.avoid_body else None
        blend = dv = v0 = 0.0
        if body is not None:
            blend = cosine_blend(body.distance, p.critical_distance, p.influence_distance)
            dv = delta_v(body.distance, p.critical_distance, p.max_delta_v)
            v0 = dv * p.nominal_velocity
            if p.track_obstacle_velocity and blend > 0:
                v0 += max(_approach_speed(obstacles[body.obstacle_index], body), 0.0)
            v0 = min(v0, p.max_critical_speed)

        task, null, damping = self._solve(state.ee_jacobian, x_dot, body, v0, blend, None)
        saturated = np.zeros(robot.dof, dtype=bool)
        if p.joint_position_limits:
            task, null, saturated = self._saturate(
                q, task, null, state.ee_jacobian, x_dot, body, v0, blend, dt
            )
        dq, scale = self._scale(task, null)
        return dq, saturated, scale, (body, blend, dv, v0, damping)

    def _scale(self, task, null=None):
        """Joint velocity limits: ``uniform`` scales the whole command by one factor;
        ``priority`` scales the task part to fit, then adds the largest fraction of the
        null-space part that still fits. Returns ``(dq, task scale)``."""
        dq = task if null is None else task + null
        if not self.params.joint_velocity_limits:
            return dq, 1.0
        dq_max = self.robot.dq_max
        if null is None or self.params.limit_mode == "uniform":
            scale = velocity_scale(dq, dq_max)
            return dq * scale, scale
        scale = velocity_scale(task, dq_max)
        task = task * scale
        up, down = null > 1e-12, null < -1e-12
        room = np.full(null.shape, np.inf)  # largest fraction each joint allows
        room[up] = (dq_max[up] - task[up]) / null[up]
        room[down] = (-dq_max[down] - task[down]) / null[down]
        fraction = float(np.clip(room.min(initial=1.0), 0.0, 1.0))
        return task + fraction * null, scale

    # ------------------------------------------------------------------------------------
    def _solve(self, jacobian, x_dot, body, v0, blend, free):
        """Eq 23 over the joints in ``free`` (bool mask) or all joints (None).

        Returns the task part ``J^# x_dot``, the homogeneous (null-space) part and the
        damping used in ``J^#``.
        """
        p = self.params
        if free is not None:
            jacobian = jacobian[:, free]
        inverse = damped_pinv(jacobian, p.damping, p.singular_threshold)
        task = inverse.pinv @ x_dot
        if body is None or blend <= 0:
            return task, np.zeros_like(task), inverse.damping
        point_jacobian = body.jacobian if free is None else body.jacobian[:, free]
        null = nullspace_avoidance(
            inverse.pinv,
            jacobian,
            task,
            point_jacobian,
            body.normal,
            v0,
            blend,
            p.nullspace_damping,
        )
        return task, null, inverse.damping

    def _saturate(self, q, task, null, jacobian, x_dot, body, v0, blend, dt):
        """Saturate joints that would cross a position bound and re-solve with the rest.

        Returns the task and null-space parts (saturated joints carry their bound in the
        task part) and the mask of saturated joints.
        """
        robot, p = self.robot, self.params
        lo, hi = position_bounds(q, robot.q_lower, robot.q_upper, p.position_limit_buffer, dt)
        violating = outside(task + null, lo, hi)
        saturated = np.zeros(robot.dof, dtype=bool)
        if not violating.any():  # the common case: nothing to saturate
            return task, null, saturated
        fixed = np.zeros(robot.dof)
        for _ in range(robot.dof):
            dq = task + null
            violating = outside(dq, lo, hi)
            if not violating.any():
                break
            newly = violating & ~saturated
            fixed[newly] = np.clip(dq[newly], lo[newly], hi[newly])
            saturated |= violating
            free = ~saturated
            task, null = fixed.copy(), np.zeros(robot.dof)
            if not free.any():
                break
            residual = x_dot - jacobian[:, saturated] @ fixed[saturated]
            v0_free = v0
            if body is not None:
                v0_free = v0 - float(body.normal @ (body.jacobian[:, saturated] @ fixed[saturated]))
            task_free, null_free, _ = self._solve(jacobian, residual, body, v0_free, blend, free)
            task[free], null[free] = task_free, null_free
        # Scaling toward zero keeps every joint inside [lo, hi] (both contain 0).
        dq = task + null
        if outside(dq, lo, hi).any():
            task, null = np.clip(dq, lo, hi), np.zeros(robot.dof)
        return task, null, saturated


def _ds_velocity(ds, reference: np.ndarray) -> np.ndarray:
    """``f(xi_d)`` (3,) [m/s] of any DS, checked: a finite velocity of shape (3,).

    A new C-contiguous, writable float64 array whatever the DS returns (so the compiled
    step sees one array type)."""
    f = np.array(ds(reference), dtype=float)
    if f.shape != (3,):
        raise InvalidInput("f_x", f, "a velocity of shape (3,)")
    if not math.isfinite(sum(f.tolist())):
        finite_array("f_x", f)  # raises, unless the sum of finite values overflowed
    return f


def _approach_speed(obstacle: Obstacle, point) -> float:
    """Speed [m/s] of the obstacle's material point at the witness point toward the robot
    along n0: ``n0 . (v + w x (p - c))``."""
    w, r = obstacle.angular_velocity, point.point_on_obstacle - obstacle.center
    v = obstacle.linear_velocity
    n = point.normal
    return float(
        n[0] * (v[0] + w[1] * r[2] - w[2] * r[1])
        + n[1] * (v[1] + w[2] * r[0] - w[0] * r[2])
        + n[2] * (v[2] + w[0] * r[1] - w[1] * r[0])
    )


def make_controller(
    name: str,
    robot,
    ds: DynamicalSystem,
    params: ControllerParams | dict | None = None,
    *,
    target_orientation=None,
    fused: bool = True,
) -> WholeBodyController:
    """A controller by name: the paper's ``"none"``, ``"ds"``, ``"rwoa"``, or the peer
    methods ``"apf"`` (Khatib's potential field) and ``"neo"`` (velocity-damper QP).

    ``target_orientation`` (quaternion wxyz or matrix) defaults to the EE orientation at
    the first step after ``reset()``. ``fused=False`` runs the paper's methods on the
    numpy reference instead of the compiled step (the peers always do).
    """
    if isinstance(params, dict):
        params = ControllerParams.from_dict(params)
    flags = {
        "none": dict(modulate=False, avoid_body=False, safety=False),
        "ds": dict(modulate=True, avoid_body=False, safety=False),
        "rwoa": dict(modulate=True, avoid_body=True, safety=True),
    }
    if name in flags:
        return WholeBodyController(
            robot,
            ds,
            params,
            target_orientation=target_orientation,
            name=name,
            fused=fused,
            **flags[name],
        )
    from rwoa.control.peers import PEERS  # peers subclass this module's controller

    if name in PEERS:
        return PEERS[name](robot, ds, params, target_orientation=target_orientation)
    raise InvalidInput("name", name, f"one of {list(ALL_METHODS)}")
