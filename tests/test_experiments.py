"""The experiments (experiments/, README.md there) that docs/predictive.md cites: the sweep's
distinct cases and the sampled escape's rollouts, so that the figures they printed can
be made again."""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

import numpy as np
import pytest

from rwoa.control.avoidance.predictive import ACCELERATION_LIMITS
from rwoa.modulation import obstacle_rows
from rwoa.obstacles import Obstacle
from rwoa.robot import load_robot

EXPERIMENTS = Path(__file__).resolve().parent.parent / "experiments"
Q_READY = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785])


@pytest.fixture(scope="module")
def scripts():
    sys.path.insert(0, str(EXPERIMENTS))
    try:
        yield importlib.import_module("paper_variants"), importlib.import_module("escape_sampling")
    finally:
        sys.path.remove(str(EXPERIMENTS))


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


def test_sweep_cases_are_the_distinct_shifts_of_the_paper_sweep(scripts):
    variants, _ = scripts
    cases = variants.sweep_cases(2, 0.05)
    assert len(cases) == 13  # the unshifted case once, 2 obstacles x 3 axes x +-5 cm
    keys = {tuple(np.round(c.ravel(), 6)) for c in cases}
    assert len(keys) == 13
    assert np.count_nonzero(cases[0]) == 0
    for c in cases[1:]:
        assert np.count_nonzero(c) == 1 and np.isclose(np.abs(c).max(), 0.05)


def test_escape_rollouts_ramp_at_the_acceleration_limits(scripts, panda):
    _, escape = scripts
    sampler = escape.EscapeSampling("bias")
    sampler._ddq_max = np.array(ACCELERATION_LIMITS["panda"])
    dq_prev = np.zeros(7)
    command = np.zeros(7)
    command[1] = 1.5  # joint 2: 7.5 rad/s^2, so the ramp lasts 0.2 s
    horizons = np.array([0.1, 0.2, 0.5])
    qs = sampler.trajectories(panda, Q_READY, dq_prev, command[None], horizons)[0]
    moved = qs[:, 1] - Q_READY[1]
    # 0.5 a t^2 during the ramp, then the held velocity: 0.15 (0.5 - 0.2 / 2) at 0.5 s
    assert moved == pytest.approx([0.5 * 7.5 * 0.01, 0.5 * 7.5 * 0.04, 1.5 * 0.4], abs=1e-12)
    np.testing.assert_allclose(np.delete(qs, 1, axis=1), np.delete(np.tile(Q_READY, (3, 1)), 1, 1))
    far = sampler.trajectories(panda, Q_READY, dq_prev, 50 * command[None], np.array([5.0]))
    assert far[0, 0, 1] == pytest.approx(panda.q_upper[1])  # clipped at the joint limit


def test_escape_leaves_static_obstacles_to_the_qp(scripts, panda):
    _, escape = scripts
    sampler = escape.EscapeSampling("bias")
    sampler._ddq_max = np.array(ACCELERATION_LIMITS["panda"])
    near = panda.ee_position(Q_READY) + np.array([0.06, 0.0, 0.0])
    still = [Obstacle(center=near, axes=np.full(3, 0.04))]
    rows = obstacle_rows(still)
    assert sampler.pick(panda, Q_READY, np.zeros(7), still, rows) is None
    # the same obstacle moving onto the hand: the last command (rest) is predicted to be
    # hit, and a candidate that is predicted to clear it better is picked
    moving = [Obstacle(center=near + [0.5, 0, 0], axes=np.full(3, 0.04),
                       linear_velocity=[-1.0, 0.0, 0.0])]  # fmt: skip
    sampler._jp = panda.evaluate(Q_READY, (), 0.0).ee_jacobian[:3]
    sampler._x_dot = np.zeros(3)
    picked = sampler.pick(panda, Q_READY, np.zeros(7), moving, obstacle_rows(moving))
    assert picked is not None
    command, qs = picked
    assert np.any(command != 0.0) and qs.shape == (7, 7)


def _script(name: str):
    sys.path.insert(0, str(EXPERIMENTS))
    try:
        return importlib.import_module(name)
    finally:
        sys.path.remove(str(EXPERIMENTS))


def test_plan_track_plans_from_the_arm_to_the_goal_posture(panda):
    plan_track = _script("plan_track")
    tracker = plan_track.PlanTrack(budget_s=2.0)
    target = panda.ee_position(Q_READY) + np.array([0.0, 0.2, -0.1])
    tracker.set_goal(target, panda.ee_pose(Q_READY).rotation)
    plan = tracker.make_plan(panda, Q_READY, [])  # nothing in the way: the first start
    assert plan is not None and plan.shape == (601, 7)
    np.testing.assert_allclose(plan[0], Q_READY, atol=1e-12)
    assert np.linalg.norm(panda.ee_position(plan[-1]) - target) < 0.01
    steps = np.diff(plan, axis=0) / plan_track.PLAN_DT
    assert np.all(np.abs(steps) <= panda.dq_max + 1e-9)


