"""The whole-body controller (Eq 23-28) composed with its strategies, against a
brute-force reference of the step written here with numpy."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from rwoa import CallableDS, InvalidInput, LinearDS, Obstacle
from rwoa.control import (
    AvoidanceStrategy,
    Command,
    ControllerParams,
    DistanceNeeds,
    WholeBodyController,
    make_controller,
)
from rwoa.control.avoidance import NullSpaceAvoidance, TaskOnly
from rwoa.control.limits import bounded
from rwoa.methods import method, method_names, register_method, unregister_method
from rwoa.modulation import modulated_velocity
from rwoa.robot import CriticalPoint, KinematicState, RobotModel, load_robot

Q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785])


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


@pytest.fixture(scope="module")
def ds(panda: RobotModel):
    return LinearDS(panda.ee_position(Q0) + np.array([0.05, 0.25, -0.1]), 1.5)


def integrate(
    robot: RobotModel,
    controller: WholeBodyController,
    q: np.ndarray,
    obstacles: list[Obstacle] = (),
    steps: int = 400,
    dt: float = 0.01,
):
    controller.reset()
    for k in range(steps):
        q = q + controller.step(q, k * dt, list(obstacles), dt) * dt
    return q


def test_without_obstacles_all_three_give_the_same_command(panda: RobotModel, ds: LinearDS):
    commands = [
        make_controller(name, panda, ds).step(Q0, 0.0, [], 0.01) for name in ("none", "ds", "rwoa")
    ]
    np.testing.assert_allclose(commands[0], commands[1], atol=1e-12)
    np.testing.assert_allclose(commands[0], commands[2], atol=1e-12)
    assert np.abs(commands[0]).max() > 1e-3  # it is moving


@pytest.mark.parametrize("name", ["none", "ds", "rwoa"])
def test_converges_to_target_pose_without_obstacles(panda: RobotModel, ds: LinearDS, name: str):
    controller = make_controller(name, panda, ds)
    q = integrate(panda, controller, Q0.copy(), steps=600)
    pose0, pose = panda.ee_pose(Q0), panda.ee_pose(q)
    assert np.linalg.norm(pose.position - ds.attractor) < 1e-3
    angle = np.arccos(np.clip((np.trace(pose0.rotation.T @ pose.rotation) - 1) / 2, -1, 1))
    assert angle < np.deg2rad(0.5)  # the initial orientation is kept


def test_body_obstacle_rwoa_keeps_ee_twist_and_increases_body_clearance(
    panda: RobotModel, ds: LinearDS
):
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
    # limit_mode "priority" (the default): the body term leaves the EE twist as it is
    np.testing.assert_allclose(jacobian @ dq_rwoa, jacobian @ dq_ds, atol=1e-9)
    dt = 0.01
    gain_rwoa = panda.clearance(q + dq_rwoa * dt, [obstacle]).body - start.body
    gain_ds = panda.clearance(q + dq_ds * dt, [obstacle]).body - start.body
    assert gain_rwoa > gain_ds + 5e-4


def _stretched():
    return np.array([0.0, 0.0, 0.0, -0.07, 0.0, 0.05, 0.0])  # joint 4 near its upper limit


@pytest.mark.parametrize("name", ["none", "ds", "rwoa", "apf", "neo"])
@pytest.mark.parametrize("case", ["singular", "enveloping_ee", "coincident_link", "empty"])
def test_never_nan_and_never_exceeds_velocity_limits(
    panda: RobotModel, ds: LinearDS, name: str, case: str
):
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


def test_position_limits_are_never_crossed(panda: RobotModel):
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


def test_priority_mode_keeps_the_task_scale(panda: RobotModel, ds: LinearDS):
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


def test_reference_is_reanchored_when_tracking_error_grows(panda: RobotModel, ds: LinearDS):
    controller = make_controller("rwoa", panda, ds)
    controller.step(Q0, 0.0, [], 0.01)
    q_far = Q0 + np.array([0.3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])  # the arm was pushed away
    controller.step(q_far, 0.01, [], 0.01)
    error = controller.last.reference - panda.ee_position(q_far)
    assert np.linalg.norm(error) <= controller.params.max_tracking_error + 1e-12


def test_bad_input(panda: RobotModel, ds: LinearDS):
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
    from rwoa.control.avoidance import PotentialFieldParams, VelocityDamperParams

    with pytest.raises(InvalidInput, match="gain"):
        PotentialFieldParams(gain=-1.0)
    with pytest.raises(InvalidInput, match="slack_weight"):
        VelocityDamperParams(slack_weight=0.0)
    with pytest.raises(InvalidInput, match="stop_distance"):
        VelocityDamperParams(stop_distance=0.3, influence_distance=0.2)


def test_every_registered_method_builds_and_steps(panda: RobotModel, ds: LinearDS):
    assert method_names()[:5] == ("none", "ds", "rwoa", "apf", "neo")
    elbow = panda.frame_pose(Q0, "panda_link4").position
    obstacles = [Obstacle(center=elbow + [0.0, 0.0, 0.12], axes=[0.05] * 3)]
    for name in method_names():
        controller = make_controller(name, panda, ds)
        entry = method(name)
        assert controller.name == name and controller.robot is panda
        assert (controller.modulate, controller.safety) == (entry.modulate, entry.safety)
        assert isinstance(controller.strategy, AvoidanceStrategy)
        dq = controller.step(Q0, 0.0, obstacles, 0.01)
        assert dq.shape == (7,) and np.all(np.isfinite(dq))
        assert controller.last is not None and controller.params == ControllerParams()
        controller.reset()
        assert controller.last is None
    assert type(make_controller("rwoa", panda, ds).strategy) is NullSpaceAvoidance
    assert type(make_controller("ds", panda, ds).strategy) is TaskOnly


class Freeze:
    """A user's strategy through public names only: stop every joint when anything is
    within 0.3 m, else the task solution of the null-space strategy without a body."""

    def __init__(self):
        self.calls = 0
        self.task_only = TaskOnly()

    def distances(self, params: ControllerParams):
        return DistanceNeeds(0.3, pairs=True)

    def command(
        self,
        robot: RobotModel,
        params: ControllerParams,
        state: KinematicState,
        q: np.ndarray,
        dt: float,
        obstacles: list[Obstacle],
        rows: np.ndarray,
        x_dot: np.ndarray,
    ):
        self.calls += 1
        assert rows.shape[0] == len(obstacles) and x_dot.shape == (6,)
        near = min(state.pairs or (), key=lambda pair: pair.distance, default=None)
        if near is None:
            return self.task_only.command(robot, params, state, q, dt, obstacles, rows, x_dot)
        limited = bounded(robot, params, q, np.zeros(robot.dof), dt)
        return Command(limited.joint_velocity, limited.saturated, limited.scale, near, 0, 0, 0, 0)


def test_a_user_strategy_plugs_in_by_composition_and_by_registry(panda: RobotModel, ds: LinearDS):
    far = [Obstacle(center=[2.0, 2.0, 2.0], axes=[0.05] * 3)]
    elbow = panda.frame_pose(Q0, "panda_link4").position
    near = [Obstacle(center=elbow + [0.0, 0.0, 0.12], axes=[0.05] * 3)]
    strategy = Freeze()
    controller = WholeBodyController(panda, ds, strategy, modulate=True, safety=False)
    plain = make_controller("ds", panda, ds)
    np.testing.assert_array_equal(
        controller.step(Q0, 0.0, far, 0.01), plain.step(Q0, 0.0, far, 0.01)
    )
    np.testing.assert_array_equal(controller.step(Q0, 0.01, near, 0.01), np.zeros(7))
    assert controller.last.body is not None and controller.last.body.distance < 0.3
    assert strategy.calls == 2
    register_method("freeze", Freeze, modulate=False, safety=True, summary="test")
    try:
        assert method_names()[-1] == "freeze"
        registered = make_controller("freeze", panda, ds)
        assert type(registered.strategy) is Freeze and registered.safety
        np.testing.assert_array_equal(registered.step(Q0, 0.0, near, 0.01), np.zeros(7))
    finally:
        unregister_method("freeze")
    assert method_names() == ("none", "ds", "rwoa", "apf", "neo", "predictive")
    with pytest.raises(InvalidInput, match="name"):
        make_controller("freeze", panda, ds)
    with pytest.raises(InvalidInput, match="name"):
        unregister_method("rwoa")
    with pytest.raises(InvalidInput, match="name"):
        register_method("rwoa", Freeze, modulate=True, safety=True)
    with pytest.raises(InvalidInput, match="strategy"):
        WholeBodyController(panda, ds, object(), modulate=True, safety=True)


# --- the compiled step against a brute-force reference written here ---------------------


def literal_pinv(jacobian: np.ndarray, max_damping: float, threshold: float):
    """Damped least squares through the SVD: J^# = V diag(s / (s^2 + lambda^2)) U^T,
    lambda^2 = (1 - (s_min / threshold)^2) max_damping^2 below the threshold."""
    u, s, vt = np.linalg.svd(jacobian, full_matrices=False)
    s_min = s.min() if jacobian.shape[1] >= jacobian.shape[0] else 0.0  # rank < rows
    lam2 = (1 - (s_min / threshold) ** 2) * max_damping**2 if s_min < threshold else 0.0
    return vt.T @ np.diag(s / np.maximum(s**2 + lam2, 1e-12)) @ u.T, np.sqrt(lam2)


def literal_eq23(
    jacobian: np.ndarray,
    x_dot: np.ndarray,
    body: CriticalPoint | None,
    v0: float,
    blend: float,
    p: ControllerParams,
    free: np.ndarray,
):
    """Eq 23 over the joints in ``free``: J^# x_dot + delta_h (J_d0 N)^# (v0 - J_d0 J^# x_dot)."""
    jacobian = jacobian[:, free]
    pinv, damping = literal_pinv(jacobian, p.damping, p.singular_threshold)
    task = pinv @ x_dot
    null = np.zeros_like(task)
    if body is not None and blend > 0:
        j_d0 = body.normal @ body.jacobian[:, free]  # Eq 21
        row = j_d0 @ (np.eye(len(task)) - pinv @ jacobian)  # J_d0 N, N of Eq 15
        denominator = row @ row + p.nullspace_damping**2
        if denominator >= 1e-12:
            null = blend * (v0 - j_d0 @ task) / denominator * row
    return task, null, damping


