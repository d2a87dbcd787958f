"""The floor and self-collision in every run's collision count (rwoa.sim.clearance's
RobotClearanceProbe, the simulators' log, metrics.json, the suite's diagnosis)."""

from types import SimpleNamespace

import mujoco
import numpy as np
import pytest

from rwoa.bench.diagnosis import describe_failure, episode_diagnostics, failure_mode
from rwoa.errors import InvalidInput
from rwoa.robot import load_robot
from rwoa.sim import EpisodeSetup, KinematicSimulator, SimOptions, compute_metrics, run_episode
from rwoa.sim.clearance import find_srdf, lowest_points, srdf_disabled_pairs
from rwoa.sim.trajectory import load_trajectory, save_trajectory

Q_READY = np.array([0.0, -0.785398, 0.0, -2.35619, 0.0, 1.5707, 0.785398])
Q_THROUGH_FLOOR = np.array([0.0, 1.7, 0.0, -0.3, 0.0, 1.0, 0.785])  # leaning down, fingers low
Q_FOLDED = np.array([0.0, -1.76, 0.0, -3.0, 0.0, 0.0, 0.785])  # the wrist on the upper arm


def _toward(goal, gain=3.0):
    """A joint-space P controller (``step(q, t, obstacles, dt)``) toward ``goal``."""
    return SimpleNamespace(step=lambda q, t, obstacles, dt: gain * (np.asarray(goal) - q))


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


@pytest.fixture(scope="module")
def simulator(panda):
    # floor_height_m adds MuJoCo's own plane (never touching anything): the cross-check
    return KinematicSimulator(panda, [], SimOptions(physics_rate_hz=500, floor_height_m=0.0))


def _measure(simulator, q):
    simulator.reset(q)
    return simulator._robot_probe.measure(simulator.data)


def _links(probe, indices):
    return [probe.geometry_names[int(i)].rsplit("_", 1)[0] for i in np.atleast_1d(indices)]


def test_ready_pose_is_free_of_the_floor_and_of_itself(simulator):
    clearance = _measure(simulator, Q_READY)
    assert simulator.floor_height_m == 0.0
    assert 0.2 < clearance.floor < 0.5  # the lowest moving point is a link-4 sphere, 0.31 m
    assert 0.1 < clearance.self_clearance < 0.3


def test_a_configuration_through_the_floor_is_a_floor_collision(simulator):
    clearance = _measure(simulator, Q_THROUGH_FLOOR)
    assert clearance.floor < -0.05
    assert _links(simulator._robot_probe, clearance.floor_geometry) == ["panda_leftfinger"]
    assert clearance.self_clearance > 0.0


def test_a_folded_pose_is_a_self_collision(simulator):
    clearance = _measure(simulator, Q_FOLDED)
    assert clearance.self_clearance < -0.02
    assert _links(simulator._robot_probe, clearance.self_pair) == ["panda_link2", "panda_link7"]
    assert clearance.floor > 0.0


def test_the_base_is_not_checked_against_the_floor_nor_adjacent_links_against_each_other(
    simulator, panda
):
    probe = simulator._robot_probe
    floor_links = set(_links(probe, probe.floor_indices))
    # link0 stands on the floor, link1 only turns about the vertical (its lowest sphere is
    # 9 cm below z = 0 in every pose): neither can be a floor collision
    assert not floor_links & {"panda_link0", "panda_link1", "panda_link2"}
    assert {"panda_link4", "panda_hand", "panda_leftfinger"} <= floor_links
    pairs = {frozenset(_links(probe, pair)) for pair in probe.pairs}
    disabled = srdf_disabled_pairs(find_srdf(panda))
    assert len(disabled) == 35 and not pairs & disabled
    chain = ["panda_link0", *[f"panda_link{i}" for i in range(1, 8)], "panda_hand"]
    adjacent = {frozenset(p) for p in zip(chain, chain[1:], strict=False)}
    assert not pairs & adjacent
    assert frozenset(("panda_link0", "panda_hand")) in pairs  # the hand can hit the base


def test_floor_and_self_minima_are_exact_against_brute_force(simulator, panda):
    model, data, probe = simulator.model, simulator.data, simulator._robot_probe
    plane = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    fromto = np.zeros(6)
    rng = np.random.default_rng(7)
    for _ in range(40):
        clearance = _measure(simulator, rng.uniform(panda.q_lower, panda.q_upper))
        geoms = probe.geom_ids[probe.floor_indices]
        to_plane = [mujoco.mj_geomDistance(model, data, int(g), plane, 10.0, fromto) for g in geoms]
        np.testing.assert_allclose(lowest_points(model, data, geoms), to_plane, atol=1e-9)
        assert clearance.floor == pytest.approx(min(to_plane), abs=1e-9)
        brute = min(
            mujoco.mj_geomDistance(model, data, int(a), int(b), 10.0, fromto)
            for a, b in probe.geom_ids[probe.pairs]
        )
        assert clearance.self_clearance == pytest.approx(brute, abs=1e-9)


