"""Closed-loop physics: the robot driven by joint-velocity servos in MuJoCo.

Each controlled joint has a MuJoCo ``velocity`` actuator, ``tau_i = kv_i (u_i - dq_i)``
limited by the URDF's effort limit, with ``kv_i = M_ii(q0) / tau`` set at every reset
(``tau = SimOptions.servo_time_constant_s``, ``M`` the joint-space inertia including the
armature). Gravity is compensated (``gravcomp = 1`` on every robot body), the integrator
is ``implicitfast`` (stable for stiff velocity servos), joint limits are active and
there are no contacts (see :mod:`rwoa.sim.scene`). The command is held for the control
period while the physics runs at ``SimOptions.physics_rate_hz``, so the tracking error
is real: the velocity lags the command by about ``tau`` and the inertial coupling
between joints perturbs it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from rwoa.obstacles import MovingObstacle
from rwoa.sim._scene_simulator import SceneSimulator
from rwoa.sim.base import SimOptions

if TYPE_CHECKING:
    from rwoa.robot.model import RobotModel


class MujocoSimulator(SceneSimulator):
    """MuJoCo physics behind the :class:`~rwoa.sim.base.Simulator` protocol.

    Args:
        robot: The robot model (see :func:`rwoa.sim.scene.build_scene`).
        obstacles: The moving obstacles (:class:`~rwoa.obstacles.MovingObstacle`).
        options: :class:`~rwoa.sim.base.SimOptions`.
    """

    name = "mujoco"

    def __init__(
        self,
        robot: RobotModel,
        obstacles: Sequence[MovingObstacle] = (),
        options: SimOptions | None = None,
    ) -> None:
        super().__init__(robot, obstacles, options)
        self.velocity_gain = np.zeros(len(self.joint_names))  # (n,) kv [N m s/rad], per reset

    def _on_reset(self, q0: np.ndarray) -> None:
        model, data, scene = self.model, self.data, self.scene
        mujoco.mj_forward(model, data)
        inertia = np.zeros((model.nv, model.nv))
        mujoco.mj_fullM(model, data, inertia)
        kv = np.diag(inertia)[scene.dof_address] / self.options.servo_time_constant_s
        model.actuator_gainprm[scene.actuator_ids, 0] = kv
        model.actuator_biasprm[scene.actuator_ids, 2] = -kv
        self.velocity_gain = kv
        data.ctrl[:] = 0.0

    def _physics_step(self, dq_cmd: np.ndarray) -> None:
        self.data.ctrl[self.scene.actuator_ids] = dq_cmd
        mujoco.mj_step(self.model, self.data)


__all__ = ["MujocoSimulator"]
