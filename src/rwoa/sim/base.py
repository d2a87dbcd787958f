"""The simulator interface shared by the MuJoCo and the kinematic simulator.

A simulator owns the robot's state and the obstacles' motion. The episode runner
(:mod:`rwoa.sim.episode`) calls :meth:`Simulator.reset` once, then
:meth:`Simulator.advance` once per control period with the controller's joint-velocity
command. Every physics step the simulator moves the obstacles by their motion models and
measures the clearances; :meth:`Simulator.log` returns everything it measured, one
sample per physics step (sample 0 is the state at reset).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np

from rwoa._validate import nonnegative_scalar, positive_scalar
from rwoa.errors import InvalidInput

#: The slowest physics rate accepted [Hz] (timestep <= 2 ms).
MIN_PHYSICS_RATE_HZ = 500.0


@dataclass(frozen=True)
class SimOptions:
    """How the robot is simulated.

    Attributes:
        physics_rate_hz: Physics steps per second [Hz], >= 500 (timestep <= 2 ms). The
            control period must be a whole number of physics steps.
        servo_time_constant_s: Time constant ``tau`` [s] of the joint velocity servos of
            the MuJoCo simulator. Each servo is a MuJoCo ``velocity`` actuator with gain
            ``kv_i = M_ii(q0) / tau`` [N m s/rad], ``M`` the joint-space inertia at the
            reset configuration: the joint's velocity follows a command step like a
            first-order lag of time constant ``tau`` when the others stand still. The
            kinematic simulator ignores it.
        armature: Reflected rotor inertia [kg m^2] added to every controlled joint (MuJoCo
            only; 0.1 as in MuJoCo Menagerie's Panda). It also damps the inertial coupling
            of the light wrist joints: without it a step command to all joints makes
            Panda joint 5 overshoot by 40% and joint 6 start backwards.
        joint_friction: Keep the URDF's ``<dynamics damping friction>`` on the controlled
            joints (MuJoCo only). Off by default: like gravity, joint friction is taken to
            be compensated by the robot's own joint controllers (Talos' URDF has 1 N m of
            friction on every joint, a third of a wrist's 3 N m effort limit, which made the
            wrist lag its command by 0.1 rad/s).
        limit_velocity: Clip each commanded joint velocity to ``[-dq_max, dq_max]`` (the
            MuJoCo servo's control range; the kinematic simulator clips the same way).
        obstacle_mesh_resolution: Resolution passed to ``superquadric_mesh`` for obstacles
            with a power > 1 (ellipsoids are exact MuJoCo ellipsoids).
        floor_height_m: Height [m] of a floor plane for rendering, or ``None`` for none.
            It never touches anything (all contacts are off). (The floor the robot may
            not cross is measured whatever this is: see
            :class:`rwoa.sim.clearance.RobotClearanceProbe`.)
        robot_clearance_period_s: Period [s] of the floor and self-collision measurement:
            every ``max(1, round(period / physics_dt))`` physics samples, starting with
            sample 0, the last value held in between (0: every sample). The default, the
            paper's 10 ms control period, costs little: 6 quick suite episodes (none and
            rwoa, kinematic) took 3.2-3.4 s of CPU with it and 3.2-3.6 s without it,
            4.2-5.0 s measuring every 500 Hz sample. A floor or self contact shorter than
            it can be missed (the arm moves ~1-3 cm in 10 ms).
    """

    physics_rate_hz: float = 1000.0
    servo_time_constant_s: float = 0.01
    armature: float = 0.1
    joint_friction: bool = False
    limit_velocity: bool = True
    obstacle_mesh_resolution: int = 24
    floor_height_m: float | None = None
    robot_clearance_period_s: float = 0.01

    def __post_init__(self) -> None:
        rate = positive_scalar("physics_rate_hz", self.physics_rate_hz)
        if rate < MIN_PHYSICS_RATE_HZ:
            raise InvalidInput("physics_rate_hz", self.physics_rate_hz, ">= 500 Hz (dt <= 2 ms)")
        object.__setattr__(self, "physics_rate_hz", rate)
        object.__setattr__(
            self,
            "servo_time_constant_s",
            positive_scalar("servo_time_constant_s", self.servo_time_constant_s),
        )
        object.__setattr__(self, "armature", nonnegative_scalar("armature", self.armature))
        resolution = self.obstacle_mesh_resolution
        if not isinstance(resolution, int | np.integer) or resolution < 2:
            raise InvalidInput("obstacle_mesh_resolution", resolution, "an integer >= 2")
        object.__setattr__(
            self,
            "robot_clearance_period_s",
            nonnegative_scalar("robot_clearance_period_s", self.robot_clearance_period_s),
        )
        if self.floor_height_m is not None and not np.isfinite(self.floor_height_m):
            raise InvalidInput("floor_height_m", self.floor_height_m, "a finite height or None")

    @property
    def physics_dt(self) -> float:
        """Physics timestep [s]."""
        return 1.0 / self.physics_rate_hz

    @property
    def robot_clearance_every(self) -> int:
        """Physics samples per floor and self-collision measurement (>= 1)."""
        return max(1, int(round(self.robot_clearance_period_s * self.physics_rate_hz)))


class SimState(NamedTuple):
    """The robot's measured state."""

    t: float  # [s]
    q: np.ndarray  # (n,) joint positions [rad or m]
    dq: np.ndarray  # (n,) joint velocities [rad/s or m/s]


