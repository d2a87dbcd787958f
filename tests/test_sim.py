"""MuJoCo and kinematic simulators, clearance measurement, episode runner, metrics, plots
(rwoa.sim.urdf, scene, clearance, mujoco_sim, kinematic, episode, metrics; rwoa.viz)."""

import json
from types import SimpleNamespace

import mujoco
import numpy as np
import pinocchio as pin
import pytest
from scipy.optimize import brentq

from rwoa.errors import InvalidInput
from rwoa.obstacles import (
    ConstantAngularVelocity,
    ConstantVelocity,
    MovingObstacle,
    Obstacle,
    Sinusoid,
    Static,
)
from rwoa.robot import load_robot
from rwoa.sim import (
    METRIC_FIELDS,
    EpisodeSetup,
    KinematicSimulator,
    MujocoSimulator,
    SimOptions,
    compute_metrics,
    run_episode,
)
from rwoa.sim.metrics import metrics_json, tracking_errors
from rwoa.sim.scene import CCD_ITERATIONS, CCD_TOLERANCE, ee_offset_transform
from rwoa.sim.urdf import matrix_to_rpy, rpy_to_matrix
from rwoa.viz import plot_comparison, plot_episode

Q_READY = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


@pytest.fixture(scope="module")
def pinocchio_panda(panda):
    """An independent reduced Pinocchio model of the same URDF with the same locks."""
    model = pin.buildModelFromUrdf(panda.urdf_path)
    collision = pin.buildGeomFromUrdf(
        model, panda.urdf_path, pin.GeometryType.COLLISION, package_dirs=list(panda.package_dirs)
    )
    q_reference = pin.neutral(model)
    lock_ids = []
    for name, value in panda.locked.items():
        joint = model.joints[model.getJointId(name)]
        q_reference[joint.idx_q] = value
        lock_ids.append(model.getJointId(name))
    reduced, (geometry,) = pin.buildReducedModel(model, [collision], lock_ids, q_reference)
    return reduced, geometry


def moving(axes, motion, powers=(1, 1, 1)):
    return MovingObstacle(Obstacle(np.zeros(3), axes, powers=powers), motion)


class JointP:
    """Joint-space P controller toward a goal (a stand-in for the real controllers)."""

    def __init__(self, goal, gain=3.0):
        self.goal, self.gain, self.resets = np.asarray(goal), gain, 0

    def reset(self):
        self.resets += 1

    def step(self, q, t, obstacles, dt):
        return self.gain * (self.goal - q)


# --- URDF rewrite ----------------------------------------------------------------------


def test_rpy_round_trip_including_gimbal_lock():
    rng = np.random.default_rng(0)
    for rpy in [*rng.uniform(-3, 3, (20, 3)), [0.3, np.pi / 2, -0.2], [0.1, -np.pi / 2, 0.4]]:
        rotation = rpy_to_matrix(np.asarray(rpy))
        np.testing.assert_allclose(rpy_to_matrix(matrix_to_rpy(rotation)), rotation, atol=1e-12)


# --- model building -------------------------------------------------------------------


def test_geoms_match_pinocchio_collision_geometry(panda, pinocchio_panda):
    _, geometry = pinocchio_panda
    simulator = KinematicSimulator(panda)
    model = simulator.model
    robot_geoms = [
        mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g)
        for g in range(model.ngeom)
        if model.body_mocapid[model.geom_bodyid[g]] < 0
    ]
    pinocchio_names = [g.name for g in geometry.geometryObjects]
    assert len(robot_geoms) == len(pinocchio_names) == len(panda.geometry_names)
    assert sorted(robot_geoms) == sorted(pinocchio_names)
    assert set(simulator.ee_geometry_names) == set(panda.ee_geometries)
    assert set(simulator.body_geometry_names) == set(panda.body_geometries)
    assert simulator.joint_names == panda.joint_names
    assert model.nq == panda.dof  # the fingers are locked (fixed), not simulated


