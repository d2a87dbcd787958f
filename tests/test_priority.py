"""Task priority under the joint limits (``ControllerParams.limit_mode``): with
``"priority"`` (the default, see docs/controller.md) the body term of ``rwoa`` does not
change the EE velocity that the task-only solve (``ds``) commands under the same limits;
``"uniform"`` scales the whole command and lets the body term slow the task."""

import numpy as np
import pytest

from rwoa import LinearDS, Obstacle
from rwoa.control import ControllerParams, make_controller
from rwoa.robot import RobotModel, load_robot

Q = np.array([-0.6, 0.4, 0.6, -1.9, -0.3, 2.0, 0.785])
"""A pose away from singularities and joint limits whose self-motion moves the elbow."""
DT = 0.01  # [s]


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


def sphere_near_elbow(robot: RobotModel, q: np.ndarray, clearance: float = 0.06) -> Obstacle:
    """A 5 cm sphere straight above the elbow (panda_link4) at ``clearance`` [m] from the
    body (bisection on the sphere's height)."""
    elbow = robot.frame_pose(q, "panda_link4").position
    up = np.array([0.0, 0.0, 1.0])
    low, high = 0.05, 0.5
    for _ in range(50):
        middle = 0.5 * (low + high)
        body = robot.clearance(q, [Obstacle(center=elbow + middle * up, axes=[0.05] * 3)]).body
        low, high = (middle, high) if body < clearance else (low, middle)
    return Obstacle(center=elbow + high * up, axes=[0.05] * 3)


def one_step(robot: RobotModel, q: np.ndarray, name: str, params: ControllerParams, gain=1.5):
    """(dq, StepInfo) of one step toward a target 0.3 m from the EE, the sphere above the
    elbow."""
    target = LinearDS(robot.ee_position(q) + np.array([0.0, 0.3, 0.0]), gain)
    controller = make_controller(name, robot, target, params)
    dq = controller.step(q, 0.0, [sphere_near_elbow(robot, q)], DT)
    return dq, controller.last


