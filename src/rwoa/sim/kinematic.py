"""A kinematic simulator: the robot follows the command exactly.

Per physics step ``q <- clip(q + clip(dq_cmd, -dq_max, dq_max) dt, q_lower, q_upper)``;
the measured velocity is the actual change over the step divided by ``dt`` (zero where a
joint stops at its limit). Clearances are measured with the same MuJoCo geometry and the
same code as :class:`~rwoa.sim.MujocoSimulator` (qpos set, ``mj_kinematics``,
``mj_geomDistance``); no dynamics are computed.
"""

from __future__ import annotations

import numpy as np

from rwoa.sim._scene_simulator import SceneSimulator


class KinematicSimulator(SceneSimulator):
    """Perfect integration of the joint-velocity command behind the Simulator protocol.

    Args:
        robot: The robot model (see :func:`rwoa.sim.scene.build_scene`).
        obstacles: The moving obstacles (:class:`~rwoa.obstacles.MovingObstacle`).
        options: :class:`~rwoa.sim.base.SimOptions` (only the physics rate, the velocity
            clipping and the obstacle mesh resolution matter).
    """

    name = "kinematic"

    def _physics_step(self, dq_cmd: np.ndarray) -> None:
        address = self.scene.qpos_address
        q = self.data.qpos[address]
        q_next = np.clip(q + dq_cmd * self.physics_dt, self.q_lower, self.q_upper)
        self.data.qvel[self.scene.dof_address] = (q_next - q) / self.physics_dt
        self.data.qpos[address] = q_next


__all__ = ["KinematicSimulator"]
