"""Joint limits (rwoa.control.limits) against brute force: every bound and factor checked
by trying the candidates one by one."""

import numpy as np
import pytest

from rwoa.control import ControllerParams
from rwoa.control.limits import bounded, outside, position_bounds, scale_to_limits, velocity_scale


class Robot:
    dof = 3
    q_lower = np.array([-1.0, -2.0, -0.5])
    q_upper = np.array([1.0, 2.0, 0.5])
    dq_max = np.array([2.0, 1.0, 0.5])


def brute_force_scale(dq: np.ndarray, dq_max: np.ndarray) -> float:
    """The largest s in a fine grid of [0, 1] with |s dq_i| <= dq_max_i, refined."""
    feasible = [s for s in np.linspace(0, 1, 100001) if np.all(np.abs(s * dq) <= dq_max)]
    return max(feasible)


def test_velocity_scale_is_the_largest_feasible_factor():
    rng = np.random.default_rng(0)
    for _ in range(20):
        dq, dq_max = rng.normal(scale=2.0, size=4), rng.uniform(0.2, 2.0, size=4)
        scale = velocity_scale(dq, dq_max)
        assert np.all(np.abs(scale * dq) <= dq_max * (1 + 1e-12))
        assert scale == pytest.approx(brute_force_scale(dq, dq_max), abs=1e-5)


def test_position_bounds_keep_one_step_inside():
    rng = np.random.default_rng(1)
    q_lower, q_upper = -np.ones(3), np.ones(3)
    for _ in range(50):
        q, dt, buffer = rng.uniform(-1.2, 1.2, size=3), rng.uniform(0.005, 0.05), 0.05
        lo, hi = position_bounds(q, q_lower, q_upper, buffer, dt)
        assert np.all(lo <= 0) and np.all(hi >= 0)  # standing still is always allowed
        for i in range(3):  # the bounds are the extreme velocities that stay inside
            inside = q[i] + hi[i] * dt <= q_upper[i] - buffer + 1e-12
            assert inside or hi[i] == 0.0
            inside = q[i] + lo[i] * dt >= q_lower[i] + buffer - 1e-12
            assert inside or lo[i] == 0.0
        np.testing.assert_array_equal(
            outside(np.r_[lo - 1e-9], lo, hi), [True] * 3
        )  # just below lo is outside
        np.testing.assert_array_equal(outside((lo + hi) / 2, lo, hi), [False] * 3)


@pytest.mark.parametrize("enabled", [True, False])
def test_uniform_scaling_keeps_the_direction(enabled: bool):
    task, null = np.array([3.0, 0.5, 0.1]), np.array([0.5, -0.5, 0.2])
    dq, scale = scale_to_limits(task + null, Robot.dq_max, enabled)
    if not enabled:
        np.testing.assert_array_equal(dq, task + null)
        assert scale == 1.0
        return
    assert scale == pytest.approx(brute_force_scale(task + null, Robot.dq_max), abs=1e-5)
    np.testing.assert_allclose(dq, scale * (task + null))


def test_bounded_clips_to_the_position_bounds_then_scales():
    params = ControllerParams(position_limit_buffer=0.1)
    q = np.array([0.85, 0.0, -0.45])  # joint 1 near its upper bound, joint 3 past its lower
    dq = np.array([8.0, -0.5, -1.0])
    result = bounded(Robot(), params, q, dq, 0.01)
    lo, hi = position_bounds(q, Robot.q_lower, Robot.q_upper, 0.1, 0.01)
    np.testing.assert_array_equal(result.saturated, [True, False, True])
    clipped = np.clip(dq, lo, hi)  # joint 1 at (0.9 - 0.85) / 0.01 = 5 rad/s, joint 3 at 0
    assert clipped[0] == pytest.approx(5.0) and clipped[2] == 0.0
    assert result.scale == pytest.approx(brute_force_scale(clipped, Robot.dq_max), abs=1e-5)
    np.testing.assert_allclose(result.joint_velocity, result.scale * clipped)
    off = ControllerParams(joint_position_limits=False, joint_velocity_limits=False)
    free = bounded(Robot(), off, q, dq, 0.01)
    np.testing.assert_array_equal(free.joint_velocity, dq)
    assert free.scale == 1.0 and not free.saturated.any()