def test_replan_starts_at_the_arm_moving_at_its_velocity(panda):
    replan_track = _script("replan_track")
    tracker = replan_track.ReplanTrack(budget_s=2.0)
    target = panda.ee_position(Q_READY) + np.array([0.0, 0.2, -0.1])
    tracker.set_goal(target, panda.ee_pose(Q_READY).rotation)
    dq = np.array([0.3, -0.2, 0.1, 0.4, 0.0, -0.2, 0.3])
    plan = tracker.replan(panda, Q_READY, dq, [], t=1.0)  # arrives 3.5 s later, at rest
    assert plan is not None
    np.testing.assert_allclose(plan[0], Q_READY, atol=1e-12)
    velocity = (plan[1] - plan[0]) / replan_track.PLAN_DT
    np.testing.assert_allclose(velocity, dq, atol=0.05)  # 10 ms of the plan's acceleration
    assert np.linalg.norm(panda.ee_position(plan[-1]) - target) < 0.01


def _strategy_step(robot, strategy, q, obstacles, x_dot):
    """The first command of ``strategy`` (the arm at rest) at ``q``."""
    from rwoa.control.params import ControllerParams

    state = robot.evaluate(q, obstacles, 0.0)
    return strategy.command(
        robot, ControllerParams(), state, q, 0.01, obstacles, obstacle_rows(obstacles), x_dot
    )


def test_segment_mpc_without_obstacles_commands_what_predictive_does(panda):
    segment_mpc = _script("segment_mpc")
    mpc = segment_mpc.SegmentMPC("hold", 1.0, True)
    spent = mpc.overlap(np.array([0.03, 0.2, 2.0]))
    np.testing.assert_allclose(spent.sum(axis=1), [0.03, 0.2, 2.0])  # every second counted
    np.testing.assert_allclose(spent[1], [0.05, 0.1, 0.05, 0.0, 0.0])
    x_dot = np.array([0.01, -0.005, 0.0, 0.0, 0.0, 0.0])  # small: no bound binds
    reference = segment_mpc.Predictive(segment_mpc.PredictiveParams())
    expected = _strategy_step(panda, reference, Q_READY, [], x_dot)
    first = _strategy_step(panda, mpc, Q_READY, [], x_dot)
    mpc.reset()
    got = _strategy_step(panda, mpc, Q_READY, [], x_dot)
    np.testing.assert_allclose(got.joint_velocity, first.joint_velocity, atol=1e-12)
    np.testing.assert_allclose(got.joint_velocity, expected.joint_velocity, atol=1e-8)
    np.testing.assert_allclose(mpc._plan, np.tile(got.joint_velocity, (5, 1)), atol=1e-8)


def test_segment_mpc_plans_an_escape_within_the_segment_accelerations(panda):
    segment_mpc = _script("segment_mpc")
    mpc = segment_mpc.SegmentMPC("plan", 1.0, True)
    ddq = np.array(ACCELERATION_LIMITS["panda"])
    elbow = panda.frame_pose(Q_READY, "panda_link4").position
    ball = Obstacle(center=elbow + [0.6, 0.0, 0.0], axes=[0.06] * 3,
                    linear_velocity=[-1.5, 0.0, 0.0])  # fmt: skip
    command = _strategy_step(panda, mpc, Q_READY, [ball], np.zeros(6))
    plan = mpc._plan
    assert np.abs(plan[1:]).max() > 5 * np.abs(command.joint_velocity).max()  # later, faster
    step = ddq * np.diff(mpc.midpoints)[:, None]
    assert np.all(np.abs(np.diff(plan, axis=0)) <= step + 1e-9)
    assert np.all(np.abs(command.joint_velocity) <= ddq * 0.01 + 1e-9)  # from rest


def test_sweep_bound_relaxation_kinematics_gradient_and_verification():
    sweep_bound = _script("sweep_bound")
    problem = sweep_bound.Relaxation("o2y+", duration_s=0.4, bin_s=0.1)
    t = np.array([0.05, 0.1, 0.25])
    position, velocity = problem.maps(t)
    # 1 rad/s^2 in the first bin only: 0.5 a t^2, then coasting at 0.1 rad/s
    np.testing.assert_allclose(position[:, 0], [0.00125, 0.005, 0.02])
    np.testing.assert_allclose(velocity[:, 0], [0.05, 0.1, 0.1])
    rng = np.random.default_rng(3)
    x = (rng.uniform(-0.5, 0.5, (problem.bins, 7)) * problem.a_max).ravel()
    value, gradient = problem.objective(x)
    for i in (1, 9, 20):  # central differences of the soft minimum and the penalties
        e = np.zeros_like(x)
        e[i] = 1e-5
        numeric = (problem.objective(x + e)[0] - problem.objective(x - e)[0]) / 2e-5
        assert gradient[i] == pytest.approx(numeric, rel=1e-3, abs=1e-6)
    at_rest = problem.verify(np.zeros_like(x))
    robot = problem.robot
    sampled = min(
        robot.clearance(problem.q0, [problem.obstacle.at(s)]).body
        for s in np.arange(0.0, 0.4 + 1e-9, 0.001)
    )
    assert at_rest["clearance_m"] == pytest.approx(sampled)
    assert at_rest["velocity_ratio"] == 0.0