def test_ee_offset_transform_accepts_every_documented_form():
    rotation = rpy_to_matrix([0.3, -0.2, 0.1])
    expected = np.eye(4)
    expected[:3, :3], expected[:3, 3] = rotation, [0.1, 0.2, 0.3]
    np.testing.assert_array_equal(ee_offset_transform(None), np.eye(4))
    np.testing.assert_array_equal(ee_offset_transform([0.1, 0.2, 0.3])[:3, 3], [0.1, 0.2, 0.3])
    np.testing.assert_array_equal(ee_offset_transform(expected), expected)
    for pose in (
        SimpleNamespace(rotation=rotation, translation=[0.1, 0.2, 0.3]),
        SimpleNamespace(rotation=rotation, position=[0.1, 0.2, 0.3]),
    ):
        np.testing.assert_array_equal(ee_offset_transform(pose), expected)
    with pytest.raises(InvalidInput, match="robot.ee_offset"):
        ee_offset_transform(SimpleNamespace(rotation=rotation))
    with pytest.raises(InvalidInput, match="robot.ee_offset"):
        ee_offset_transform(np.zeros(2))


def test_fk_and_geom_poses_match_pinocchio(panda, pinocchio_panda):
    reduced, geometry = pinocchio_panda
    data, geometry_data = reduced.createData(), pin.GeometryData(geometry)
    simulator = KinematicSimulator(panda)
    model, mj_data = simulator.model, simulator.data
    rng = np.random.default_rng(1)
    for _ in range(10):
        q = rng.uniform(panda.q_lower, panda.q_upper)
        simulator.reset(q)
        position, rotation = simulator.ee_site_pose()
        pose = panda.ee_pose(q)
        np.testing.assert_allclose(position, pose.position, atol=1e-6)
        np.testing.assert_allclose(rotation, pose.rotation, atol=1e-6)
        pin.updateGeometryPlacements(reduced, data, geometry, geometry_data, q)
        for index, obj in enumerate(geometry.geometryObjects):
            g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, obj.name)
            placement = geometry_data.oMg[index]
            np.testing.assert_allclose(mj_data.geom_xpos[g], placement.translation, atol=1e-6)
            np.testing.assert_allclose(
                mj_data.geom_xmat[g].reshape(3, 3), placement.rotation, atol=1e-6
            )


def test_superquadric_obstacle_is_a_mesh_inscribed_in_its_surface(panda):
    shape = Obstacle(np.zeros(3), [0.1, 0.15, 0.2], powers=[2, 2, 2])
    simulator = KinematicSimulator(panda, [MovingObstacle(shape, Static([0.6, 0.0, 0.4]))])
    model = simulator.model
    geom = simulator.scene.obstacle_geom_ids[0]
    assert model.geom_type[geom] == mujoco.mjtGeom.mjGEOM_MESH
    simulator.reset(Q_READY)
    mesh = model.geom_dataid[geom]
    start, count = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
    local = model.mesh_vert[start : start + count]
    world = simulator.data.geom_xpos[geom] + local @ simulator.data.geom_xmat[geom].reshape(3, 3).T
    gamma = shape.gamma(world - np.array([0.6, 0.0, 0.4]), with_margin=False)
    np.testing.assert_allclose(gamma, 1.0, atol=1e-4)  # every vertex on the true surface


# --- signed distance accuracy -----------------------------------------------------------


def _point_ellipsoid_signed_distance(p, axes):
    """Exact signed distance of a point to an axis-aligned ellipsoid (Lagrange multiplier)."""

    def g(t):
        return np.sum((axes * p / (axes**2 + t)) ** 2) - 1.0

    inside = np.sum((p / axes) ** 2) < 1.0
    low, high = (-np.min(axes**2) * (1 - 1e-15), 0.0) if inside else (0.0, 10.0)
    t = brentq(g, low, high, xtol=1e-16, rtol=1e-15, maxiter=500)
    distance = np.linalg.norm(p * axes**2 / (axes**2 + t) - p)
    return -distance if inside else distance


