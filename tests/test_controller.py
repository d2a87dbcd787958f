"""The whole-body controller (Eq 23-28), its baselines and the peer methods."""

import numpy as np
import pytest

from rwoa import CallableDS, InvalidInput, LinearDS, Obstacle
from rwoa.control import ControllerParams, make_controller
from rwoa.robot import load_robot

Q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785])


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


@pytest.fixture(scope="module")
def ds(panda):
    return LinearDS(panda.ee_position(Q0) + np.array([0.05, 0.25, -0.1]), 1.5)


def integrate(robot, controller, q, obstacles=(), steps=400, dt=0.01):
    controller.reset()
    for k in range(steps):
        q = q + controller.step(q, k * dt, list(obstacles), dt) * dt
    return q


def test_without_obstacles_all_three_give_the_same_command(panda, ds):
    commands = [
        make_controller(name, panda, ds).step(Q0, 0.0, [], 0.01) for name in ("none", "ds", "rwoa")
    ]
    np.testing.assert_allclose(commands[0], commands[1], atol=1e-12)
    np.testing.assert_allclose(commands[0], commands[2], atol=1e-12)
    assert np.abs(commands[0]).max() > 1e-3  # it is moving


@pytest.mark.parametrize("name", ["none", "ds", "rwoa"])
def test_converges_to_target_pose_without_obstacles(panda, ds, name):
    controller = make_controller(name, panda, ds)
    q = integrate(panda, controller, Q0.copy(), steps=600)
    pose0, pose = panda.ee_pose(Q0), panda.ee_pose(q)
    assert np.linalg.norm(pose.position - ds.attractor) < 1e-3
    angle = np.arccos(np.clip((np.trace(pose0.rotation.T @ pose.rotation) - 1) / 2, -1, 1))
    assert angle < np.deg2rad(0.5)  # the initial orientation is kept


def test_body_obstacle_rwoa_keeps_ee_twist_and_increases_body_clearance(panda, ds):
    # A pose whose self-motion moves the elbow well, and an obstacle 3 cm from the elbow
    # on the side the self-motion can move away from; the EE is far from it.
    q = np.array([-0.6, 0.4, 0.6, -1.9, -0.3, 2.0, 0.785])
    _, _, vt = np.linalg.svd(panda.ee_jacobian(q))
    elbow = panda.frame_pose(q, "panda_link4").position
    swivel = panda.point_jacobian(q, "panda_link4", elbow) @ vt[-1]
    direction = swivel / np.linalg.norm(swivel)
    obstacle = Obstacle(center=elbow, axes=[0.05] * 3)
    for reach in np.arange(0.10, 0.30, 0.005):  # slide out until 2-4 cm clearance
        obstacle = Obstacle(center=elbow + reach * direction, axes=[0.05] * 3)
        if panda.clearance(q, [obstacle]).body > 0.02:
            break
    start = panda.clearance(q, [obstacle])
    assert 0.0 < start.body < 0.06 and start.ee > 0.2
    target = LinearDS(panda.ee_position(q) + np.array([0.0, 0.2, 0.0]), 1.5)
    rwoa, base = make_controller("rwoa", panda, target), make_controller("ds", panda, target)
    dq_rwoa = rwoa.step(q, 0.0, [obstacle], 0.01)
    dq_ds = base.step(q, 0.0, [obstacle], 0.01)
    assert rwoa.last.delta_h == 1.0 and rwoa.last.body.link == "panda_link4"
    jacobian = panda.ee_jacobian(q)
    scale = rwoa.last.velocity_scale  # uniform velocity-limit scaling of the whole command
    np.testing.assert_allclose(jacobian @ dq_rwoa, scale * (jacobian @ dq_ds), atol=2e-3)
    dt = 0.01
    gain_rwoa = panda.clearance(q + dq_rwoa * dt, [obstacle]).body - start.body
    gain_ds = panda.clearance(q + dq_ds * dt, [obstacle]).body - start.body
    assert gain_rwoa > gain_ds + 5e-4


