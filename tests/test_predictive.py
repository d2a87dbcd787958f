"""The ``predictive`` method (rwoa.control.avoidance.predictive): limits, prediction,
self and floor rows, and one closed-loop suite scenario that the paper's method fails."""

from __future__ import annotations

import numpy as np
import pytest

import rwoa
from rwoa.control import make_controller
from rwoa.control.avoidance._predictive_kernels import stacked_rows
from rwoa.control.avoidance.predictive import (
    ACCELERATION_LIMITS,
    Predictive,
    PredictiveParams,
    acceleration_limits,
    joint_bounds,
)
from rwoa.control.avoidance.self_floor import SelfAndFloor
from rwoa.errors import InvalidInput
from rwoa.modulation import obstacle_rows
from rwoa.robot import load_robot

Q_READY = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785])


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


def test_joint_bounds_keep_velocity_acceleration_and_braking(panda):
    rng = np.random.default_rng(3)
    ddq = acceleration_limits(panda, PredictiveParams())
    dt = 0.01
    for _ in range(200):
        q = rng.uniform(panda.q_lower, panda.q_upper)
        dq_prev = rng.uniform(-panda.dq_max, panda.dq_max)
        lo, hi = joint_bounds(q, dq_prev, panda.q_lower, panda.q_upper, panda.dq_max, ddq, 0.02, dt)
        assert np.all(lo <= hi + 1e-12)
        assert np.all(np.abs(lo) <= panda.dq_max + 1e-12) and np.all(
            np.abs(hi) <= panda.dq_max + 1e-12
        )
        step = ddq * dt
        room_up = np.maximum(panda.q_upper - 0.02 - q, 0.0)
        room_down = np.maximum(q - panda.q_lower - 0.02, 0.0)
        position_hi = np.minimum(np.minimum(panda.dq_max, np.sqrt(2 * ddq * room_up)), room_up / dt)
        position_lo = -np.minimum(
            np.minimum(panda.dq_max, np.sqrt(2 * ddq * room_down)), room_down / dt
        )
        braking = (position_hi < dq_prev - step) | (position_lo > dq_prev + step)
        # a joint that cannot brake in time brakes at the acceleration limit
        assert np.all(np.abs(np.abs(hi - dq_prev)[braking] - step[braking]) < 1e-9)
        ok = ~braking  # elsewhere: inside the acceleration box and the braking bound
        assert np.all(hi[ok] <= np.minimum(dq_prev + step, position_hi)[ok] + 1e-9)
        assert np.all(lo[ok] >= np.maximum(dq_prev - step, position_lo)[ok] - 1e-9)
        assert np.all(np.maximum(hi, 0.0)[ok] ** 2 <= 2 * ddq[ok] * room_up[ok] + 1e-9)


def test_acceleration_limits_are_the_datasheet_values_and_checked(panda):
    assert np.allclose(acceleration_limits(panda, PredictiveParams()), ACCELERATION_LIMITS["panda"])
    assert np.allclose(
        acceleration_limits(panda, PredictiveParams(acceleration_limits=(5.0,) * 7)), 5.0
    )
    with pytest.raises(InvalidInput, match="acceleration_limits"):
        acceleration_limits(panda, PredictiveParams(acceleration_limits=(5.0,) * 6))
    with pytest.raises(InvalidInput, match="horizons_s"):
        PredictiveParams(horizons_s=(0.0, 0.5))
    with pytest.raises(InvalidInput, match="stop_distance"):
        PredictiveParams(stop_distance=-0.1)


def test_extrapolated_rows_move_and_turn_at_constant_velocity():
    obstacle = rwoa.Obstacle(
        center=[0.5, 0.0, 0.4], axes=[0.1, 0.05, 0.2],
        linear_velocity=[0.0, -1.0, 0.5], angular_velocity=[0.0, 0.0, np.pi],
    )  # fmt: skip
    moved, taus = stacked_rows(obstacle_rows([obstacle]), np.array([0.25, 0.5]), np.array([2.0]))
    assert np.allclose(taus, [0.5, 1.0])  # the horizons stretched 2 times
    moved = moved[:1]
    assert np.allclose(moved[0, 0:3], [0.5, -0.5, 0.65])
    rotation = moved[0, 3:12].reshape(3, 3)  # a quarter turn about z
    quarter = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    assert np.allclose(rotation @ obstacle.rotation.T, quarter, atol=1e-12)


def _controller(panda, name):
    ds = rwoa.LinearDS(panda.ee_position(Q_READY), gain=1.5)  # holds the pose
    return make_controller(name, panda, ds)


