"""The whole-body controller of the paper (Section V, Eq 25-28), composed of a robot, a
DS, an avoidance strategy and parameters.

Per step (``step(q, t, obstacles, dt)``):

1. Kinematics and distances at q (``robot.evaluate``), as many as the strategy and the
   safety velocity need: EE pose, J (6, n), the critical points of the body and EE
   portions, and every near pair if the strategy asks for them.
2. The desired task velocity (:func:`rwoa.control.task.task_velocity`, compiled): the
   reference ``xi_d`` (Eq 2) re-anchored onto the segment toward the measured position
   when ``|xi_d - xi_r| > max_tracking_error`` (a blocked arm does not wind up the
   reference); ``xi_dot = M(xi_d)(f(xi_d) - xi_dot_c) + xi_dot_c`` (Eq 3) at the
   reference if the DS is modulated, ``omega_d = k_o log(R_goal R^T)``;
   ``x_dot_e = [xi_dot + x_dot_b]`` (Eq 25-27, if the safety velocity is on);
   ``x_dot = x_dot_e + K_a [xi_d - xi_r; 0]`` (Eq 28 read as CLIK; the rotational
   error is already in omega_d).
3. The strategy's joint velocity for x_dot (``rwoa.control.strategy``): for the paper,
   ``q_dot = J^# x_dot + delta_h (J_d0 N)^# (v0 - J_d0 J^# x_dot)`` (Eq 23) with damped
   inverses and the joint limits (``rwoa.control.avoidance.nullspace``).
4. The reference is integrated with the commanded EE velocity, ``xi_d + x_dot_e s dt``
   (Eq 2; s is the strategy's task scale).

The methods by name (``make_controller``) are in the registry :mod:`rwoa.methods`. For a
:class:`rwoa.ds.LinearDS` the DS is evaluated inside the compiled call; any other DS is
called from Python.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from rwoa import methods
from rwoa._layout import ROW_SIZE
from rwoa._validate import finite_array
from rwoa.control import task
from rwoa.control.params import ControllerParams
from rwoa.control.strategy import AvoidanceStrategy
from rwoa.ds.base import DynamicalSystem, LinearDS
from rwoa.errors import InvalidInput, NonFiniteResult
from rwoa.modulation import DEFAULT_ESCAPE_SPEED, PackedObstacles, obstacle_rows
from rwoa.obstacles import Obstacle
from rwoa.rotations import as_rotation_matrix

if TYPE_CHECKING:
    from rwoa.robot.model import CriticalPoint, RobotModel

_FLOAT64 = np.dtype(np.float64)
_new_tuple = tuple.__new__
"""Builds a NamedTuple without its Python-level ``__new__``: 0.2 us instead of 0.45 us
(StepInfo, 12 fields) on the development machine, where composing the step of two
compiled calls and a strategy costs 2.5-3 us more than the former single fused call on a
28 us step (``rwoa bench latency``, N = 1: 36.7 us before): every 0.25 us counts toward
the 10% budget."""


class StepInfo(NamedTuple):
    """What one control step computed (for logs and plots)."""

    ee_position: np.ndarray  # (3,) measured xi_r [m]
    reference: np.ndarray  # (3,) xi_d before this step's integration [m]
    task_velocity: np.ndarray  # (6,) x_dot of Eq 28 [m/s, rad/s]
    safety_velocity: np.ndarray  # (3,) x_dot_b of Eq 25 [m/s]
    ee: CriticalPoint | None  # EE-portion critical point, or None
    velocity_scale: float  # factor applied to the command (its task part in priority mode)
    saturated: np.ndarray  # (n,) bool: joints saturated at a position bound
    body: CriticalPoint | None  # critical point the strategy acted on, or None
    delta_h: float  # Eq 24
    delta_v: float  # Eq 22
    v0: float  # Eq 22 (+ obstacle approach speed if enabled) [m/s]
    damping: float  # damping used in J^#


class WholeBodyController:
    """Task-space DS tracking, with the EE's DS optionally modulated (Eq 3) and the
    safety velocity (Eq 25) optionally on, and an avoidance strategy that maps the task
    velocity to joints. :func:`make_controller` builds the registered methods.

    The first step in a process compiles the kernels or loads them from numba's disk
    cache (seconds, or a fraction of a second).
    """

    def __init__(
        self,
        robot: RobotModel,
        ds: DynamicalSystem,
        strategy: AvoidanceStrategy,
        params: ControllerParams | None = None,
        *,
        modulate: bool,
        safety: bool,
        target_orientation: np.ndarray | None = None,
        name: str = "custom",
        measured_reference: bool = False,
        catch_up: float = 1.0,
    ):
        if not callable(ds) or not hasattr(ds, "attractor"):
            raise InvalidInput("ds", ds, "a DynamicalSystem: callable with an attractor")
        if np.asarray(ds.attractor).shape != (3,):
            raise InvalidInput("ds.attractor", ds.attractor, "a 3-D position [m]")
        if not isinstance(strategy, AvoidanceStrategy):
            raise InvalidInput("strategy", strategy, "an AvoidanceStrategy (distances, command)")
        self.robot = robot
        self.ds = ds
        self.strategy = strategy
        self.params = params if params is not None else ControllerParams()
        if not isinstance(self.params, ControllerParams):
            raise InvalidInput("params", params, "a ControllerParams or None")
        self.modulate = bool(modulate)
        self.safety = bool(safety)
        self.measured_reference = bool(measured_reference)
        """Whether each step computes the task velocity at the measured EE position
        (the reference is re-anchored there) instead of at the integrated xi_d."""
        self.catch_up = methods.checked_catch_up(catch_up)
        """Most pace factor sigma of the DS after a detour (1: off). A nominal EE point
        follows the DS alone from the first step; while the EE is farther from the
        attractor than it (r > r_nom), the task velocity (linear and angular) is scaled by
        ``sigma = min(catch_up, r / r_nom)`` (the linear part at most ``max_ee_speed``):
        the same field lines at a faster pace, so the DS's convergence is kept."""
        self.name = name
        self.target_rotation = (
            None
            if target_orientation is None
            else np.array(as_rotation_matrix(target_orientation), dtype=float, order="C")
        )
        self._set_goal = getattr(strategy, "set_goal", None)  # a strategy that plans to it
        self._q_shape = (robot.dof,)
        self._distances_of: ControllerParams | None = None  # params _distances was made for
        self.last: StepInfo | None = None
        self.reset()

    def reset(self) -> None:
        """Forget the reference; the next step re-anchors it at the measured pose."""
        self._vectors: np.ndarray | None = None  # the last step's task.task_velocity output
        self._step_scale = 0.0  # s dt of the last step: xi_d += x_dot_e s dt (Eq 2)
        self.goal_rotation: np.ndarray | None = self.target_rotation
        """R_goal (3, 3): ``target_orientation``, else the EE's at the first step."""
        self.last = None
        self._nominal: np.ndarray | None = None  # the undisturbed DS's EE point (catch_up)
        strategy_reset = getattr(self.strategy, "reset", None)
        if callable(strategy_reset):  # a strategy with a state of its own
            strategy_reset()

    @property
    def reference(self) -> np.ndarray | None:
        """xi_d (3,) [m] for the next step: the last step's reference integrated with the
        commanded EE velocity (Eq 2); None before the first step after a reset."""
        if self._vectors is None:
            return None
        vectors = self._vectors
        return (
            vectors[task.REFERENCE : task.REFERENCE + 3]
            + vectors[task.EE_VELOCITY : task.EE_VELOCITY + 3] * self._step_scale
        )

    def _distance_request(self, params: ControllerParams) -> tuple[bool, float, bool]:
        """(whether any distance is needed, their range [m], whether every pair is)."""
        needs = self.strategy.distances(params)
        distance_range = needs.influence_distance
        if self.safety:
            distance_range = max(distance_range, params.safety_influence_distance)
        return distance_range > 0 or needs.pairs, distance_range, needs.pairs

    # ------------------------------------------------------------------------------------
    def step(
        self,
        q: np.ndarray,
        t: float,
        obstacles: Iterable[Obstacle],
        dt: float,
        *,
        rows: np.ndarray | None = None,
    ) -> np.ndarray:
        """Joint-velocity command (n,) [rad/s] for measured joints ``q`` (n,) at time ``t``
        [s], with obstacle snapshots at ``t`` (a list, a tuple or any iterable, read
        once), for a control period ``dt`` [s].

        ``t`` must be a finite real number; it is the time the snapshots belong to and
        may go backward (a restarted clock): the step integrates its reference over
        ``dt``, never over differences of ``t``.

        ``rows``: the obstacles' rows, float64 (N, ROW_SIZE) in the order of
        ``obstacles``, where the caller has them packed (``rwoa.tracking.Tracker.packed``
        does; read-only and C-contiguous, as packed rows are: another layout compiles the
        kernels again). They are not packed again, and ``obstacles`` need only give what
        the distances read besides the rows (a ``rwoa.tracking.TrackedObstacle`` does).
        Their values are trusted.

        Raises:
            InvalidInput: ``q``, ``t``, ``dt``, an obstacle or the DS's velocity is
                malformed, or an obstacle's kernel row is not finite (snapshots from
                ``Obstacle.with_pose`` and motion models are not checked when made).
            NonFiniteResult: inputs accepted one by one gave a command or reference
                that is not finite (NaN or inf). The controller's state (its reference,
                ``last``, the goal orientation) is left as it was after the last good
                step, so the next step with good inputs gives what it would have given
                had this call not been made.
        """
        robot, p = self.robot, self.params
        try:  # a real number (math.isfinite raises TypeError for a str or a complex)
            t_is_finite = math.isfinite(t)
        except TypeError:
            t_is_finite = False
        if not t_is_finite:
            raise InvalidInput("t", t, "a finite time [s], a real number")
        if not (  # a C-contiguous float64 array (robot.evaluate rejects NaN and inf)
            type(q) is np.ndarray
            and q.dtype is _FLOAT64
            and q.shape == self._q_shape
            and q.flags.c_contiguous
        ):  # the fast check failed: the full one (strings and complex numbers are not reals)
            try:
                q = np.ascontiguousarray(finite_array("q", q, (robot.dof,)))
            except InvalidInput:
                raise InvalidInput(
                    "q", q, f"{robot.dof} finite joint positions [rad], real numbers"
                ) from None
        try:
            dt_is_valid = dt > 0 and math.isfinite(dt)
        except TypeError:  # a str, a complex, None
            dt_is_valid = False
        if not dt_is_valid:
            raise InvalidInput("dt", dt, "a finite control period > 0 [s], a real number")
        dt = float(dt)
        if type(obstacles) is not list and type(obstacles) is not tuple:
            obstacles = _snapshots(obstacles)  # any iterable, read once
        if self._distances_of is not p:  # first step, or the params were replaced
            self._distances = self._distance_request(p)
            self._distances_of = p
        uses_distances, distance_range, pairs = self._distances

        # the obstacles' kernel rows, packed once for the distances and the modulation
        if rows is None:
            rows = obstacle_rows(obstacles) if obstacles else task.NO_OBSTACLES
        elif (  # a narrower row would be read past its end
            type(rows) is not np.ndarray
            or rows.dtype != _FLOAT64
            or rows.ndim != 2
            or rows.shape[1] != ROW_SIZE
        ):
            raise InvalidInput(
                "rows",
                f"{type(rows).__name__} {getattr(rows, 'dtype', '')} {getattr(rows, 'shape', '')}",
                f"float64 obstacle rows (N, {ROW_SIZE}) or None",
            )
        state = robot.evaluate(
            q,
            obstacles if uses_distances else (),
            distance_range,
            pairs=pairs,
            rows=rows if uses_distances else None,
        )
        ee_position, ee_rotation, _, _, ee, _ = state
        goal_rotation = self.goal_rotation  # kept only if the step succeeds
        if goal_rotation is None:
            goal_rotation = ee_rotation.copy()
        if self._set_goal is not None:  # the strategy's optional goal hook
            self._set_goal(self.ds.attractor, goal_rotation)
        # the reference xi_d: integrated by the kernel from the last step's output (Eq 2:
        # the same arithmetic as ``self.reference``, without a numpy call per step)
        previous, step_scale = self._vectors, self._step_scale
        if previous is None or self.measured_reference:  # anchored at the measured position
            previous, step_scale = _anchored(ee_position), 0.0
        ds = self.ds
        if type(ds) is LinearDS and ds.attractor.shape == (3,):  # evaluated in the kernel
            linear, matrix, attractor, f = True, ds._matrix, ds.attractor, task.NO_VECTOR
        else:  # re-anchored here, and f evaluated there
            reference = task.reanchored(
                previous[task.REFERENCE : task.REFERENCE + 3]
                + previous[task.EE_VELOCITY : task.EE_VELOCITY + 3] * step_scale,
                ee_position,
                p.max_tracking_error,
            )
            previous, step_scale = _anchored(reference), 0.0
            linear, matrix, attractor = False, task.NO_MATRIX, task.NO_VECTOR
            f = _ds_velocity(ds, reference)
        safety_on, ee_distance, ee_normal = False, 0.0, task.NO_VECTOR
        if self.safety and ee is not None:
            safety_on, ee_distance, ee_normal = True, ee.distance, ee.normal
        vectors = np.empty(task.VECTORS_SIZE)
        task.task_velocity(
            ee_position,
            ee_rotation,
            goal_rotation,
            previous,
            step_scale,
            linear,
            matrix,
            attractor,
            f,
            self.modulate,
            rows,
            safety_on,
            ee_distance,
            ee_normal,
            DEFAULT_ESCAPE_SPEED,
            p.settings,
            vectors,
        )
        x_dot = vectors[task.TASK_VELOCITY : task.TASK_VELOCITY + 6]
        if self.catch_up > 1.0:
            self._catch_up(ee_position, x_dot, dt)
        dq, saturated, scale, body, delta_h, delta_v, v0, damping = self.strategy.command(
            robot, p, state, q, dt, obstacles, rows, x_dot
        )  # a Command
        # one cheap check of everything the step keeps or returns: a sum is finite only
        # if every term is (0.7 us on the 2-core project machine, against 2.9 us for
        # numpy's sums); a sum of finite terms that overflows is checked term by term
        if not math.isfinite(sum(vectors.tolist(), sum(dq.tolist(), scale))):
            _check_finite(dq, vectors, scale, rows)
        self.goal_rotation = goal_rotation
        self._vectors, self._step_scale = vectors, scale * dt
        self.last = _new_tuple(  # a StepInfo
            StepInfo,
            (
                ee_position,
                vectors[task.REFERENCE : task.REFERENCE + 3],
                x_dot,
                vectors[task.SAFETY : task.SAFETY + 3],
                ee,
                scale,
                saturated,
                body,
                delta_h,
                delta_v,
                v0,
                damping,
            ),
        )
        return dq

    def _catch_up(self, ee_position: np.ndarray, x_dot: np.ndarray, dt: float) -> None:
        """Scale the task velocity ``x_dot`` (6,) in place by the pace factor of
        :attr:`catch_up`, and move the nominal point on by one step of the DS."""
        ds, cap = self.ds, self.params.max_ee_speed
        nominal = self._nominal
        if nominal is None:
            self._nominal = ee_position.copy()
            return
        attractor = np.asarray(ds.attractor, dtype=float)
        r_nominal = math.dist(nominal.tolist(), attractor.tolist())
        r = math.dist(ee_position.tolist(), attractor.tolist())
        speed = math.sqrt(float(x_dot[0] ** 2 + x_dot[1] ** 2 + x_dot[2] ** 2))
        sigma = min(self.catch_up, r / max(r_nominal, 1e-3))
        if cap > 0 and speed > 0:
            sigma = min(sigma, cap / speed)
        if sigma > 1.0:
            x_dot *= sigma  # the orientation too: it drifts while the EE is off its path
        f = _ds_velocity(ds, nominal)
        f_speed = math.sqrt(float(f @ f))
        if cap > 0 and f_speed > cap:
            f *= cap / f_speed
        self._nominal = nominal + f * dt