def test_geom_distance_signed_against_analytic_and_coal():
    import coal

    axes, radius = np.array([0.2, 0.1, 0.05]), 0.09
    xml = f"""<mujoco><option ccd_iterations="{CCD_ITERATIONS}" ccd_tolerance="{CCD_TOLERANCE}">
      <flag contact="disable"/></option><worldbody>
      <body mocap="true"><geom type="sphere" size="{radius}" contype="0" conaffinity="0"/></body>
      <body mocap="true"><geom type="ellipsoid" size="{" ".join(map(str, axes))}"
        contype="0" conaffinity="0"/></body></worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    request, result = coal.DistanceRequest(), coal.DistanceResult()
    rng = np.random.default_rng(2)
    fromto = np.zeros(6)
    errors, coal_errors, depths = [], [], []
    for p in rng.uniform(-0.3, 0.3, (400, 3)):
        data.mocap_pos[0] = p
        mujoco.mj_kinematics(model, data)
        measured = mujoco.mj_geomDistance(model, data, 0, 1, 10.0, fromto)
        exact = _point_ellipsoid_signed_distance(p, axes) - radius
        result.clear()
        by_coal = coal.distance(
            coal.Sphere(radius),
            coal.Transform3s(np.eye(3), p),
            coal.Ellipsoid(*axes),
            coal.Transform3s(),
            request,
            result,
        )
        errors.append(measured - exact)
        coal_errors.append(by_coal - exact)
        depths.append(exact)
        if exact > 0:  # the witness segment joins the closest points
            assert np.linalg.norm(fromto[3:] - fromto[:3]) == pytest.approx(exact, abs=1e-7)
    depths = np.array(depths)
    assert (depths < 0).sum() > 50  # plenty of penetrating cases, some with the center inside
    assert np.abs(errors).max() < 1e-7
    assert np.abs(coal_errors).max() < 1e-5


def test_robot_clearance_matches_coal_with_penetration(panda, pinocchio_panda):
    """The probe's EE/body minima equal a coal brute force over every geometry."""
    import coal

    reduced, geometry = pinocchio_panda
    data, geometry_data = reduced.createData(), pin.GeometryData(geometry)
    shape = Obstacle(np.zeros(3), [0.12, 0.08, 0.1])
    rotation = rpy_to_matrix(np.array([0.3, -0.2, 0.5]))
    motion = Static([0.35, 0.05, 0.55], orientation=rotation)  # straddles hand and link7
    simulator = KinematicSimulator(panda, [MovingObstacle(shape, motion)])
    clearance = None
    request, result = coal.DistanceRequest(), coal.DistanceResult()
    rng = np.random.default_rng(3)
    for q in [Q_READY, *(Q_READY + rng.normal(0, 0.15, (4, 7)))]:
        q = np.clip(q, panda.q_lower, panda.q_upper)
        simulator.reset(q)
        clearance = simulator.clearance()
        pin.updateGeometryPlacements(reduced, data, geometry, geometry_data, q)
        brute = {"ee": np.inf, "body": np.inf}
        for index, obj in enumerate(geometry.geometryObjects):
            part = "ee" if obj.name in simulator.ee_geometry_names else "body"
            if obj.name not in simulator.ee_geometry_names + simulator.body_geometry_names:
                continue
            placement = geometry_data.oMg[index]
            result.clear()
            distance = coal.distance(
                obj.geometry,
                coal.Transform3s(placement.rotation, placement.translation),
                coal.Ellipsoid(*shape.axes),
                coal.Transform3s(rotation, np.array([0.35, 0.05, 0.55])),
                request,
                result,
            )
            brute[part] = min(brute[part], distance)
        assert clearance.ee[0] == pytest.approx(brute["ee"], abs=1e-5)
        assert clearance.body[0] == pytest.approx(brute["body"], abs=1e-5)
    simulator.reset(Q_READY)
    assert min(simulator.clearance().ee[0], simulator.clearance().body[0]) < 0  # penetrating


