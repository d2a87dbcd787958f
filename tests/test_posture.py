"""The posture term of ``rwoa`` (``ControllerParams.posture_gain``, beyond the paper):
``w k_p N (q_rest - q)``, the lowest priority (after the EE task and the body term, in
what the joint limits leave), off while an obstacle is within ``influence_distance``."""

import numpy as np
import pytest

from rwoa import InvalidInput, LinearDS, Obstacle
from rwoa.control import ControllerParams, make_controller
from rwoa.control.nullspace import damped_pinv, nullspace_projection, posture_weight
from rwoa.robot import RobotModel, load_robot

Q = np.array([-0.6, 0.4, 0.6, -1.9, -0.3, 2.0, 0.785])
"""A pose away from singularities and joint limits whose self-motion moves the elbow."""
DT = 0.01  # [s]
OFF = ControllerParams(posture_gain=0.0)


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


def self_motion(robot: RobotModel, q: np.ndarray, angle: float, steps: int = 200) -> np.ndarray:
    """``q`` moved along the 1-D self-motion by ``angle`` [rad] of joint-space path (the
    EE pose kept to first order at each small step)."""
    direction = None
    for _ in range(steps):
        _, _, vt = np.linalg.svd(robot.ee_jacobian(q))
        step = vt[-1] if direction is None or vt[-1] @ direction > 0 else -vt[-1]
        direction = step
        q = q + step * angle / steps
    return q


def holding(robot: RobotModel, params: ControllerParams, name: str = "rwoa"):
    """A controller that holds the EE pose of ``Q``: its first step (at ``Q``) sets the
    rest posture and the goal orientation."""
    controller = make_controller(name, robot, LinearDS(robot.ee_position(Q), 1.5), params)
    controller.step(Q, 0.0, [], DT)
    return controller


def run(robot: RobotModel, controller, q: np.ndarray, steps: int, obstacles=()):
    for k in range(steps):
        q = q + controller.step(q, (k + 1) * DT, list(obstacles), DT) * DT
    return q


def test_posture_returns_after_a_self_motion(panda: RobotModel):
    """0.6 rad along the self-motion, the EE pose held: with the term the joints come
    back to the posture of the first step; without it they stay where they were pushed
    (nothing else acts on the redundancy)."""
    pushed = self_motion(panda, Q, 0.6)
    assert np.linalg.norm(pushed - Q) > 0.55
    assert np.linalg.norm(panda.ee_position(pushed) - panda.ee_position(Q)) < 5e-3
    with_term = holding(panda, ControllerParams())
    np.testing.assert_array_equal(with_term.strategy.rest_posture, Q)
    q = run(panda, with_term, pushed, 600)  # 6 s, time constant 1 s
    assert np.linalg.norm(q - Q) < 0.01
    assert np.linalg.norm(panda.ee_position(q) - panda.ee_position(Q)) < 1e-4
    q_off = run(panda, holding(panda, OFF), pushed, 600)
    assert np.linalg.norm(q_off - Q) > 0.5
    assert np.linalg.norm(panda.ee_position(q_off) - panda.ee_position(Q)) < 1e-4


def test_rest_posture_parameter_and_reset(panda: RobotModel):
    """``rest_posture`` names the posture; without it ``reset()`` takes the next step's
    joints."""
    rest = self_motion(panda, Q, -0.4)
    controller = holding(panda, ControllerParams(rest_posture=tuple(rest)))
    np.testing.assert_allclose(controller.strategy.rest_posture, rest)
    q = run(panda, controller, Q, 600)
    assert np.linalg.norm(q - rest) < 0.01
    default = holding(panda, ControllerParams())
    default.reset()
    assert default.strategy.rest_posture is None
    default.step(rest, 0.0, [], DT)
    np.testing.assert_array_equal(default.strategy.rest_posture, rest)


def test_the_term_does_not_move_the_ee(panda: RobotModel):
    """Away from singularities (J^# undamped) the term adds nothing to J dq: the same
    EE twist as with the term off, and a different joint velocity."""
    pushed = self_motion(panda, Q, 0.6)
    with_term, without = holding(panda, ControllerParams()), holding(panda, OFF)
    dq, dq_off = with_term.step(pushed, DT, [], DT), without.step(pushed, DT, [], DT)
    assert with_term.last.damping == 0.0
    jacobian = panda.ee_jacobian(pushed)
    np.testing.assert_allclose(jacobian @ dq, jacobian @ dq_off, rtol=0, atol=1e-9)
    assert np.linalg.norm(dq - dq_off) > 0.3  # the term acts (k_p 0.6 rad away)


def test_a_large_gain_stays_within_the_limits_and_keeps_the_task(panda: RobotModel):
    """The term is cut to what the velocity limits leave: it never slows the task."""
    pushed = self_motion(panda, Q, 0.8)
    big, without = holding(panda, ControllerParams(posture_gain=100.0)), holding(panda, OFF)
    dq, dq_off = big.step(pushed, DT, [], DT), without.step(pushed, DT, [], DT)
    assert np.abs(dq).max() / panda.dq_max[np.abs(dq).argmax()] == pytest.approx(1.0)
    assert np.all(np.abs(dq) <= panda.dq_max + 1e-12) and big.last.velocity_scale == 1.0
    jacobian = panda.ee_jacobian(pushed)
    np.testing.assert_allclose(jacobian @ dq, jacobian @ dq_off, rtol=0, atol=1e-9)