def literal_blend(d: float, full: float, zero: float):
    if d <= full:
        return 1.0
    return 0.0 if d >= zero else 0.5 * (1 + np.cos(np.pi * (d - full) / (zero - full)))


def literal_step(
    controller: WholeBodyController,
    state: KinematicState,
    reference: np.ndarray,
    goal: np.ndarray,
    q: np.ndarray,
    obstacles: list[Obstacle],
    dt: float,
    rest: np.ndarray | None = None,
):
    """The whole step, literally: (dq, StepInfo fields as a dict, next reference)."""
    p, robot = controller.params, controller.robot
    xi_r = state.ee_position
    error = reference - xi_r
    if np.linalg.norm(error) > p.max_tracking_error:  # Eq 28's reference, re-anchored
        reference = xi_r + error * p.max_tracking_error / np.linalg.norm(error)
    f = controller.ds(reference)  # Eq 1
    if p.max_ee_speed > 0 and np.linalg.norm(f) > p.max_ee_speed:
        f = f * p.max_ee_speed / np.linalg.norm(f)
    xi_dot = modulated_velocity(reference, f, obstacles) if controller.modulate and obstacles else f
    omega = p.orientation_gain * Rotation.from_matrix(goal @ state.ee_rotation.T).as_rotvec()
    if np.linalg.norm(omega) > p.max_ee_angular_speed:
        omega = omega * p.max_ee_angular_speed / np.linalg.norm(omega)
    safety = np.zeros(3)
    if controller.safety and state.ee is not None:  # Eq 25
        sigma = literal_blend(state.ee.distance, p.safety_distance, p.safety_influence_distance)
        safety = sigma * p.safety_velocity * state.ee.normal
    x_dot = np.r_[xi_dot + safety + p.position_gain * (reference - xi_r), omega]  # Eq 28

    body = state.body if isinstance(controller.strategy, NullSpaceAvoidance) else None
    blend = dv = v0 = 0.0
    if body is not None:  # Eq 22, 24
        d, d_m = body.distance, p.critical_distance
        blend = literal_blend(d, d_m, p.influence_distance)
        dv = (
            0.0 if d >= d_m else p.max_delta_v if d <= 0 else min((d_m / d) ** 2 - 1, p.max_delta_v)
        )
        v0 = dv * p.nominal_velocity
        if p.track_obstacle_velocity and blend > 0:
            o = obstacles[body.obstacle_index]
            material = o.linear_velocity + np.cross(
                o.angular_velocity, body.point_on_obstacle - o.center
            )
            v0 += max(body.normal @ material, 0.0)
        v0 = min(v0, p.max_critical_speed)
    limits = literal_priority if p.limit_mode == "priority" else literal_uniform
    dq, saturated, scale, damping = limits(
        robot, state.ee_jacobian, x_dot, body, v0, blend, p, q, dt
    )
    if isinstance(controller.strategy, NullSpaceAvoidance) and p.posture_gain > 0:
        dq = literal_posture(robot, state, p, q, dt, rest, dq, saturated)
    info = dict(
        reference=reference, task_velocity=x_dot, safety_velocity=safety, velocity_scale=scale,
        saturated=saturated, delta_h=blend, delta_v=dv, v0=v0, damping=damping,
    )  # fmt: skip
    return dq, info, reference + (xi_dot + safety) * scale * dt