def test_commands_respect_velocity_and_acceleration_limits(panda):
    controller = _controller(panda, "predictive")
    ddq = np.array(ACCELERATION_LIMITS["panda"])
    ball = rwoa.Obstacle(center=[0.9, 0.0, 0.5], axes=[0.1] * 3, linear_velocity=[-1.5, 0, 0])
    q, dq_prev, dt = Q_READY.copy(), np.zeros(7), 0.01
    for k in range(60):
        obstacle = ball.with_pose(
            ball.center + ball.linear_velocity * k * dt, ball.rotation, ball.linear_velocity,
            ball.angular_velocity,
        )  # fmt: skip
        dq = controller.step(q, k * dt, [obstacle], dt)
        assert np.all(np.isfinite(dq))
        assert np.all(np.abs(dq) <= panda.dq_max + 1e-9)
        assert np.all(np.abs(dq - dq_prev) <= ddq * dt + 1e-9)
        q, dq_prev = q + dq * dt, dq


def test_prediction_acts_before_the_obstacle_is_near(panda):
    """A ball 0.55 m from the arm closing at 1.5 m/s: ``predictive`` moves the arm now;
    NEO's dampers (0.25 m influence) and the paper's method (0.25 m) do not see it yet."""
    ball = rwoa.Obstacle(center=[1.15, 0.0, 0.45], axes=[0.08] * 3, linear_velocity=[-1.5, 0, 0])
    clearance = panda.clearance(Q_READY, [ball]).minimum
    assert 0.4 < clearance < 0.7
    moved = {}
    for name in ("predictive", "neo", "rwoa"):
        controller = _controller(panda, name)
        q = Q_READY.copy()
        for _ in range(5):  # 50 ms
            q = q + controller.step(q, 0.0, [ball], 0.01) * 0.01
        moved[name] = float(np.abs(q - Q_READY).max())
    assert moved["predictive"] > 5e-3
    assert moved["neo"] < 1e-4 and moved["rwoa"] < 1e-4


def test_tracks_the_ds_without_obstacles(panda):
    target = panda.ee_position(Q_READY) + np.array([0.05, 0.1, -0.05])
    controller = make_controller("predictive", panda, rwoa.LinearDS(target, gain=1.5))
    q = Q_READY.copy()
    for k in range(20):  # the acceleration limits allow the full DS speed after ~0.1 s
        dq = controller.step(q, k * 0.01, [], 0.01)
        q = q + dq * 0.01
    ee_velocity = panda.ee_jacobian(q)[:3] @ dq
    wanted = -1.5 * (panda.ee_position(q) - target)
    assert np.linalg.norm(ee_velocity - wanted) < 0.05 * np.linalg.norm(wanted)


def test_self_and_floor_rows(panda):
    capsules = SelfAndFloor(panda)
    assert capsules.pairs.shape[0] > 0
    parents = list(panda.pinocchio_model.parents)
    for i, j in capsules.pairs.tolist():  # never the same or adjacent joints
        a, b = int(capsules.joints[i]), int(capsules.joints[j])
        assert a != b and parents[a] != b and parents[b] != a
    _, distance, smallest = capsules.rows(Q_READY, 0.05)
    assert smallest > 0.05
    assert distance.shape == (0,)  # the ready pose is clear of itself and the floor
    folded = Q_READY.copy()
    folded[1], folded[3] = 1.6, -0.3  # shoulder forward and down: the arm at the floor
    a, distance, smallest = capsules.rows(folded, 0.05)
    assert smallest == distance.min()
    assert distance.shape[0] > 0 and distance.min() < 0.05
    assert a.shape == (distance.shape[0], 7) and np.all(np.isfinite(a))


def test_strategy_state_resets_with_the_controller(panda):
    controller = _controller(panda, "predictive")
    strategy = controller.strategy
    assert isinstance(strategy, Predictive)
    controller.step(Q_READY, 0.0, [], 0.01)
    assert strategy._dq_prev is not None
    controller.reset()
    assert strategy._dq_prev is None


def test_closed_loop_suite_scenario_that_the_paper_method_fails(panda):
    """Scenario s0000 of seed 100 (a tuning seed): the paper's method collides, the
    predictive method is collision-free and reaches the target (kinematic simulator)."""
    from rwoa.bench.generate import generate_scenario
    from rwoa.bench.suite_config import SuiteConfig
    from rwoa.scenario_run import run_scenario

    scenario = generate_scenario(panda, 100, 0, SuiteConfig()).to_scenario("kinematic")
    results = {
        name: run_scenario(
            scenario, name, "kinematic", robot=panda, progress=False, plots=False
        ).metrics
        for name in ("rwoa", "predictive")
    }
    assert results["rwoa"]["collision"]
    assert not results["predictive"]["collision"]
    assert results["predictive"]["reached"]