def _episode(panda, goal, duration_s=0.5):
    setup = EpisodeSetup(Q_READY, (), duration_s=duration_s, physics_rate_hz=500.0, name="t")
    return run_episode(panda, _toward(goal), setup, "kinematic", method="p", progress=False)


def test_an_arm_driven_through_the_floor_counts_as_a_collision(panda, tmp_path):
    episode = _episode(panda, Q_THROUGH_FLOOR, duration_s=1.5)
    metrics = compute_metrics(episode)
    assert metrics["floor_collision"] and metrics["collision"]
    assert not metrics["ee_collision"] and not metrics["body_collision"]
    assert metrics["min_floor_clearance_m"] < -0.03
    assert metrics["min_clearance_m"] is None  # no obstacles: the obstacle minimum stays null
    row = {**metrics, **episode_diagnostics(panda, episode, 0.25)}
    assert row["collision_part"] == "floor" and row["collision_obstacle"] is None
    assert row["collision_link"] in ("panda_leftfinger", "panda_rightfinger", "panda_hand")
    assert 0.0 < row["collision_time_s"] < 1.5
    assert failure_mode(row) == "arm hits the floor"
    assert "floor collision" in describe_failure(row) and "with the floor" in describe_failure(row)
    # trajectory.npz keeps the contract and adds the two series
    trajectory = load_trajectory(save_trajectory(tmp_path / "trajectory.npz", episode))
    np.testing.assert_array_equal(trajectory.floor_clearance, episode.physics.floor_clearance)
    assert trajectory.self_clearance.shape == trajectory.t.shape


def test_a_folding_arm_counts_as_a_self_collision(panda):
    episode = _episode(panda, Q_FOLDED, duration_s=1.5)
    metrics = compute_metrics(episode)
    assert metrics["self_collision"] and metrics["collision"] and not metrics["floor_collision"]
    row = {**metrics, **episode_diagnostics(panda, episode, 0.25)}
    assert row["collision_part"] == "self" and row["collision_link"].startswith("panda_link2+")
    assert failure_mode(row) == "self-collision"


def test_a_free_motion_has_no_floor_or_self_collision(panda):
    episode = _episode(panda, Q_READY + np.array([0.4, 0.2, -0.2, 0.3, 0.2, -0.2, 0.4]))
    metrics = compute_metrics(episode)
    assert not metrics["collision"] and not metrics["floor_collision"]
    assert not metrics["self_collision"] and metrics["min_self_clearance_m"] > 0.05


def test_measured_every_control_period_and_held_in_between(panda):
    options = SimOptions(physics_rate_hz=500)
    assert options.robot_clearance_every == 5
    assert SimOptions(physics_rate_hz=500, robot_clearance_period_s=0.0).robot_clearance_every == 1
    with pytest.raises(InvalidInput):
        SimOptions(robot_clearance_period_s=-1.0)
    simulator = KinematicSimulator(panda, [], options)
    simulator.reset(Q_READY)
    simulator.advance(np.full(7, 0.5), 0.1)
    floor = simulator.log().floor_clearance  # (51,)
    assert floor.shape == (51,)
    blocks = floor[:50].reshape(10, 5)
    np.testing.assert_array_equal(blocks, np.repeat(blocks[:, :1], 5, axis=1))
    assert np.all(np.diff(blocks[:, 0]) != 0.0)  # a new value every 5 samples


def test_a_standing_robot_stands_on_the_floor_at_its_feet():
    talos = load_robot("talos_left_arm")  # base frame at the pelvis, legs locked
    simulator = KinematicSimulator(talos, [], SimOptions(physics_rate_hz=500, floor_height_m=-2.0))
    probe = simulator._robot_probe
    assert -1.1 < simulator.floor_height_m < -0.9  # the soles, not z = 0 at the pelvis
    assert {
        name.rsplit("_", 1)[0] for name in np.array(probe.geometry_names)[probe.floor_indices]
    } >= {
        "arm_left_4_link",
        "gripper_left_base_link",
    }
    clearance = _measure(simulator, talos.q_default)  # the arm hangs below the pelvis frame
    assert clearance.floor > 0.3 and clearance.self_clearance > 0.0
    # mesh geoms: the lowest vertex equals MuJoCo's own distance to a plane 2 m down
    model, data = simulator.model, simulator.data
    plane = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    geoms = probe.geom_ids[probe.floor_indices]
    to_plane = [
        mujoco.mj_geomDistance(model, data, int(g), plane, 10.0, np.zeros(6)) for g in geoms
    ]
    np.testing.assert_allclose(
        lowest_points(model, data, geoms), np.array(to_plane) - 2.0, atol=1e-9
    )