def literal_posture(robot, state, p, q, dt, rest, dq, saturated):
    """The posture term, last: ``w k_p N (q_rest - q)`` over the free joints, w from the
    closest of the body and EE critical points, and its largest fraction within every
    bound."""
    distances = [point.distance for point in (state.body, state.ee) if point is not None]
    d, d_i = min(distances, default=np.inf), p.influence_distance
    if d <= d_i:
        return dq
    weight = 1.0
    if d < d_i + p.posture_fade_distance:
        weight = 0.5 * (1 - np.cos(np.pi * (d - d_i) / p.posture_fade_distance))
    free = ~saturated
    if free.sum() <= 6:
        return dq
    jacobian = state.ee_jacobian[:, free]
    pinv, _ = literal_pinv(jacobian, p.damping, p.singular_threshold)
    posture = np.zeros(robot.dof)
    posture[free] = (np.eye(free.sum()) - pinv @ jacobian) @ (
        weight * p.posture_gain * (rest - q)[free]
    )
    lo, hi = np.full(robot.dof, -np.inf), np.full(robot.dof, np.inf)
    if p.joint_position_limits:
        lo, hi = literal_bounds(robot, p, q, dt)
    if p.joint_velocity_limits:
        lo, hi = np.maximum(lo, -robot.dq_max), np.minimum(hi, robot.dq_max)
    fractions = [1.0]
    for i in range(robot.dof):
        if abs(posture[i]) > 1e-12:
            bound = hi[i] if posture[i] > 0 else lo[i]
            fractions.append((bound - dq[i]) / posture[i])
    return dq + max(min(fractions), 0.0) * posture