# --- dynamics ---------------------------------------------------------------------------


def test_velocity_tracking_settles_close_but_not_exact(panda):
    simulator = MujocoSimulator(panda)
    simulator.reset(Q_READY)
    command = np.array([0.3, -0.2, 0.25, 0.3, -0.3, 0.3, 0.5])
    for _ in range(30):  # 0.3 s at 100 Hz
        state = simulator.advance(command, 0.01)
    log = simulator.log()
    assert np.all(np.abs(log.dq[1]) < 0.5 * np.abs(command))  # the servo lags the step
    settled = log.dq[log.t > 0.15]
    assert np.abs(settled - command).max() < 0.01  # close after settling (< 5% of command)
    assert np.abs(state.dq - command).max() > 1e-5  # but not perfect
    assert np.abs(state.q - (Q_READY + 0.3 * command)).max() > 1e-4  # position lags too
    np.testing.assert_array_equal(log.dq_cmd[1:], np.broadcast_to(command, log.dq_cmd[1:].shape))


def test_obstacles_move_per_their_motion_models(panda):
    motions = [
        ConstantVelocity([1.0, -0.5, 0.3], [-1.0, 0.5, 0.2], angular_velocity=[0.0, 0.0, 2.0]),
        ConstantAngularVelocity([0.5, 0.5, 0.5], [0.3, -1.0, 2.0]),
        Sinusoid([0.6, -0.4, 0.8], [0.1, 0.2, 0.0], frequency=2.0),
    ]
    simulator = KinematicSimulator(panda, [moving([0.05, 0.04, 0.03], m) for m in motions])
    simulator.reset(Q_READY)
    for _ in range(5):
        simulator.advance(np.zeros(7), 0.01)
    log = simulator.log()
    assert log.t.shape == (51,)
    np.testing.assert_allclose(log.t, np.arange(51) * 1e-3, atol=1e-12)
    for k in (0, 7, 50):
        for j, motion in enumerate(motions):
            state = motion.state(log.t[k])
            np.testing.assert_allclose(log.obstacle_center[k, j], state.center, atol=1e-12)
            quat = log.obstacle_quat_wxyz[k, j]
            matrix = np.zeros(9)
            mujoco.mju_quat2Mat(matrix, quat)
            np.testing.assert_allclose(matrix.reshape(3, 3), state.rotation, atol=1e-9)
            mocap = simulator.scene.obstacle_mocap_ids[j]
            if k == 50:  # the MuJoCo bodies are where the log says
                np.testing.assert_allclose(simulator.data.mocap_pos[mocap], state.center)


def test_obstacles_do_not_push_the_robot(panda):
    """An obstacle sweeping through the arm leaves the motion bit-for-bit unchanged."""
    sweep = moving([0.15, 0.15, 0.15], ConstantVelocity([-0.6, 0.0, 0.5], [3.0, 0.0, 0.0]))
    command = np.array([0.2, 0.1, -0.1, 0.2, 0.0, -0.2, 0.3])
    runs = []
    for obstacles in ([sweep], []):
        simulator = MujocoSimulator(panda, obstacles)
        simulator.reset(Q_READY)
        for _ in range(40):
            simulator.advance(command, 0.01)
        runs.append(simulator.log())
    with_obstacle, without = runs
    assert with_obstacle.clearance.min() < -0.1  # it went right through the arm
    np.testing.assert_array_equal(with_obstacle.q, without.q)
    np.testing.assert_array_equal(with_obstacle.dq, without.dq)