def ee_velocity(robot: RobotModel, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
    """The commanded EE linear velocity J dq (3,) [m/s]."""
    return (robot.ee_jacobian(q) @ dq)[:3]


def within_limits(robot: RobotModel, params: ControllerParams, q: np.ndarray, dq: np.ndarray):
    buffer = params.position_limit_buffer
    assert np.all(np.abs(dq) <= robot.dq_max + 1e-12)
    q_next = q + dq * DT
    assert np.all(q_next >= robot.q_lower + buffer - 1e-9)
    assert np.all(q_next <= robot.q_upper - buffer + 1e-9)


PRIORITY = ControllerParams(limit_mode="priority", posture_gain=0.0)
UNIFORM = ControllerParams(limit_mode="uniform", posture_gain=0.0)
"""The posture term off: these tests compare the body term's share alone."""


def test_priority_is_the_default_and_paper_talos_names_uniform():
    """The paper's hierarchy holds by default; ``paper_talos`` keeps its outcome only
    with one factor for the whole command and says so in its file (docs/controller.md)."""
    from rwoa.scenario_run import load

    assert ControllerParams().limit_mode == "priority"
    assert load("paper_talos", check=False).controller_params.limit_mode == "uniform"
    assert load("paper", check=False).controller_params.limit_mode == "priority"


def test_default_rwoa_keeps_the_ee_velocity_of_ds(panda: RobotModel):
    """With the default parameters (posture term on, but off this near an obstacle) the
    body term does not slow the task: the issue's 4.5-fold slow-down is gone."""
    dq_ds, _ = one_step(panda, Q, "ds", ControllerParams())
    dq, info = one_step(panda, Q, "rwoa", ControllerParams())
    assert info.delta_h == 1.0 and info.velocity_scale == 1.0
    np.testing.assert_allclose(
        ee_velocity(panda, Q, dq), ee_velocity(panda, Q, dq_ds), rtol=0, atol=1e-9
    )


def test_body_term_keeps_the_ee_velocity_of_ds(panda: RobotModel):
    """The issue's case: the sphere 6 cm from the elbow, the EE 0.57 m from it. The body
    term asks for more than the velocity limits allow; ``uniform`` scales the whole
    command by 0.14, ``priority`` keeps the task and cuts the body term at the limit."""
    params = PRIORITY
    clearance = panda.clearance(Q, [sphere_near_elbow(panda, Q)])
    assert clearance.body == pytest.approx(0.06, abs=1e-6) and clearance.ee > 0.3
    dq_ds, _ = one_step(panda, Q, "ds", params)
    dq, info = one_step(panda, Q, "rwoa", params)
    assert info.body.link == "panda_link4" and info.delta_h == 1.0
    v_ds, v = ee_velocity(panda, Q, dq_ds), ee_velocity(panda, Q, dq)
    assert np.linalg.norm(v_ds) > 0.3
    np.testing.assert_allclose(v, v_ds, rtol=0, atol=1e-9)
    assert info.velocity_scale == 1.0
    # the body term is on, cut at a velocity limit, and moves the elbow away
    assert np.abs(dq).max() / panda.dq_max[np.abs(dq).argmax()] == pytest.approx(1.0)
    assert np.linalg.norm(dq - dq_ds) > 0.5
    after = panda.clearance(Q + dq * DT, [sphere_near_elbow(panda, Q)]).body
    after_ds = panda.clearance(Q + dq_ds * DT, [sphere_near_elbow(panda, Q)]).body
    assert after > after_ds + 2e-4  # measured: +0.48 mm against +0.15 mm in one step
    within_limits(panda, params, Q, dq)

    # the other mode: one factor for the whole command slows the task
    uniform = UNIFORM
    dq_uniform, info_uniform = one_step(panda, Q, "rwoa", uniform)
    ratio = np.linalg.norm(v_ds) / np.linalg.norm(ee_velocity(panda, Q, dq_uniform))
    assert ratio == pytest.approx(1.0 / info_uniform.velocity_scale, rel=1e-6)
    assert ratio > 4.0  # measured: 6.96
    within_limits(panda, uniform, Q, dq_uniform)


def test_position_limit_cuts_the_body_term_not_the_task(panda: RobotModel):
    """Joint 1 just inside its upper limit, and the body term pushes it further up while
    the task alone fits: ``priority`` keeps ds's EE velocity and stops joint 1 at its
    bound; ``uniform`` saturates joint 1 at the body term's velocity and re-solves the
    task over the other six joints."""
    params = PRIORITY
    q = Q.copy()
    q[0] = panda.q_upper[0] - params.position_limit_buffer - 0.001
    upper_bound = (panda.q_upper[0] - params.position_limit_buffer - q[0]) / DT  # [rad/s]
    dq_ds, info_ds = one_step(panda, q, "ds", params)
    dq, info = one_step(panda, q, "rwoa", params)
    assert not info_ds.saturated.any() and dq_ds[0] < upper_bound  # the task alone fits
    assert info.delta_h == 1.0 and not info.saturated.any()
    np.testing.assert_allclose(ee_velocity(panda, q, dq), ee_velocity(panda, q, dq_ds), atol=1e-9)
    assert dq[0] == pytest.approx(upper_bound, abs=1e-12)  # the body term stops at the bound
    assert np.linalg.norm(dq - dq_ds) > 1.0  # and still acts (measured: 1.29 rad/s)
    within_limits(panda, params, q, dq)

    uniform = UNIFORM
    dq_uniform, info_uniform = one_step(panda, q, "rwoa", uniform)
    assert info_uniform.saturated[0]
    within_limits(panda, uniform, q, dq_uniform)


def test_task_that_exceeds_the_limits_is_scaled_like_ds(panda: RobotModel):
    """A task too fast for the velocity limits: rwoa's task is scaled by the same factor
    as ds's, and the body term gets only what is left within the limits."""
    params = ControllerParams(max_ee_speed=0.0, position_gain=5.0, posture_gain=0.0)
    dq_ds, info_ds = one_step(panda, Q, "ds", params, gain=20.0)
    dq, info = one_step(panda, Q, "rwoa", params, gain=20.0)
    assert info_ds.velocity_scale < 0.5
    assert info.velocity_scale == pytest.approx(info_ds.velocity_scale, rel=1e-12)
    np.testing.assert_allclose(ee_velocity(panda, Q, dq), ee_velocity(panda, Q, dq_ds), atol=1e-9)
    within_limits(panda, params, Q, dq)


@pytest.mark.parametrize("joint", range(7))
@pytest.mark.parametrize("side", ["lower", "upper"])
def test_never_past_a_limit_and_the_task_kept_when_it_has_a_null_space(
    panda: RobotModel, joint: int, side: str
):
    """Each joint 1 mrad inside either buffered limit: the command stays within every
    bound, and where the task leaves more free joints than it has rows, rwoa commands
    ds's EE velocity."""
    params = PRIORITY
    q = Q.copy()
    buffer = params.position_limit_buffer
    if side == "lower":
        q[joint] = panda.q_lower[joint] + buffer + 0.001
    else:
        q[joint] = panda.q_upper[joint] - buffer - 0.001
    dq_ds, info_ds = one_step(panda, q, "ds", params)
    dq, info = one_step(panda, q, "rwoa", params)
    within_limits(panda, params, q, dq)
    np.testing.assert_array_equal(info.saturated, info_ds.saturated)
    if panda.dof - info_ds.saturated.sum() > 6:
        np.testing.assert_allclose(
            ee_velocity(panda, q, dq), ee_velocity(panda, q, dq_ds), atol=1e-9
        )
    else:  # no null space left: the task-only command
        np.testing.assert_allclose(dq, dq_ds, atol=1e-12)