def literal_bounds(robot: RobotModel, p: ControllerParams, q: np.ndarray, dt: float):
    """The joint-velocity bounds (lo, hi) that keep q + dq dt within the buffered limits."""
    buffer = p.position_limit_buffer
    lo = np.minimum((robot.q_lower + buffer - q) / dt, 0)
    hi = np.maximum((robot.q_upper - buffer - q) / dt, 0)
    return lo, hi


def literal_saturate(
    robot: RobotModel,
    jacobian: np.ndarray,
    x_dot: np.ndarray,
    body: CriticalPoint | None,
    v0: float,
    blend: float,
    p: ControllerParams,
    q: np.ndarray,
    dt: float,
    task: np.ndarray,
    null: np.ndarray,
):
    """Saturate the joints of ``task + null`` that cross a position bound, re-solve with
    the free joints, repeat: (task, null, saturated)."""
    n = robot.dof
    saturated = np.zeros(n, bool)
    if not p.joint_position_limits:
        return task, null, saturated
    lo, hi = literal_bounds(robot, p, q, dt)
    fixed = np.zeros(n)
    for _ in range(n):
        dq = task + null
        violating = (dq < lo) | (dq > hi)
        if not violating.any():
            break
        newly = violating & ~saturated
        fixed[newly] = np.clip(dq[newly], lo[newly], hi[newly])
        saturated |= violating
        free = ~saturated
        task, null = fixed.copy(), np.zeros(n)
        if not free.any():
            break
        residual = x_dot - jacobian[:, saturated] @ fixed[saturated]
        v0_free = v0
        if body is not None:
            v0_free = v0 - body.normal @ body.jacobian[:, saturated] @ fixed[saturated]
        task[free], null[free], _ = literal_eq23(jacobian, residual, body, v0_free, blend, p, free)
    dq = task + null
    if ((dq < lo) | (dq > hi)).any():
        task, null = np.clip(dq, lo, hi), np.zeros(n)
    return task, null, saturated