def _stretched():
    return np.array([0.0, 0.0, 0.0, -0.07, 0.0, 0.05, 0.0])  # joint 4 near its upper limit


@pytest.mark.parametrize("name", ["none", "ds", "rwoa", "apf", "neo"])
@pytest.mark.parametrize("case", ["singular", "enveloping_ee", "coincident_link", "empty"])
def test_never_nan_and_never_exceeds_velocity_limits(panda, ds, name, case):
    q = Q0.copy()
    obstacles = []
    if case == "singular":
        q = _stretched()
    elif case == "enveloping_ee":
        obstacles = [Obstacle(center=panda.ee_position(q), axes=[0.3, 0.3, 0.3], margin=1.5)]
    elif case == "coincident_link":
        center = panda.frame_pose(q, "panda_link4").position
        obstacles = [Obstacle(center=center, axes=[0.05, 0.05, 0.05])]
    controller = make_controller(name, panda, ds)
    for k in range(30):
        dq = controller.step(q, k * 0.01, obstacles, 0.01)
        assert np.all(np.isfinite(dq))
        assert np.all(np.abs(dq) <= panda.dq_max + 1e-12)
        q_next = q + dq * 0.01
        assert np.all(q_next >= panda.q_lower - 1e-9) and np.all(q_next <= panda.q_upper + 1e-9)
        q = q_next


def test_position_limits_are_never_crossed(panda):
    # Joint 1 starts 0.05 rad below its upper limit; the target lies further around the
    # base, so the task pushes joint 1 past its limit unless it is saturated.
    q = Q0.copy()
    q[0] = panda.q_upper[0] - 0.05
    p = panda.ee_position(q)
    angle = 0.5
    rotation = np.array(
        [[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]]
    )
    controller = make_controller("rwoa", panda, LinearDS(rotation @ p, 2.0))
    upper = panda.q_upper - controller.params.position_limit_buffer
    saturated = False
    for k in range(200):
        q = q + controller.step(q, k * 0.01, [], 0.01) * 0.01
        assert np.all(q <= upper + 1e-9)
        saturated |= bool(controller.last.saturated[0])
    assert saturated  # joint 1 reached its bound and was saturated
    assert q[0] == pytest.approx(upper[0], abs=1e-6)


def test_priority_mode_keeps_the_task_scale(panda, ds):
    elbow = panda.frame_pose(Q0, "panda_link4").position
    obstacle = Obstacle(center=elbow + np.array([0.0, 0.0, 0.16]), axes=[0.05] * 3)
    params = ControllerParams(limit_mode="priority")
    controller = make_controller("rwoa", panda, ds, params)
    dq = controller.step(Q0, 0.0, [obstacle], 0.01)
    assert np.all(np.abs(dq) <= panda.dq_max + 1e-12)
    task = panda.evaluate(Q0, [], 0.0).ee_jacobian @ dq
    plain = make_controller("ds", panda, ds)
    np.testing.assert_allclose(
        task, panda.ee_jacobian(Q0) @ plain.step(Q0, 0.0, [obstacle], 0.01), atol=2e-3
    )


def test_reference_is_reanchored_when_tracking_error_grows(panda, ds):
    controller = make_controller("rwoa", panda, ds)
    controller.step(Q0, 0.0, [], 0.01)
    q_far = Q0 + np.array([0.3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])  # the arm was pushed away
    controller.step(q_far, 0.01, [], 0.01)
    error = controller.last.reference - panda.ee_position(q_far)
    assert np.linalg.norm(error) <= controller.params.max_tracking_error + 1e-12