def test_kinematic_simulator_integrates_exactly_and_clips(panda):
    simulator = KinematicSimulator(panda)
    simulator.reset(Q_READY)
    command = np.array([0.3, -0.2, 0.1, 0.4, -0.5, 0.2, 0.6])
    for _ in range(50):
        state = simulator.advance(command, 0.01)
    np.testing.assert_allclose(state.q, Q_READY + 0.5 * command, atol=1e-12)
    np.testing.assert_allclose(state.dq, command, atol=1e-9)
    # joint 4 runs into its upper limit; joint 1 is commanded beyond its velocity limit
    simulator.reset(Q_READY)
    command = np.zeros(7)
    command[3], command[0] = 2.0, 10.0
    for _ in range(150):
        state = simulator.advance(command, 0.01)
    assert state.q[3] == pytest.approx(panda.q_upper[3])
    assert state.dq[3] == 0.0
    log = simulator.log()
    np.testing.assert_allclose(np.diff(log.q[:200, 0]) / 1e-3, panda.dq_max[0], rtol=1e-9)


def test_advance_checks_its_inputs(panda):
    simulator = KinematicSimulator(panda)
    with pytest.raises(InvalidInput, match="advance"):
        simulator.advance(np.zeros(7), 0.01)
    simulator.reset(Q_READY)
    with pytest.raises(InvalidInput, match="duration"):
        simulator.advance(np.zeros(7), 0.0105)
    with pytest.raises(InvalidInput, match="dq_cmd"):
        simulator.advance(np.full(7, np.nan), 0.01)
    with pytest.raises(InvalidInput, match="q0"):
        simulator.reset(panda.q_upper + 0.1)
    with pytest.raises(InvalidInput, match="physics_rate_hz"):
        SimOptions(physics_rate_hz=400.0)


# --- episode runner and metrics ----------------------------------------------------------


def _setup(panda, goal, obstacles=(), duration=0.5, **kwargs):
    target = panda.ee_pose(goal)
    return EpisodeSetup(
        Q_READY,
        tuple(obstacles),
        duration_s=duration,
        target_position=target.position,
        target_rotation=target.rotation,
        name="unit",
        **kwargs,
    )


def test_episode_logs_and_metrics(panda):
    goal = Q_READY + np.array([0.3, 0.2, -0.2, 0.3, 0.1, -0.2, 0.3])
    obstacle = moving([0.08, 0.06, 0.05], ConstantVelocity([0.3, -0.5, 0.45], [0.0, 1.0, 0.0]))
    controller = JointP(goal, gain=8.0)
    episode = run_episode(
        panda, controller, _setup(panda, goal, [obstacle], 2.0), "mujoco", method="p"
    )
    assert controller.resets == 1
    assert episode.control_t.shape == (200,)
    assert episode.physics.t.shape == (2001,)
    assert episode.ee_position.shape == (2001, 3)
    np.testing.assert_allclose(episode.ee_position[0], panda.ee_pose(Q_READY).position)
    np.testing.assert_array_equal(episode.control_dq_cmd[0], 8.0 * (goal - Q_READY))
    assert np.all(episode.step_time_ns > 0)

    metrics = compute_metrics(episode)
    assert tuple(metrics) == METRIC_FIELDS
    assert metrics["method"] == "p" and metrics["robot"] == "panda"
    assert metrics["scenario"] == "unit"
    for key in ("collision", "ee_collision", "body_collision", "reached"):
        assert isinstance(metrics[key], bool)
    for key in ("min_clearance_m", "min_ee_clearance_m", "min_body_clearance_m"):
        assert isinstance(metrics[key], float)
    assert metrics["min_clearance_m"] == min(
        metrics["min_ee_clearance_m"], metrics["min_body_clearance_m"]
    )
    assert metrics["collision"] == (metrics["min_clearance_m"] < 0)
    assert metrics["reached"] is True
    assert metrics["final_position_error_m"] <= 0.01
    assert 0.0 < metrics["time_to_target_s"] < 2.0
    assert set(metrics["step_time_us"]) == {"median", "p99", "max"}
    assert metrics["step_time_us"]["median"] <= metrics["step_time_us"]["p99"]
    assert metrics["step_time_us"]["p99"] <= metrics["step_time_us"]["max"]
    assert metrics["duration_s"] == 2.0 and metrics["control_rate_hz"] == 100.0
    text = metrics_json(metrics)
    assert "NaN" not in text and "Infinity" not in text
    assert json.loads(text) == metrics

    # time_to_target: from that sample on the error stays within tolerance, not before
    position_error, orientation_error = tracking_errors(episode)
    within = (position_error <= 0.01) & (orientation_error <= np.deg2rad(2.0))
    k = int(np.searchsorted(episode.physics.t, metrics["time_to_target_s"]))
    assert k > 0 and within[k:].all() and not within[k - 1]


