"""The avoidance-strategy protocol: how a controller turns a task velocity into joints.

A controller (:class:`rwoa.control.WholeBodyController`) is composed of a robot, a DS,
a strategy and parameters. Each step it evaluates the robot (``robot.evaluate``) with
the distances the strategy asks for (:meth:`AvoidanceStrategy.distances`), computes the
desired task velocity ``x_dot`` (6,) of Eq 28 (modulated DS, safety velocity, pose
feedback), and asks the strategy for the joint velocity (:meth:`AvoidanceStrategy.command`).

Strategies shipped (one module each, ``rwoa.control.avoidance``): the paper's null-space
term (Eq 15-24) and the task-only solve, Khatib's potential field, NEO's velocity
dampers. ``docs/strategies.md`` shows how to write one; ``rwoa.methods`` names them.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, NamedTuple, Protocol, runtime_checkable

import numpy as np

from rwoa.control.params import ControllerParams
from rwoa.obstacles import Obstacle

if TYPE_CHECKING:
    from rwoa.robot.model import CriticalPoint, KinematicState, RobotModel


class DistanceNeeds(NamedTuple):
    """The distances a strategy reads from ``robot.evaluate``."""

    influence_distance: float
    """[m]: critical points (and pairs) farther than this are not reported; 0 when the
    strategy reads no distance."""
    pairs: bool
    """Whether it needs every near link-obstacle pair (``KinematicState.pairs``), not
    only the critical points ``body`` and ``ee``."""


class Command(NamedTuple):
    """The joint velocity a strategy commands, and what it reports in ``StepInfo``."""

    joint_velocity: np.ndarray  # (n,) [rad/s], within the joint limits
    saturated: np.ndarray  # (n,) bool: joints saturated at a position bound
    task_scale: float  # factor applied to the task part by the velocity limits [-]
    body: CriticalPoint | None  # the critical point it acted on, or None
    delta_h: float  # Eq 24 (0 where the strategy has none)
    delta_v: float  # Eq 22 (0 where the strategy has none)
    v0: float  # Eq 22's v0 (+ approach speed) [m/s] (0 where the strategy has none)
    damping: float  # damping used in J^# [-] (0 where the strategy has none)


@runtime_checkable
class AvoidanceStrategy(Protocol):
    """What a controller needs from an avoidance strategy (like mink's ``Limit``)."""

    def distances(self, params: ControllerParams) -> DistanceNeeds:
        """The distances to compute each step, for the controller's ``params``."""
        ...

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
        """The joint velocity for the desired task velocity ``x_dot`` (6,) [m/s, rad/s]
        at joints ``q`` (n,) [rad] with ``state = robot.evaluate(q, ...)``, the obstacle
        snapshots ``obstacles`` and their kernel rows ``rows`` (N, ROW_SIZE), for one
        control period ``dt`` [s]. It must respect the joint limits
        (``rwoa.control.limits``)."""
        ...