def test_bad_input(panda, ds):
    with pytest.raises(InvalidInput, match="name"):
        make_controller("fast", panda, ds)
    controller = make_controller("rwoa", panda, ds)
    with pytest.raises(InvalidInput, match="q"):
        controller.step(np.zeros(6), 0.0, [], 0.01)
    with pytest.raises(InvalidInput, match="q"):
        controller.step(np.full(7, np.nan), 0.0, [], 0.01)
    with pytest.raises(InvalidInput, match="dt"):
        controller.step(Q0, 0.0, [], 0.0)
    with pytest.raises(InvalidInput, match="critical_distance"):
        ControllerParams(critical_distance=0.3, influence_distance=0.2)
    with pytest.raises(InvalidInput, match="nominal_velocity"):
        ControllerParams(nominal_velocity=-1.0)
    with pytest.raises(InvalidInput, match="controller.gain"):
        ControllerParams.from_dict({"gain": 1.0})
    with pytest.raises(InvalidInput, match="limit_mode"):
        ControllerParams(limit_mode="clip")


def test_peer_parameters_are_validated():
    from rwoa.control.peers import PotentialFieldParams, VelocityDamperParams

    with pytest.raises(InvalidInput, match="gain"):
        PotentialFieldParams(gain=-1.0)
    with pytest.raises(InvalidInput, match="slack_weight"):
        VelocityDamperParams(slack_weight=0.0)
    with pytest.raises(InvalidInput, match="stop_distance"):
        VelocityDamperParams(stop_distance=0.3, influence_distance=0.2)


# --- the compiled step (rwoa.control._step) against the numpy reference ------------------

LINKS = ["panda_link2", "panda_link3", "panda_link4", "panda_link5", "panda_link6"]
SUPERQUADRICS = [
    (np.array([0.04, 0.06, 0.08]), np.array([2, 1, 2])),
    (np.full(3, 0.05), np.full(3, 2)),
]


def random_params(rng):
    critical = rng.uniform(0.05, 0.12)
    safety_distance = rng.uniform(0.01, 0.04)
    return ControllerParams(
        critical_distance=critical,
        influence_distance=critical + rng.uniform(0.05, 0.2),
        nominal_velocity=rng.uniform(0.2, 1.0),
        max_delta_v=rng.uniform(2.0, 10.0),
        track_obstacle_velocity=bool(rng.integers(2)),
        max_critical_speed=rng.uniform(0.3, 1.5),
        safety_velocity=rng.uniform(0.1, 0.6),
        safety_distance=safety_distance,
        safety_influence_distance=safety_distance + rng.uniform(0.02, 0.1),
        position_gain=rng.uniform(1.0, 10.0),
        orientation_gain=rng.uniform(0.5, 4.0),
        max_tracking_error=rng.uniform(0.01, 0.08),
        max_ee_speed=float(rng.choice([0.0, rng.uniform(0.2, 1.5)])),
        max_ee_angular_speed=rng.uniform(0.2, 2.0),
        damping=rng.uniform(0.0, 0.05),
        singular_threshold=rng.uniform(0.02, 0.08),
        nullspace_damping=rng.uniform(0.005, 0.05),
        joint_velocity_limits=bool(rng.random() < 0.8),
        joint_position_limits=bool(rng.random() < 0.8),
        limit_mode=str(rng.choice(["uniform", "priority"])),
        position_limit_buffer=rng.uniform(0.0, 0.05),
    )


def random_configuration(robot, rng, kind):
    """q within the limits; ``near_limits`` puts some joints at or beyond the buffered
    bounds, ``singular`` starts from the stretched arm."""
    if kind == "singular":
        return _stretched() + rng.normal(scale=1e-3, size=7)
    q = rng.uniform(robot.q_lower + 0.1, robot.q_upper - 0.1)
    if kind == "near_limits":
        for joint in rng.choice(7, size=rng.integers(1, 4), replace=False):
            bound = robot.q_upper[joint] if rng.random() < 0.5 else robot.q_lower[joint]
            q[joint] = bound - np.sign(bound - q[joint]) * rng.uniform(0.0, 0.06)
    return q


