"""The whole-body controller (Eq 23-28), its baselines and the peer methods."""

import numpy as np
import pytest

from rwoa import InvalidInput, LinearDS, Obstacle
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