def test_metrics_without_obstacles_or_reach_are_null_not_nan(panda):
    goal = Q_READY + 0.4
    goal = np.clip(goal, panda.q_lower, panda.q_upper)
    episode = run_episode(
        panda, JointP(goal, gain=0.5), _setup(panda, goal, (), 0.3), "kinematic", progress=False
    )
    metrics = compute_metrics(episode)
    assert metrics["min_clearance_m"] is None and metrics["min_ee_clearance_m"] is None
    assert metrics["collision"] is False and metrics["body_collision"] is False
    assert metrics["reached"] is False and metrics["time_to_target_s"] is None
    assert metrics["final_position_error_m"] > 0.01
    json.loads(metrics_json(metrics))


def test_run_episode_rejects_bad_commands_and_rates(panda):
    class Broken:
        def step(self, q, t, obstacles, dt):
            return np.full(7, np.nan)

    with pytest.raises(InvalidInput, match="controller.step"):
        run_episode(panda, Broken(), _setup(panda, Q_READY), "kinematic")
    with pytest.raises(InvalidInput, match="physics_rate_hz"):
        _setup(panda, Q_READY, physics_rate_hz=1050.0)
    with pytest.raises(InvalidInput, match="duration_s"):
        _setup(panda, Q_READY, duration=0.015)
    with pytest.raises(InvalidInput, match="simulator"):
        run_episode(panda, JointP(Q_READY), _setup(panda, Q_READY), "gazebo")


def test_controller_sees_obstacle_snapshots_at_control_times(panda):
    motion = ConstantVelocity([0.8, 0.0, 0.5], [-0.5, 0.0, 0.0])
    seen = []

    class Recorder(JointP):
        def step(self, q, t, obstacles, dt):
            seen.append((t, dt, obstacles[0].center.copy(), obstacles[0].linear_velocity))
            return super().step(q, t, obstacles, dt)

    run_episode(
        panda,
        Recorder(Q_READY),
        _setup(panda, Q_READY, [moving([0.05] * 3, motion)], 0.1),
        "kinematic",
    )
    assert len(seen) == 10
    for k, (t, dt, center, velocity) in enumerate(seen):
        assert t == pytest.approx(0.01 * k) and dt == pytest.approx(0.01)
        np.testing.assert_allclose(center, motion.state(t).center)
        np.testing.assert_allclose(velocity, [-0.5, 0.0, 0.0])


# --- plots ------------------------------------------------------------------------------


def test_plots_write_figures(panda, tmp_path):
    goal = Q_READY + 0.2
    obstacle = moving([0.06] * 3, ConstantVelocity([0.5, -0.4, 0.5], [0.0, 1.0, 0.0]))
    episodes = {
        name: run_episode(
            panda,
            JointP(goal, gain),
            _setup(panda, goal, [obstacle], 0.3),
            "kinematic",
            method=name,
        )
        for name, gain in (("slow", 1.0), ("fast", 5.0))
    }
    single = plot_episode(episodes["fast"], tmp_path / "episode.png", d_m=0.05, d_i=0.15)
    both = plot_comparison(episodes, tmp_path / "compare.png", d_m=0.05, d_i=0.15)
    for path in (single, both):
        assert path.is_file() and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_run_episode_accepts_a_plain_tuple(panda):
    episode = run_episode(panda, JointP(Q_READY), (Q_READY, [], 0.05, 100.0), "kinematic")
    assert episode.physics.t.shape == (51,) and episode.control_t.shape == (5,)
    assert compute_metrics(episode)["reached"] is False  # no target given