def random_obstacles(robot, q, rng, count):
    """Moving ellipsoids and superquadrics close to random links and to the EE."""
    obstacles = []
    for k in range(count):
        if k == 0 or rng.random() < 0.3:
            anchor = robot.ee_position(q)
        else:
            anchor = robot.frame_pose(q, str(rng.choice(LINKS))).position
        axes, powers = rng.uniform(0.03, 0.1, size=3), np.ones(3)
        if rng.random() < 0.3:  # two superquadric shapes (each costs its distance mesh once)
            axes, powers = SUPERQUADRICS[int(rng.integers(2))]
        direction = rng.normal(size=3)
        reach = rng.uniform(-0.02, 0.15) if k == 0 else rng.uniform(0.0, 0.3)
        center = anchor + direction / np.linalg.norm(direction) * (axes.max() + reach)
        obstacles.append(
            Obstacle(
                center=center,
                axes=axes,
                powers=powers,
                orientation=rng.normal(size=4),
                linear_velocity=rng.normal(scale=0.3, size=3),
                angular_velocity=rng.normal(scale=0.5, size=3) * (rng.random() < 0.5),
                margin=rng.uniform(1.0, 1.4),
                reactivity=rng.uniform(0.5, 2.0),
                smoothing=rng.uniform(0.5, 2.0),
            )
        )
    return obstacles


def assert_same_point(a, b):
    assert (a is None) == (b is None)
    if a is not None:
        assert (a.link, a.geometry, a.obstacle_index) == (b.link, b.geometry, b.obstacle_index)
        assert a.distance == pytest.approx(b.distance, abs=1e-12)
        np.testing.assert_allclose(a.jacobian, b.jacobian, rtol=0, atol=1e-12)


def assert_same_step(fused, reference, dq_fused, dq_reference):
    """The command and every StepInfo field agree to 1e-9."""
    f, r = fused.last, reference.last
    assert set(f._fields) == set(r._fields)
    np.testing.assert_allclose(dq_fused, dq_reference, rtol=0, atol=1e-9)
    for name in ("ee_position", "reference", "task_velocity", "safety_velocity"):
        np.testing.assert_allclose(getattr(f, name), getattr(r, name), rtol=0, atol=1e-9)
    for name in ("velocity_scale", "delta_h", "delta_v", "v0", "damping"):
        assert type(getattr(f, name)) is float
        assert getattr(f, name) == pytest.approx(getattr(r, name), rel=0, abs=1e-9), name
    assert f.saturated.dtype == bool and f.saturated.shape == (7,)
    np.testing.assert_array_equal(f.saturated, r.saturated)
    assert_same_point(f.ee, r.ee)
    assert_same_point(f.body, r.body)
    np.testing.assert_allclose(fused._reference, reference._reference, rtol=0, atol=1e-9)


