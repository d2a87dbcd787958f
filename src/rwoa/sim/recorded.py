"""A recorded motion measured like a simulated one: a real robot's reported joints in the
simulators' scene.

:class:`RecordedSimulator` plays joints recorded elsewhere (a drive of a real or
protocol-simulated arm, one sample per robot cycle) through the Simulator protocol: each
"physics step" sets the next recorded sample, and the clearances to the obstacles, the
floor and the robot itself are measured with the same MuJoCo geometry and code as in
:class:`~rwoa.sim.MujocoSimulator` (:class:`~rwoa.sim._scene_simulator.SceneSimulator`). The
sample times are the recorded ones (a missed cycle leaves a longer gap), so the obstacles
are placed where they were when the joints were read.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from rwoa._validate import finite_array
from rwoa.errors import InvalidInput
from rwoa.obstacles import MovingObstacle
from rwoa.sim._scene_simulator import SceneSimulator
from rwoa.sim.base import SimOptions

if TYPE_CHECKING:
    from rwoa.robot.model import RobotModel


class RecordedSimulator(SceneSimulator):
    """Recorded joints behind the Simulator protocol (module notes).

    Args:
        robot: The robot model.
        obstacles: The obstacles, on the recording's clock.
        t: Sample times (T,) [s], increasing, from 0.
        q: Reported joints (T, n) [rad].
        dq: Reported velocities (T, n) [rad/s].
        period_s: The nominal sample period [s] (the robot's cycle).
    """

    name = "recorded"

    def __init__(
        self,
        robot: RobotModel,
        obstacles: Sequence[MovingObstacle],
        t: np.ndarray,
        q: np.ndarray,
        dq: np.ndarray,
        period_s: float = 0.001,
    ) -> None:
        super().__init__(
            robot, obstacles, SimOptions(physics_rate_hz=1.0 / period_s, limit_velocity=False)
        )
        self.times = finite_array("t", t)
        n = len(self.joint_names)
        self.recorded_q = finite_array("q", q, (self.times.shape[0], n))
        self.recorded_dq = finite_array("dq", dq, (self.times.shape[0], n))
        if self.times.ndim != 1 or self.times.size < 2 or np.any(np.diff(self.times) <= 0):
            raise InvalidInput("t", t, "at least 2 increasing sample times [s]")
        # the recorded joints may sit a hair past a datasheet limit the arm's own controller
        # allows for; the recording is measured as it is
        self.q_lower = np.minimum(self.q_lower, self.recorded_q.min(axis=0))
        self.q_upper = np.maximum(self.q_upper, self.recorded_q.max(axis=0))

    @property
    def t(self) -> float:
        return float(self.times[min(self._step_index, self.times.shape[0] - 1)])

    @property
    def samples(self) -> int:
        return int(self.times.shape[0])

    def _on_reset(self, q0: np.ndarray) -> None:
        self.data.qvel[self.scene.dof_address] = self.recorded_dq[0]

    def _physics_step(self, dq_cmd: np.ndarray) -> None:
        k = min(self._step_index + 1, self.times.shape[0] - 1)
        self.data.qpos[self.scene.qpos_address] = self.recorded_q[k]
        self.data.qvel[self.scene.dof_address] = self.recorded_dq[k]


__all__ = ["RecordedSimulator"]