def _check_finite(dq: np.ndarray, vectors: np.ndarray, scale: float, rows: np.ndarray) -> None:
    """Raise unless the step's command ``dq`` (n,), its task-velocity output ``vectors``
    (VECTORS_SIZE,) and its task scale are all finite: :class:`InvalidInput` naming the
    first obstacle whose kernel row (ROW_SIZE,) is not finite (an unchecked snapshot),
    else :class:`NonFiniteResult` naming the first quantity that is not."""
    parts = {
        "dq": dq,
        "reference": vectors[task.REFERENCE : task.REFERENCE + 3],
        "task_velocity": vectors[task.TASK_VELOCITY : task.TASK_VELOCITY + 6],
        "safety_velocity": vectors[task.SAFETY : task.SAFETY + 3],
        "ee_velocity": vectors[task.EE_VELOCITY : task.EE_VELOCITY + 3],
        "velocity_scale": np.array([scale], dtype=float),
    }
    broken = [name for name, values in parts.items() if not np.isfinite(values).all()]
    if not broken:  # finite terms whose sum overflowed
        return
    for index, row in enumerate(rows):
        if not np.isfinite(row).all():
            raise InvalidInput(
                f"obstacles[{index}]",
                row,
                "an obstacle whose pose, velocity and shape are finite (its kernel_row; "
                "Obstacle.with_pose and motion models do not check their pose)",
            )
    raise NonFiniteResult(
        broken[0],
        "WholeBodyController.step",
        f"not finite: {', '.join(broken)}; the controller's state was not changed (the "
        "inputs are each within their allowed ranges, but their combination leaves the "
        "float range: e.g. obstacle axes or velocities near its ends)",
    )