@pytest.mark.parametrize("kind", ["free", "near_limits", "singular"])
def test_fused_step_matches_the_numpy_reference(panda, kind):
    rng = np.random.default_rng(["free", "near_limits", "singular"].index(kind))
    seen = dict.fromkeys(
        ["saturated", "re-solved", "body", "safety", "scaled", "reanchored", "inside"], 0
    )
    for _ in range(40):
        params = random_params(rng)
        q = random_configuration(panda, rng, kind)
        obstacles = random_obstacles(panda, q, rng, int(rng.choice([0, 1, 3, 6])))
        target = panda.ee_position(q) + rng.normal(scale=0.3, size=3)
        ds = LinearDS(target, rng.uniform(0.5, 4.0))
        name = str(rng.choice(["none", "ds", "rwoa", "rwoa"]))
        orientation = None if rng.random() < 0.5 else rng.normal(size=4)
        fused, reference = (
            make_controller(name, panda, ds, params, target_orientation=orientation, fused=fused)
            for fused in (True, False)
        )
        dt = float(rng.choice([0.005, 0.01, 0.03]))
        for k in range(6):
            if k == 3:  # the arm was pushed: the reference is re-anchored
                q = np.clip(q + rng.normal(scale=0.1, size=7), panda.q_lower, panda.q_upper)
            dq = fused.step(q, k * dt, obstacles, dt)
            dq_reference = reference.step(q, k * dt, obstacles, dt)
            assert np.all(np.isfinite(dq))
            assert_same_step(fused, reference, dq, dq_reference)
            info = fused.last
            seen["saturated"] += bool(info.saturated.any())
            seen["re-solved"] += bool(info.saturated.any() and not info.saturated.all())
            seen["body"] += info.delta_h > 0
            seen["safety"] += bool(np.any(info.safety_velocity != 0))
            seen["scaled"] += info.velocity_scale < 1
            error = np.linalg.norm(info.reference - info.ee_position)
            seen["reanchored"] += error == pytest.approx(params.max_tracking_error, rel=1e-9)
            seen["inside"] += any(o.gamma(info.reference) <= 1 for o in obstacles)
            q = q + dq * dt
    # the cases exercise every branch that they are meant to
    assert seen["body"] > 10 and seen["scaled"] > 10 and seen["reanchored"] > 10
    assert seen["safety"] > 0 and seen["inside"] > 0
    if kind == "near_limits":
        assert seen["saturated"] > 20 and seen["re-solved"] > 20


def test_fused_step_with_any_ds_and_priority_limits(panda):
    """A DS that is not a LinearDS is called from Python. Priority mode with the task
    part scaled down and the null-space term on puts some joint at its velocity limit."""
    rng = np.random.default_rng(7)
    attractor = panda.ee_position(Q0) + np.array([0.1, 0.3, -0.2])
    wrapped = CallableDS(lambda x: -10.0 * (x - attractor) + 0.2 * np.sin(5 * x), attractor)
    params = ControllerParams(limit_mode="priority", max_ee_speed=0.0, max_tracking_error=0.02)
    fused, reference = (
        make_controller("rwoa", panda, wrapped, params, fused=fused) for fused in (True, False)
    )
    elbow = panda.frame_pose(Q0, "panda_link4").position
    obstacles = [Obstacle(center=elbow + [0.0, 0.0, 0.12], axes=[0.05] * 3)]
    q, partial = Q0.copy(), 0
    for k in range(60):
        dq = fused.step(q, k * 0.01, obstacles, 0.01)
        assert_same_step(fused, reference, dq, reference.step(q, k * 0.01, obstacles, 0.01))
        info = fused.last
        at_limit = np.abs(dq) >= panda.dq_max * (1 - 1e-12)
        if info.delta_h > 0 and info.velocity_scale < 1 and at_limit.any():
            partial += 1
        q = q + dq * 0.01 + rng.normal(scale=2e-3, size=7)  # tracking error
    assert partial > 5


def test_fused_step_adds_the_approach_speed_of_a_spinning_obstacle(panda, ds):
    """Between d_m and d_i delta_v = 0, so v0 is the approach speed of the obstacle's
    material point at the witness point, n0 . (v + w x (p - c)) (Eq 22 + tracking)."""
    elbow = panda.frame_pose(Q0, "panda_link4").position
    obstacle = Obstacle(
        center=elbow + np.array([-0.1, 0.0, 0.25]),
        axes=[0.04, 0.05, 0.06],
        linear_velocity=[0.0, 0.05, -0.2],
        angular_velocity=[1.5, -2.0, 0.5],
    )
    fused, reference = (make_controller("rwoa", panda, ds, fused=fused) for fused in (True, False))
    dq = fused.step(Q0, 0.0, [obstacle], 0.01)
    assert_same_step(fused, reference, dq, reference.step(Q0, 0.0, [obstacle], 0.01))
    body = fused.last.body
    assert 0.1 < body.distance < 0.25 and fused.last.delta_v == 0.0
    offset = body.point_on_obstacle - obstacle.center
    approach = body.normal @ (
        obstacle.linear_velocity + np.cross(obstacle.angular_velocity, offset)
    )
    spin_part = body.normal @ np.cross(obstacle.angular_velocity, offset)
    assert approach > 0.0 and abs(spin_part) > 0.01  # the spin matters
    assert fused.last.v0 == pytest.approx(approach, abs=1e-12)