def obstacle_at(robot: RobotModel, q: np.ndarray, clearance: float) -> Obstacle:
    """A 5 cm sphere above the elbow at ``clearance`` [m] from the robot (bisection)."""
    elbow = robot.frame_pose(q, "panda_link4").position
    low, high = 0.05, 1.0
    for _ in range(50):
        middle = 0.5 * (low + high)
        sphere = Obstacle(center=elbow + [0.0, 0.0, middle], axes=[0.05] * 3)
        distance = robot.clearance(q, [sphere])
        low, high = (middle, high) if min(distance.body, distance.ee) < clearance else (low, middle)
    return Obstacle(center=elbow + [0.0, 0.0, high], axes=[0.05] * 3)


@pytest.mark.parametrize("clearance", [0.06, 0.2, 0.25])
def test_off_within_the_influence_distance(panda: RobotModel, clearance: float):
    """An obstacle within d_i (0.25 m) of the robot: the command is exactly that of the
    term off, body term or not."""
    pushed = self_motion(panda, Q, 0.6)
    sphere = obstacle_at(panda, pushed, clearance - 1e-4)
    with_term, without = holding(panda, ControllerParams()), holding(panda, OFF)
    dq = with_term.step(pushed, DT, [sphere], DT)
    np.testing.assert_array_equal(dq, without.step(pushed, DT, [sphere], DT))
    assert with_term.last.body is not None


def test_fades_in_beyond_the_influence_distance(panda: RobotModel):
    """In the band d_i .. d_i + posture_fade_distance the term is weighted by
    ``posture_weight``; beyond it, full. Each time it is ``w`` times the full term."""
    pushed = self_motion(panda, Q, 0.3)
    params = ControllerParams()
    far = holding(panda, params).step(pushed, DT, [], DT)
    off = holding(panda, OFF).step(pushed, DT, [], DT)
    full = far - off
    assert np.linalg.norm(full) > 0.1
    for clearance in (0.27, 0.30, 0.34, 0.40):
        sphere = obstacle_at(panda, pushed, clearance)
        controller = holding(panda, params)
        dq = controller.step(pushed, DT, [sphere], DT)
        dq_off = holding(panda, OFF).step(pushed, DT, [sphere], DT)
        assert controller.last.delta_h == 0.0
        weight = posture_weight(clearance, 0.25, 0.10)
        np.testing.assert_allclose(dq - dq_off, weight * full, rtol=0, atol=1e-6)


def test_posture_weight_is_a_smooth_fade():
    distances = np.linspace(0.0, 0.5, 501)
    weights = np.array([posture_weight(d, 0.25, 0.1) for d in distances])
    assert np.all(weights[distances <= 0.25] == 0.0)
    assert np.all(weights[distances >= 0.35] == 1.0)
    assert np.all(np.diff(weights) >= 0.0) and np.abs(np.diff(weights)).max() < 0.02
    assert posture_weight(0.30, 0.25, 0.1) == pytest.approx(0.5)
    assert posture_weight(0.25, 0.25, 0.0) == 0.0 and posture_weight(0.2501, 0.25, 0.0) == 1.0


def test_nullspace_projection_is_what_the_task_cannot_see(panda: RobotModel):
    rng = np.random.default_rng(3)
    jacobian = panda.ee_jacobian(Q)
    pinv = damped_pinv(jacobian, 0.0, 0.04).pinv
    for _ in range(5):
        v = rng.normal(size=7)
        projected = nullspace_projection(pinv, jacobian, v)
        np.testing.assert_allclose(jacobian @ projected, 0.0, atol=1e-12)
        np.testing.assert_allclose(projected, (np.eye(7) - np.linalg.pinv(jacobian) @ jacobian) @ v)


def test_only_rwoa_has_the_term(panda: RobotModel):
    """``none`` and ``ds`` (the task-only solve) ignore ``posture_gain``."""
    pushed = self_motion(panda, Q, 0.6)
    for name in ("none", "ds"):
        dq = holding(panda, ControllerParams(), name).step(pushed, DT, [], DT)
        np.testing.assert_array_equal(dq, holding(panda, OFF, name).step(pushed, DT, [], DT))


@pytest.mark.parametrize(
    "changes",
    [
        {"posture_gain": -1.0},
        {"posture_gain": float("nan")},
        {"posture_gain": 1e7},
        {"posture_gain": "1"},
        {"posture_fade_distance": float("inf")},
        {"posture_fade_distance": True},
        {"rest_posture": "q0"},
        {"rest_posture": [0.0, float("nan")]},
        {"rest_posture": [0.0, 1e3]},
        {"rest_posture": [0.0, True]},
        {"rest_posture": []},
    ],
)
def test_bad_parameters_are_named(changes: dict):
    (field,) = changes
    with pytest.raises(InvalidInput, match=f"^{field}: "):
        ControllerParams(**changes)


def test_rest_posture_of_the_wrong_length(panda: RobotModel):
    controller = make_controller(
        "rwoa", panda, LinearDS(panda.ee_position(Q), 1.5), {"rest_posture": [0.0] * 6}
    )
    with pytest.raises(InvalidInput, match="^rest_posture: .*7 joint positions"):
        controller.step(Q, 0.0, [], DT)
