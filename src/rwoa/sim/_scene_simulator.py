"""What both simulators share: the MuJoCo scene, the obstacle motion and the measurement log.

Per physics step ``k -> k + 1`` a subclass moves the robot (:meth:`_physics_step`); then
the obstacles are put at their poses at ``t_{k+1}``, the kinematics are updated
(``mj_kinematics``) and the clearances measured and logged: to the obstacles
(:class:`~rwoa.sim.clearance.ClearanceProbe`), to the floor and between the robot's own
links (:class:`~rwoa.sim.clearance.RobotClearanceProbe`; every physics sample for the
obstacles, every ``SimOptions.robot_clearance_every`` samples for the floor and the robot
itself, held in between). Both simulators thus measure in the same way, with the same
geometry.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from rwoa._validate import finite_array, positive_scalar
from rwoa.errors import InvalidInput
from rwoa.obstacles import MovingObstacle
from rwoa.sim.base import Clearance, PhysicsLog, SimOptions, SimState
from rwoa.sim.clearance import ClearanceProbe, RobotClearance, RobotClearanceProbe
from rwoa.sim.scene import build_scene

if TYPE_CHECKING:
    from rwoa.robot.model import RobotModel

_NAMES = "robot_geometry_names"  # the PhysicsLog field that is not sampled


class SceneSimulator:
    """Base of :class:`~rwoa.sim.MujocoSimulator` and :class:`~rwoa.sim.KinematicSimulator`.

    Args:
        robot: The robot model (see :func:`rwoa.sim.scene.build_scene`).
        obstacles: The moving obstacles; their shapes go into the MuJoCo model.
        options: Simulation options.
    """

    def __init__(
        self,
        robot: RobotModel,
        obstacles: Sequence[MovingObstacle] = (),
        options: SimOptions | None = None,
    ):
        self.options = SimOptions() if options is None else options
        self.obstacles = tuple(obstacles)
        for i, moving in enumerate(self.obstacles):
            if not isinstance(moving, MovingObstacle):
                raise InvalidInput(f"obstacles[{i}]", moving, "an rwoa.MovingObstacle")
        self.scene = build_scene(robot, [m.at(0.0) for m in self.obstacles], self.options)
        self.model = self.scene.model
        self.data = mujoco.MjData(self.model)
        self.physics_dt = self.options.physics_dt
        self.joint_names = self.scene.joint_names
        self.ee_geometry_names = self.scene.ee_geometry_names
        self.body_geometry_names = self.scene.body_geometry_names
        n = len(self.joint_names)
        self.q_lower = np.broadcast_to(np.asarray(robot.q_lower, dtype=float), (n,)).copy()
        self.q_upper = np.broadcast_to(np.asarray(robot.q_upper, dtype=float), (n,)).copy()
        self.dq_max = np.broadcast_to(np.asarray(robot.dq_max, dtype=float), (n,)).copy()
        self._probe = ClearanceProbe(self.scene)
        self._robot_probe = RobotClearanceProbe(self.scene, robot)
        self.floor_height_m = self._robot_probe.floor_height_m
        self._quat = np.zeros(4)
        self._step_index = 0
        self._clearance: Clearance | None = None
        self._robot_clearance: RobotClearance | None = None
        self._robot_every = self.options.robot_clearance_every
        self._samples: dict[str, list[np.ndarray]] = {}

    # --- subclass hooks ---------------------------------------------------------------
    def _on_reset(self, q0: np.ndarray) -> None:
        """Called after the state is set to ``q0`` at rest."""

    def _physics_step(self, dq_cmd: np.ndarray) -> None:
        """Advance ``data.qpos``/``data.qvel`` by one physics step under ``dq_cmd``."""
        raise NotImplementedError

    # --- helpers --------------------------------------------------------------------
    @property
    def t(self) -> float:
        """Simulated time [s]."""
        return self._step_index * self.physics_dt

    def _state(self) -> SimState:
        return SimState(
            self.t,
            self.data.qpos[self.scene.qpos_address].copy(),
            self.data.qvel[self.scene.dof_address].copy(),
        )

    def _place_obstacles(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        n = len(self.obstacles)
        centers, quats = np.zeros((n, 3)), np.zeros((n, 4))
        for j, moving in enumerate(self.obstacles):
            state = moving.motion.state(t)
            mujoco.mju_mat2Quat(self._quat, np.ascontiguousarray(state.rotation).ravel())
            quat = self._quat if self._quat[0] >= 0 else -self._quat
            centers[j], quats[j] = state.center, quat
            mocap = self.scene.obstacle_mocap_ids[j]
            self.data.mocap_pos[mocap] = state.center
            self.data.mocap_quat[mocap] = quat
        return centers, quats

    def _measure_and_record(self, dq_cmd: np.ndarray) -> None:
        centers, quats = self._place_obstacles(self.t)
        mujoco.mj_kinematics(self.model, self.data)
        self._clearance = self._probe.measure(self.data)
        if self._robot_clearance is None or self._step_index % self._robot_every == 0:
            self._robot_clearance = self._robot_probe.measure(self.data)
        robot = self._robot_clearance
        state = self._state()
        for key, value in (
            ("t", np.float64(state.t)),
            ("q", state.q),
            ("dq", state.dq),
            ("dq_cmd", dq_cmd),
            ("obstacle_center", centers),
            ("obstacle_quat_wxyz", quats),
            ("ee_clearance", self._clearance.ee),
            ("body_clearance", self._clearance.body),
            ("ee_points", self._clearance.ee_points),
            ("body_points", self._clearance.body_points),
            ("floor_clearance", np.float64(robot.floor)),
            ("self_clearance", np.float64(robot.self_clearance)),
            ("floor_geometry", np.int64(robot.floor_geometry)),
            ("self_pair", np.array(robot.self_pair, dtype=np.int64)),
        ):
            self._samples[key].append(np.asarray(value))

    # --- Simulator protocol ---------------------------------------------------------
    def reset(self, q0: np.ndarray) -> SimState:
        q0 = finite_array("q0", q0, (len(self.joint_names),))
        if np.any(q0 < self.q_lower - 1e-9) or np.any(q0 > self.q_upper + 1e-9):
            raise InvalidInput("q0", q0.tolist(), "joint positions within the robot's limits")
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[self.scene.qpos_address] = q0
        self.data.qvel[:] = 0.0
        self._step_index = 0
        self._robot_clearance = None
        self._on_reset(q0)
        self._samples = {
            field.name: [] for field in dataclasses.fields(PhysicsLog) if field.name != _NAMES
        }
        self._measure_and_record(np.zeros(len(self.joint_names)))
        return self._state()

    def advance(self, dq_cmd: np.ndarray, duration: float) -> SimState:
        if not self._samples:
            raise InvalidInput("advance", "before reset", "call reset(q0) first")
        dq_cmd = finite_array("dq_cmd", dq_cmd, (len(self.joint_names),))
        duration = positive_scalar("duration", duration)
        steps = int(round(duration / self.physics_dt))
        if steps < 1 or abs(steps * self.physics_dt - duration) > 1e-6 * self.physics_dt:
            raise InvalidInput(
                "duration", duration, f"a whole number of physics steps of {self.physics_dt} s"
            )
        self._samples["dq_cmd"][-1] = dq_cmd  # the command applied from the current sample
        applied = (
            np.clip(dq_cmd, -self.dq_max, self.dq_max) if self.options.limit_velocity else dq_cmd
        )
        for _ in range(steps):
            self._physics_step(applied)
            self._step_index += 1
            self._measure_and_record(dq_cmd)
        return self._state()

    def clearance(self) -> Clearance:
        if self._clearance is None:
            raise InvalidInput("clearance", "before reset", "call reset(q0) first")
        return self._clearance

    def log(self) -> PhysicsLog:
        if not self._samples:
            raise InvalidInput("log", "before reset", "call reset(q0) first")
        arrays = {key: np.stack(values) for key, values in self._samples.items()}
        return PhysicsLog(**arrays, robot_geometry_names=self._robot_probe.geometry_names)

    def ee_site_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """World position (3,) and rotation (3, 3) of the EE site at the current state."""
        site = self.scene.ee_site_id
        return self.data.site_xpos[site].copy(), self.data.site_xmat[site].reshape(3, 3).copy()


__all__ = ["SceneSimulator"]