def test_fused_step_follows_replaced_parameters(panda, ds):
    fused = make_controller("rwoa", panda, ds)
    reference = make_controller("rwoa", panda, ds, fused=False)
    fused.step(Q0, 0.0, [], 0.01)
    reference.step(Q0, 0.0, [], 0.01)
    slow = ControllerParams(max_ee_speed=0.05, position_gain=1.0)
    fused.params = reference.params = slow
    dq = fused.step(Q0, 0.01, [], 0.01)
    assert_same_step(fused, reference, dq, reference.step(Q0, 0.01, [], 0.01))
    assert np.linalg.norm(fused.last.task_velocity[:3]) < 0.1


def test_fused_step_input_checks_and_layouts(panda, ds):
    controller = make_controller("rwoa", panda, ds)
    reference = make_controller("rwoa", panda, ds, fused=False)
    # a list, a strided view and an integer dt give the same command as an array
    strided = np.zeros((7, 2))
    strided[:, 0] = Q0
    for q in (list(Q0), strided[:, 0]):
        controller.reset()
        reference.reset()
        dq = controller.step(q, 0.0, [], 1)
        assert_same_step(controller, reference, dq, reference.step(Q0, 0.0, [], 1))
    for fused in (True, False):
        for velocity in (np.full(3, np.nan), np.zeros(2)):  # not a finite EE velocity
            controller = make_controller("ds", panda, RawDS(velocity, ds.attractor), fused=fused)
            with pytest.raises(InvalidInput, match="f_x"):
                controller.step(Q0, 0.0, [], 0.01)
        with pytest.raises(InvalidInput, match="obstacles"):
            make_controller("ds", panda, ds, fused=fused).step(Q0, 0.0, ["a box"], 0.01)


class RawDS:
    """A DS that returns a fixed velocity, unchecked."""

    def __init__(self, velocity, attractor):
        self.velocity, self.attractor = velocity, attractor

    def __call__(self, x):
        return self.velocity


def test_compiled_log_so3_matches_rotations():
    from rwoa.control._step import log_so3 as compiled_log_so3
    from rwoa.rotations import exp_so3, log_so3

    rng = np.random.default_rng(3)
    axes = rng.normal(size=(300, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.concatenate(
        [
            rng.uniform(0, np.pi, 100),
            rng.uniform(0, 1e-6, 50),  # the small-angle branch
            np.pi - rng.uniform(0, 1e-2, 100),  # the branch near pi
            np.full(50, np.pi),
        ]
    )
    for axis, angle in zip(axes, angles, strict=True):
        rotation = exp_so3(angle * axis)
        np.testing.assert_allclose(
            compiled_log_so3(rotation), log_so3(rotation), rtol=0, atol=1e-13
        )
    # exact half turns R = 2 u u^T - I: the axis comes from the symmetric part, and the
    # axes below tie its diagonal, so the column chosen (the first on ties) sets the sign
    for axis in ([1, 0, 0], [1, -1, 0], [1, 0, -1], [0, 1, -1], [1, -1, 1], [1, 1, 1]):
        u = np.array(axis) / np.linalg.norm(axis)
        rotation = 2 * np.outer(u, u) - np.eye(3)
        expected = log_so3(rotation)
        assert np.linalg.norm(expected) == pytest.approx(np.pi)
        np.testing.assert_allclose(compiled_log_so3(rotation), expected, rtol=0, atol=1e-15)
