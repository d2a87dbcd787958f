"""Controller parameters (paper Eq 22-28), validated once.

Defaults are chosen for the Section VI experiment on the Panda at 100 Hz (the paper gives
no values); ``docs/controller.md`` explains each choice.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from functools import cached_property

import numpy as np

from rwoa.errors import InvalidInput


@dataclass(frozen=True)
class ControllerParams:
    """Parameters of the whole-body controller and its baselines."""

    critical_distance: float = 0.10
    """d_m [m], Eq 22 and 24: below it the critical point is pushed away (delta_v > 0)
    and the null-space term is fully on (delta_h = 1)."""
    influence_distance: float = 0.25
    """d_i [m], Eq 24: beyond it the body is not affected (delta_h = 0)."""
    nominal_velocity: float = 0.6
    """v_n [m/s], Eq 22: nominal speed of the critical point away from the obstacle."""
    max_delta_v: float = 8.0
    """Upper bound of delta_v (Eq 22 grows without bound as d0 -> 0) [-]."""
    track_obstacle_velocity: bool = True
    """Add the obstacle's approach speed along n0 to v_0 (beyond the paper: Eq 22 is
    written for static obstacles; with it, delta_v = 0 keeps the critical point's distance
    constant relative to a moving obstacle instead of the world)."""
    max_critical_speed: float = 1.0
    """Cap on v_0 [m/s] (Eq 22 grows as d0 -> 0; a 1-D null space cannot move a point
    arbitrarily fast)."""
    safety_velocity: float = 0.4
    """v_b [m/s], Eq 25: nominal safety speed of the EE away from the obstacle."""
    safety_distance: float = 0.03
    """d_s [m], Eq 25: EE-portion clearance below which the full safety velocity acts."""
    safety_influence_distance: float = 0.08
    """d_k [m], Eq 25: EE-portion clearance beyond which no safety velocity acts."""
    position_gain: float = 5.0
    """K_a translational diagonal [1/s], Eq 28 (read as CLIK on the integrated reference)."""
    orientation_gain: float = 2.0
    """Gain [1/s] of the desired angular velocity omega_d = k log(R_goal R^T), the
    rotational part of x_dot_d (Section V)."""
    max_tracking_error: float = 0.05
    """[m]: the integrated reference xi_d is re-anchored so that |xi_d - xi_r| stays below
    this (Eq 28's reference cannot run away from a blocked or slow arm)."""
    max_ee_speed: float = 1.0
    """[m/s]: the modulated DS velocity is scaled down to this norm (0 disables)."""
    max_ee_angular_speed: float = 1.5
    """[rad/s]: the desired angular velocity is scaled down to this norm."""
    damping: float = 0.02
    """Largest damping of J^+ (damped least squares, Eq 15), applied smoothly as the
    smallest singular value of J falls below ``singular_threshold``."""
    singular_threshold: float = 0.04
    """Smallest singular value of J below which damping starts [-]."""
    nullspace_damping: float = 0.02
    """Damping of (J_d0 N)^# (Eq 21/23), a 1 x n row: J^T/(J J^T + damping^2)."""
    joint_velocity_limits: bool = True
    """Keep every joint within its velocity limit (how: ``limit_mode``)."""
    joint_position_limits: bool = True
    """Saturate joints that would cross a position limit within one step and re-solve
    the task with the others (see rwoa.control.limits)."""
    limit_mode: str = "priority"
    """How velocity limits are met: ``"priority"`` (the paper's hierarchy, Eq 23, also
    when the limits bind) limits the EE-task part alone and then adds the largest
    fraction of the null-space avoidance term that still fits; ``"uniform"`` scales the
    whole command by one factor (keeps its direction, lets the body term slow the task).
    ``docs/controller.md`` compares them."""
    position_limit_buffer: float = 0.02
    """[rad]: joints are kept this far inside their URDF limits."""
    posture_gain: float = 1.0
    """k_p [1/s] of the null-space posture term (beyond the paper, lowest priority):
    ``w k_p N (q_rest - q)`` with ``N = I - J^# J``, added after the task and the body
    term in what the joint limits leave (0 disables it)."""
    posture_fade_distance: float = 0.10
    """[m]: the posture term's weight w is 0 while an obstacle is within d_i
    (``influence_distance``) of the robot, 1 beyond ``d_i + posture_fade_distance``,
    a cosine blend between (0: a step at d_i)."""
    rest_posture: tuple[float, ...] | None = None
    """q_rest (n,) [rad] of the posture term; None: the joints at the first step after
    the controller's ``reset()``."""

    def __post_init__(self) -> None:
        if self.limit_mode not in ("uniform", "priority"):
            raise InvalidInput("limit_mode", self.limit_mode, "'uniform' or 'priority'")
        for f in fields(self):
            value = getattr(self, f.name)
            kind = f.type if isinstance(f.type, str) else getattr(f.type, "__name__", "")
            if kind == "str" or f.name == "rest_posture":
                continue
            if kind == "bool":
                if not isinstance(value, bool | np.bool_):
                    raise InvalidInput(f.name, value, "true or false")
                continue
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise InvalidInput(f.name, value, "a finite number >= 0")
            if value != value or value < 0:
                raise InvalidInput(f.name, value, "a finite number >= 0")
            if value == float("inf"):
                raise InvalidInput(f.name, value, "a finite number >= 0")
        if not 0 < self.critical_distance < self.influence_distance:
            raise InvalidInput(
                "critical_distance",
                self.critical_distance,
                f"0 < d_m < d_i (influence_distance = {self.influence_distance})",
            )
        if not self.safety_distance < self.safety_influence_distance:
            raise InvalidInput(
                "safety_distance",
                self.safety_distance,
                f"d_s < d_k (safety_influence_distance = {self.safety_influence_distance})",
            )
        if self.singular_threshold <= 0:
            raise InvalidInput("singular_threshold", self.singular_threshold, "a number > 0")
        if self.max_tracking_error <= 0:
            raise InvalidInput("max_tracking_error", self.max_tracking_error, "a number > 0")
        if self.posture_gain > MAX_POSTURE_GAIN:
            raise InvalidInput("posture_gain", self.posture_gain, f"at most {MAX_POSTURE_GAIN} 1/s")
        if self.rest_posture is not None:
            object.__setattr__(self, "rest_posture", _joint_positions(self.rest_posture))

    @cached_property
    def settings(self) -> np.ndarray:
        """These parameters packed for compiled code (:func:`pack_settings`), once."""
        return pack_settings(self)

    @classmethod
    def from_dict(cls, values: dict) -> ControllerParams:
        """Build from a mapping (a scenario's [controller] table); unknown keys raise."""
        known = {f.name for f in fields(cls)}
        for key in values:
            if key not in known:
                raise InvalidInput(f"controller.{key}", values[key], f"one of {sorted(known)}")
        return cls(**values)


MAX_POSTURE_GAIN = 1e6
"""[1/s]: the largest ``posture_gain`` (larger gains only saturate the joints; with
``rest_posture`` within :data:`MAX_REST_POSITION` the term stays finite)."""
MAX_REST_POSITION = 100.0
"""[rad]: the largest magnitude of a ``rest_posture`` entry."""


def _joint_positions(value: object) -> tuple[float, ...]:
    """``rest_posture`` as a tuple of finite floats [rad] (its length is checked against
    the robot by the strategy that reads it)."""
    allowed = f"None or a sequence of joint positions within +-{MAX_REST_POSITION} rad"
    if isinstance(value, str | bytes) or not hasattr(value, "__len__"):
        raise InvalidInput("rest_posture", value, allowed)
    numbers = []
    for item in value:
        if isinstance(item, bool | np.bool_) or not isinstance(item, int | float | np.number):
            raise InvalidInput("rest_posture", value, allowed)
        if isinstance(item, complex | np.complexfloating) or not math.isfinite(item):
            raise InvalidInput("rest_posture", value, allowed)
        if abs(item) > MAX_REST_POSITION:
            raise InvalidInput("rest_posture", value, allowed)
        numbers.append(float(item))
    if not numbers:
        raise InvalidInput("rest_posture", value, allowed)
    return tuple(numbers)


SETTINGS_DTYPE = np.dtype(
    [
        ("critical_distance", np.float64),
        ("influence_distance", np.float64),
        ("nominal_velocity", np.float64),
        ("max_delta_v", np.float64),
        ("track_obstacle_velocity", np.bool_),
        ("max_critical_speed", np.float64),
        ("safety_velocity", np.float64),
        ("safety_distance", np.float64),
        ("safety_influence_distance", np.float64),
        ("position_gain", np.float64),
        ("orientation_gain", np.float64),
        ("max_tracking_error", np.float64),
        ("max_ee_speed", np.float64),
        ("max_ee_angular_speed", np.float64),
        ("damping", np.float64),
        ("singular_threshold", np.float64),
        ("nullspace_damping", np.float64),
        ("joint_velocity_limits", np.bool_),
        ("joint_position_limits", np.bool_),
        ("priority", np.bool_),
        ("position_limit_buffer", np.float64),
        ("posture_gain", np.float64),
        ("posture_fade_distance", np.float64),
    ]
)
"""The parameters as compiled code reads them: the fields of :class:`ControllerParams`
by name (``limit_mode`` as the flag ``priority``; ``rest_posture``, whose length is the
robot's, is passed as an array of its own).

A one-element structured array, not a NamedTuple: numba types a NamedTuple argument in
Python on every call, which cost 2.5-3.5 us per compiled call on this machine (a
structured array: 0.5 us, like any array; measured with a 22-field NamedTuple against a
22-field record, both read in a trivial kernel). The step makes two compiled calls, so
a NamedTuple would add 5-7 us to a 37 us step."""


def pack_settings(params: ControllerParams) -> np.ndarray:
    """``params`` as a read-only (1,) array of :data:`SETTINGS_DTYPE`; kernels read
    ``settings[0].critical_distance`` and so on."""
    row = np.zeros(1, dtype=SETTINGS_DTYPE)
    for name in SETTINGS_DTYPE.names or ():
        if name == "priority":
            row[name] = params.limit_mode == "priority"
        else:
            row[name] = getattr(params, name)
    row.flags.writeable = False
    return row