def _snapshots(obstacles: Iterable[Obstacle]) -> Sequence[Obstacle]:
    """Obstacle snapshots given as any iterable (a generator, a dict's values) as a tuple,
    read once, for the step's several passes; a single Obstacle and a PackedObstacles are
    returned as they are (obstacle_rows tells them apart)."""
    if isinstance(obstacles, Obstacle | PackedObstacles):
        return obstacles  # type: ignore[return-value]
    try:
        return tuple(obstacles)
    except TypeError:  # not iterable
        raise InvalidInput(
            "obstacles", obstacles, "a sequence or iterable of rwoa.Obstacle"
        ) from None


def _anchored(reference: np.ndarray) -> np.ndarray:
    """A task-velocity output whose reference is ``reference`` (3,) [m] and whose EE
    velocity is zero: the kernel's start when there is no last step to integrate."""
    vectors = np.zeros(task.VECTORS_SIZE)
    vectors[task.REFERENCE : task.REFERENCE + 3] = reference
    return vectors


def _ds_velocity(ds: DynamicalSystem, reference: np.ndarray) -> np.ndarray:
    """``f(xi_d)`` (3,) [m/s] of any DS, checked: a finite velocity of shape (3,).

    A new C-contiguous, writable float64 array whatever the DS returns (so the compiled
    step sees one array type)."""
    f = np.array(ds(reference), dtype=float)
    if f.shape != (3,):
        raise InvalidInput("f_x", f, "a velocity of shape (3,)")
    if not math.isfinite(sum(f.tolist())):
        finite_array("f_x", f)  # raises, unless the sum of finite values overflowed
    return f


def make_controller(
    name: str,
    robot: RobotModel,
    ds: DynamicalSystem,
    params: ControllerParams | dict | None = None,
    *,
    target_orientation: np.ndarray | None = None,
) -> WholeBodyController:
    """A controller by its registered name (:mod:`rwoa.methods`): the paper's ``"none"``,
    ``"ds"``, ``"rwoa"``, the peers ``"apf"`` (Khatib's potential field) and ``"neo"``
    (velocity-damper QP), or a user's method (``rwoa.methods.register_method``).

    ``target_orientation`` (quaternion wxyz or matrix) defaults to the EE orientation at
    the first step after ``reset()``.
    """
    entry = methods.method(name)
    if isinstance(params, dict):
        params = ControllerParams.from_dict(params)
    factory = entry.strategy
    if isinstance(factory, str):  # a built-in, by import path
        module, attribute = factory.split(":")
        factory = getattr(importlib.import_module(module), attribute)
    return WholeBodyController(
        robot,
        ds,
        factory(),
        params,
        modulate=entry.modulate,
        safety=entry.safety,
        target_orientation=target_orientation,
        name=name,
        measured_reference=entry.measured_reference,
        catch_up=entry.catch_up,
    )
