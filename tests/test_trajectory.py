"""trajectory.npz: contents, round trip, and the independent recomputation of every
clearance with Pinocchio and coal (rwoa.sim.trajectory)."""

import json

import numpy as np
import pytest

from rwoa.errors import InvalidInput
from rwoa.obstacles import ConstantAngularVelocity, ConstantVelocity, MovingObstacle, Obstacle
from rwoa.robot import load_robot
from rwoa.sim import (
    EpisodeSetup,
    compute_metrics,
    load_trajectory,
    recompute_clearances,
    run_episode,
    save_trajectory,
)
from rwoa.sim.trajectory import OPTIONAL_TRAJECTORY_KEYS, TRAJECTORY_KEYS

Q_READY = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])


class JointP:
    def __init__(self, goal, gain=3.0):
        self.goal, self.gain = np.asarray(goal), gain

    def step(self, q, t, obstacles, dt):
        return self.gain * (self.goal - q)


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


@pytest.fixture(scope="module")
def episode(panda):
    """0.6 s on MuJoCo: one obstacle through the hand (EE), one through the forearm."""
    goal = Q_READY + np.array([0.4, 0.2, -0.2, 0.3, 0.2, -0.2, 0.4])
    obstacles = (
        MovingObstacle(
            Obstacle(np.zeros(3), [0.08, 0.06, 0.05]),
            ConstantVelocity([0.35, -0.45, 0.5], [0.0, 1.2, 0.0], angular_velocity=[0, 0, 1.0]),
        ),
        MovingObstacle(
            Obstacle(np.zeros(3), [0.06, 0.12, 0.05]),
            ConstantAngularVelocity([0.05, 0.1, 0.68], [0.5, 0.0, 2.0]),
        ),
    )
    target = panda.ee_pose(goal)
    setup = EpisodeSetup(
        Q_READY,
        obstacles,
        duration_s=0.6,
        target_position=target.position,
        target_rotation=target.rotation,
        name="round_trip",
    )
    return run_episode(panda, JointP(goal), setup, "mujoco", method="p", progress=False)


def test_npz_holds_exactly_the_contract(episode, tmp_path):
    path = save_trajectory(tmp_path / "trajectory.npz", episode)
    with np.load(path, allow_pickle=False) as data:
        assert sorted(data.files) == sorted(TRAJECTORY_KEYS + OPTIONAL_TRAJECTORY_KEYS)
        samples = episode.physics.t.size
        assert data["floor_clearance"].shape == data["self_clearance"].shape == (samples,)
        assert data["t"].shape == (samples,)
        assert data["q"].shape == data["dq_cmd"].shape == (samples, 7)
        assert data["ee_position"].shape == (samples, 3)
        assert data["obstacle_center"].shape == (samples, 2, 3)
        assert data["obstacle_quat_wxyz"].shape == (samples, 2, 4)
        assert data["obstacle_axes"].shape == data["obstacle_powers"].shape == (2, 3)
        meta = json.loads(str(data["meta"]))
    for key in (
        "robot",
        "urdf_path",
        "package_dirs",
        "ee_frame",
        "joint_names",
        "locked",
        "ee_geometry_names",
        "body_geometry_names",
    ):
        assert key in meta
    assert meta["robot"] == "panda" and meta["joint_names"] == [
        f"panda_joint{i}" for i in range(1, 8)
    ]
    assert meta["locked"] == {"panda_finger_joint1": 0.04, "panda_finger_joint2": 0.04}
    assert "panda_hand_0" in meta["ee_geometry_names"]
    assert "panda_link4_0" in meta["body_geometry_names"]


def test_load_round_trip(episode, tmp_path):
    path = save_trajectory(tmp_path / "trajectory.npz", episode)
    trajectory = load_trajectory(path)
    physics = episode.physics
    np.testing.assert_array_equal(trajectory.t, physics.t)
    np.testing.assert_array_equal(trajectory.q, physics.q)
    np.testing.assert_array_equal(trajectory.dq_cmd, physics.dq_cmd)
    np.testing.assert_array_equal(trajectory.ee_position, episode.ee_position)
    np.testing.assert_array_equal(trajectory.obstacle_center, physics.obstacle_center)
    np.testing.assert_array_equal(trajectory.obstacle_quat_wxyz, physics.obstacle_quat_wxyz)
    np.testing.assert_array_equal(trajectory.obstacle_axes, episode.obstacle_axes)
    assert trajectory.meta == episode.meta
    # samples at physics rate; the controller's commands are held between control steps
    assert np.diff(trajectory.t) == pytest.approx(1e-3)
    control = np.searchsorted(trajectory.t, episode.control_t - 1e-9)
    np.testing.assert_array_equal(trajectory.dq_cmd[control], episode.control_dq_cmd)


def test_recomputed_clearances_match_the_simulator(episode, tmp_path):
    path = save_trajectory(tmp_path / "trajectory.npz", episode)
    recomputed = recompute_clearances(path)
    metrics = compute_metrics(episode)
    assert metrics["ee_collision"] and metrics["body_collision"]  # both signs are exercised
    assert recomputed.min_clearance == pytest.approx(metrics["min_clearance_m"], abs=1e-4)
    assert recomputed.min_ee_clearance == pytest.approx(metrics["min_ee_clearance_m"], abs=1e-4)
    assert recomputed.min_body_clearance == pytest.approx(metrics["min_body_clearance_m"], abs=1e-4)
    np.testing.assert_allclose(recomputed.ee, episode.physics.ee_clearance, atol=1e-4)
    np.testing.assert_allclose(recomputed.body, episode.physics.body_clearance, atol=1e-4)


def test_recompute_superquadric_obstacle(panda, tmp_path):
    pytest.importorskip("rwoa.geometry")
    box = MovingObstacle(
        Obstacle(np.zeros(3), [0.08, 0.1, 0.06], powers=[2, 2, 3]),
        ConstantVelocity([0.35, -0.3, 0.55], [0.0, 1.0, 0.0], angular_velocity=[0, 1.0, 0]),
    )
    setup = EpisodeSetup(Q_READY, (box,), duration_s=0.3)
    episode = run_episode(panda, JointP(Q_READY), setup, "kinematic", progress=False)
    recomputed = recompute_clearances(save_trajectory(tmp_path / "t.npz", episode))
    assert episode.physics.clearance.min() < 0 < episode.physics.clearance.max()
    np.testing.assert_allclose(recomputed.ee, episode.physics.ee_clearance, atol=1e-4)
    np.testing.assert_allclose(recomputed.body, episode.physics.body_clearance, atol=1e-4)

    without_resolution = dict(episode.meta, obstacle_mesh_resolution=None)
    path = tmp_path / "no_resolution.npz"
    with np.load(tmp_path / "t.npz") as data:
        arrays = {key: data[key] for key in data.files}
    np.savez(path, **dict(arrays, meta=np.array(json.dumps(without_resolution))))
    with pytest.raises(InvalidInput, match="meta.obstacle_mesh_resolution"):
        recompute_clearances(path)