def literal_uniform(robot, jacobian, x_dot, body, v0, blend, p, q, dt):
    """``uniform``: Eq 23, the whole command saturated, then scaled by one factor."""
    n = robot.dof
    task, null, damping = literal_eq23(jacobian, x_dot, body, v0, blend, p, np.ones(n, bool))
    task, null, saturated = literal_saturate(
        robot, jacobian, x_dot, body, v0, blend, p, q, dt, task, null
    )
    scale, dq = 1.0, task + null
    if p.joint_velocity_limits:
        scale = min(1.0, 1 / np.max(np.abs(dq) / robot.dq_max))
        dq = dq * scale
    return dq, saturated, scale, damping


def literal_priority(robot, jacobian, x_dot, body, v0, blend, p, q, dt):
    """``priority``: the task alone saturated and scaled, then Eq 23's homogeneous term
    over the free joints for that task, and the largest fraction of it within the bounds."""
    n = robot.dof
    task, _, damping = literal_eq23(jacobian, x_dot, None, 0.0, 0.0, p, np.ones(n, bool))
    task, _, saturated = literal_saturate(
        robot, jacobian, x_dot, None, 0.0, 0.0, p, q, dt, task, np.zeros(n)
    )
    lo, hi = np.full(n, -np.inf), np.full(n, np.inf)
    if p.joint_position_limits:
        lo, hi = literal_bounds(robot, p, q, dt)
    scale = 1.0
    if p.joint_velocity_limits:
        scale = min(1.0, 1 / np.max(np.abs(task) / robot.dq_max))
        task = task * scale
        lo, hi = np.maximum(lo, -robot.dq_max), np.minimum(hi, robot.dq_max)
    null = np.zeros(n)
    free = ~saturated
    if body is not None and blend > 0 and free.sum() > jacobian.shape[0]:
        pinv, _ = literal_pinv(jacobian[:, free], p.damping, p.singular_threshold)
        j_d0 = body.normal @ body.jacobian  # Eq 21, all joints
        row = j_d0[free] @ (np.eye(free.sum()) - pinv @ jacobian[:, free])  # J_d0 N (free)
        denominator = row @ row + p.nullspace_damping**2
        if denominator >= 1e-12:
            null[free] = blend * (v0 - j_d0 @ task) / denominator * row
    fractions = [1.0]
    for i in range(n):
        if abs(null[i]) > 1e-12:
            bound = hi[i] if null[i] > 0 else lo[i]
            fractions.append((bound - task[i]) / null[i])
    dq = task + max(min(fractions), 0.0) * null
    return dq, saturated, scale, damping


def assert_matches_literal(
    controller: WholeBodyController,
    q: np.ndarray,
    t: float,
    obstacles: list[Obstacle],
    dt: float,
    rest: np.ndarray | None = None,
):
    """One controller step against :func:`literal_step` from the same reference; ``rest``:
    the posture term's q_rest (default: the strategy's, see tests/test_posture.py)."""
    p = controller.params
    reach = p.influence_distance + (p.posture_fade_distance if p.posture_gain > 0 else 0.0)
    state = controller.robot.evaluate(q, obstacles, max(reach, p.safety_influence_distance))
    if not controller.safety:
        state = state._replace(ee=None)
    if not isinstance(controller.strategy, NullSpaceAvoidance):
        state = state._replace(body=None)
    before = controller.reference
    reference = state.ee_position.copy() if before is None else before.copy()
    goal = controller.goal_rotation if controller.goal_rotation is not None else state.ee_rotation
    dq = controller.step(q, t, obstacles, dt)
    if rest is None and isinstance(controller.strategy, NullSpaceAvoidance):
        rest = controller.strategy.rest_posture
    dq_literal, info, next_reference = literal_step(
        controller, state, reference, goal, q, obstacles, dt, rest
    )
    # to rounding: the SVD here and the compiled Jacobi eigensolver differ by ~1e-16
    # relative, amplified by the conditioning of J near singularities and of the re-solve
    # over few free joints (largest seen: 2.6e-9 (1 + |dq|), commands up to ~40 rad/s
    # with the limits off)
    np.testing.assert_allclose(dq, dq_literal, rtol=1e-8, atol=1e-8)
    last = controller.last
    for name, value in info.items():
        np.testing.assert_allclose(getattr(last, name), value, rtol=1e-8, atol=1e-8, err_msg=name)
    for name in ("velocity_scale", "delta_h", "delta_v", "v0", "damping"):
        assert type(getattr(last, name)) is float, name
    assert last.saturated.dtype == bool and last.saturated.shape == (7,)
    np.testing.assert_allclose(controller.reference, next_reference, rtol=0, atol=1e-9)
    return dq