class Clearance(NamedTuple):
    """Clearances at one instant, per obstacle (signed, no margin; < 0 is penetration), as
    a simulator measures them, with witness points.

    ``inf`` (with NaN witness points) where a part has no geometry. (The robot model's
    exact minima over obstacles are a different result,
    :class:`rwoa.robot.PortionClearance`.)
    """

    ee: np.ndarray  # (N,) [m] min over the EE geoms
    body: np.ndarray  # (N,) [m] min over the body geoms
    ee_points: np.ndarray  # (N, 2, 3) [m] world points (on robot, on obstacle) of ee
    body_points: np.ndarray  # (N, 2, 3) [m] same for body


@dataclass(frozen=True)
class PhysicsLog:
    """Everything a simulator measured, one sample per physics step (T samples, N obstacles).

    Sample ``k`` is the state at ``t[k]``; sample 0 is the reset state. ``dq_cmd[k]`` is
    the command applied from ``t[k]`` to ``t[k + 1]`` (zero-order hold); the last sample
    repeats the last command. ``robot_geometry_names`` is the one field that is not per
    sample.
    """

    t: np.ndarray  # (T,) [s]
    q: np.ndarray  # (T, n)
    dq: np.ndarray  # (T, n) measured joint velocities
    dq_cmd: np.ndarray  # (T, n) commanded joint velocities (before clipping)
    obstacle_center: np.ndarray  # (T, N, 3) [m]
    obstacle_quat_wxyz: np.ndarray  # (T, N, 4)
    ee_clearance: np.ndarray  # (T, N) [m]
    body_clearance: np.ndarray  # (T, N) [m]
    ee_points: np.ndarray  # (T, N, 2, 3) [m]
    body_points: np.ndarray  # (T, N, 2, 3) [m]
    # The robot against the floor and itself (rwoa.sim.clearance.RobotClearanceProbe);
    # None from a simulator that does not measure them.
    floor_clearance: np.ndarray | None = None  # (T,) [m] lowest checked point - floor height
    self_clearance: np.ndarray | None = None  # (T,) [m] min over the checked pairs
    floor_geometry: np.ndarray | None = None  # (T,) int: that lowest geom (-1: none)
    self_pair: np.ndarray | None = None  # (T, 2) int: that closest pair (-1: none)
    # Names the indices of floor_geometry and self_pair refer to (not one per sample).
    robot_geometry_names: tuple[str, ...] = ()

    @property
    def clearance(self) -> np.ndarray:
        """(T, N) [m]: the whole robot's clearance to each obstacle."""
        return np.minimum(self.ee_clearance, self.body_clearance)


@runtime_checkable
class Simulator(Protocol):
    """A robot simulator driven by joint-velocity commands."""

    physics_dt: float  # [s]
    joint_names: tuple[str, ...]
    ee_geometry_names: tuple[str, ...]  # Pinocchio names of the measured EE geometries
    body_geometry_names: tuple[str, ...]  # Pinocchio names of the measured body geometries

    def reset(self, q0: np.ndarray) -> SimState:
        """Put the robot at rest at ``q0`` (n,), the clock at 0; clear the log."""
        ...

    def advance(self, dq_cmd: np.ndarray, duration: float) -> SimState:
        """Apply ``dq_cmd`` (n,) for ``duration`` [s] (a whole number of physics steps),
        moving the obstacles every step; return the state at the end."""
        ...

    def clearance(self) -> Clearance:
        """The clearances measured at the current state."""
        ...

    def log(self) -> PhysicsLog:
        """All samples since the last reset."""
        ...


__all__ = ["Clearance", "MIN_PHYSICS_RATE_HZ", "PhysicsLog", "SimOptions", "SimState", "Simulator"]