LINKS = ["panda_link2", "panda_link3", "panda_link4", "panda_link5", "panda_link6"]
SUPERQUADRICS = [
    (np.array([0.04, 0.06, 0.08]), np.array([2, 1, 2])),
    (np.full(3, 0.05), np.full(3, 2)),
]


def random_params(rng: np.random.Generator):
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
        posture_gain=float(rng.choice([0.0, rng.uniform(0.5, 20.0)])),
        posture_fade_distance=float(rng.choice([0.0, rng.uniform(0.02, 0.2)])),
        rest_posture=None if rng.random() < 0.5 else tuple(rng.uniform(-2.0, 2.0, 7)),
    )


def random_configuration(robot: RobotModel, rng: np.random.Generator, kind: str):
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


def random_obstacles(robot: RobotModel, q: np.ndarray, rng: np.random.Generator, count: int):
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


@pytest.mark.parametrize("kind", ["free", "near_limits", "singular"])
def test_step_matches_the_literal_reference(panda: RobotModel, kind: str):
    rng = np.random.default_rng(["free", "near_limits", "singular"].index(kind))
    seen = dict.fromkeys(
        ["saturated", "re-solved", "body", "safety", "scaled", "reanchored", "inside", "posture"],
        0,
    )
    for _ in range(40):
        params = random_params(rng)
        q = random_configuration(panda, rng, kind)
        obstacles = random_obstacles(panda, q, rng, int(rng.choice([0, 1, 3, 6])))
        target = panda.ee_position(q) + rng.normal(scale=0.3, size=3)
        ds = LinearDS(target, rng.uniform(0.5, 4.0))
        name = str(rng.choice(["none", "ds", "rwoa", "rwoa"]))
        orientation = None if rng.random() < 0.5 else rng.normal(size=4)
        controller = make_controller(name, panda, ds, params, target_orientation=orientation)
        dt = float(rng.choice([0.005, 0.01, 0.03]))
        rest = q.copy() if params.rest_posture is None else np.array(params.rest_posture)
        for k in range(6):
            if k == 3:  # the arm was pushed: the reference is re-anchored
                q = np.clip(q + rng.normal(scale=0.1, size=7), panda.q_lower, panda.q_upper)
            dq = assert_matches_literal(controller, q, k * dt, obstacles, dt, rest)
            assert np.all(np.isfinite(dq))
            info = controller.last
            seen["saturated"] += bool(info.saturated.any())
            seen["re-solved"] += bool(info.saturated.any() and not info.saturated.all())
            seen["body"] += info.delta_h > 0
            seen["safety"] += bool(np.any(info.safety_velocity != 0))
            seen["scaled"] += info.velocity_scale < 1
            error = np.linalg.norm(info.reference - info.ee_position)
            seen["reanchored"] += error == pytest.approx(params.max_tracking_error, rel=1e-9)
            seen["inside"] += any(o.gamma(info.reference) <= 1 for o in obstacles)
            near = [point.distance for point in (info.body, info.ee) if point is not None]
            seen["posture"] += bool(  # the posture term had something to do
                name == "rwoa"
                and params.posture_gain > 0
                and min(near, default=np.inf) > params.influence_distance
                and np.abs(rest - q).max() > 1e-3
            )
            q = q + dq * dt
    # the cases exercise every branch that they are meant to
    assert seen["body"] > 10 and seen["scaled"] > 10 and seen["reanchored"] > 10
    assert seen["safety"] > 0 and seen["inside"] > 0 and seen["posture"] > 5
    if kind == "near_limits":
        assert seen["saturated"] > 20 and seen["re-solved"] > 20


def test_step_with_any_ds_and_priority_limits(panda: RobotModel):
    """A DS that is not a LinearDS is called from Python. Priority mode with the task
    part scaled down and the null-space term on puts some joint at its velocity limit."""
    rng = np.random.default_rng(7)
    attractor = panda.ee_position(Q0) + np.array([0.1, 0.3, -0.2])
    wrapped = CallableDS(lambda x: -10.0 * (x - attractor) + 0.2 * np.sin(5 * x), attractor)
    params = ControllerParams(limit_mode="priority", max_ee_speed=0.0, max_tracking_error=0.02)
    controller = make_controller("rwoa", panda, wrapped, params)
    elbow = panda.frame_pose(Q0, "panda_link4").position
    obstacles = [Obstacle(center=elbow + [0.0, 0.0, 0.12], axes=[0.05] * 3)]
    q, partial = Q0.copy(), 0
    for k in range(60):
        dq = assert_matches_literal(controller, q, k * 0.01, obstacles, 0.01)
        info = controller.last
        at_limit = np.abs(dq) >= panda.dq_max * (1 - 1e-12)
        if info.delta_h > 0 and info.velocity_scale < 1 and at_limit.any():
            partial += 1
        q = q + dq * 0.01 + rng.normal(scale=2e-3, size=7)  # tracking error
    assert partial > 5


def test_step_adds_the_approach_speed_of_a_spinning_obstacle(panda: RobotModel, ds: LinearDS):
    """Between d_m and d_i delta_v = 0, so v0 is the approach speed of the obstacle's
    material point at the witness point, n0 . (v + w x (p - c)) (Eq 22 + tracking)."""
    elbow = panda.frame_pose(Q0, "panda_link4").position
    obstacle = Obstacle(
        center=elbow + np.array([-0.1, 0.0, 0.25]),
        axes=[0.04, 0.05, 0.06],
        linear_velocity=[0.0, 0.05, -0.2],
        angular_velocity=[1.5, -2.0, 0.5],
    )
    controller = make_controller("rwoa", panda, ds)
    assert_matches_literal(controller, Q0, 0.0, [obstacle], 0.01)
    body = controller.last.body
    assert 0.1 < body.distance < 0.25 and controller.last.delta_v == 0.0
    offset = body.point_on_obstacle - obstacle.center
    approach = body.normal @ (
        obstacle.linear_velocity + np.cross(obstacle.angular_velocity, offset)
    )
    spin_part = body.normal @ np.cross(obstacle.angular_velocity, offset)
    assert approach > 0.0 and abs(spin_part) > 0.01  # the spin matters
    assert controller.last.v0 == pytest.approx(approach, abs=1e-12)


def test_step_follows_replaced_parameters(panda: RobotModel, ds: LinearDS):
    controller = make_controller("rwoa", panda, ds)
    controller.step(Q0, 0.0, [], 0.01)
    controller.params = ControllerParams(max_ee_speed=0.05, position_gain=1.0)
    assert_matches_literal(controller, Q0, 0.01, [], 0.01)
    assert np.linalg.norm(controller.last.task_velocity[:3]) < 0.1


def test_step_input_checks_and_layouts(panda: RobotModel, ds: LinearDS):
    controller = make_controller("rwoa", panda, ds)
    expected = controller.step(Q0, 0.0, [], 1)
    # a list, a strided view and an integer dt give the same command as an array
    strided = np.zeros((7, 2))
    strided[:, 0] = Q0
    for q in (list(Q0), strided[:, 0]):
        controller.reset()
        np.testing.assert_array_equal(controller.step(q, 0.0, [], 1), expected)
    for velocity in (np.full(3, np.nan), np.zeros(2)):  # not a finite EE velocity
        controller = make_controller("ds", panda, RawDS(velocity, ds.attractor))
        with pytest.raises(InvalidInput, match="f_x"):
            controller.step(Q0, 0.0, [], 0.01)
    with pytest.raises(InvalidInput, match="obstacles"):
        make_controller("ds", panda, ds).step(Q0, 0.0, ["a box"], 0.01)


class RawDS:
    """A DS that returns a fixed velocity, unchecked."""

    def __init__(self, velocity: np.ndarray, attractor: np.ndarray):
        self.velocity, self.attractor = velocity, attractor

    def __call__(self, x: np.ndarray):
        return self.velocity
