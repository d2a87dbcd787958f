"""Offline IK along a path of EE positions (rwoa.robot.ik)."""

from __future__ import annotations

import numpy as np
import pytest

from rwoa.robot import RobotModel, load_robot
from rwoa.robot.ik import track_positions


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


def test_tracks_a_line_at_constant_orientation(panda: RobotModel):
    q0 = np.asarray(panda.q_default, dtype=float)
    pose = panda.ee_pose(q0)
    positions = pose.position + np.linspace(0.0, 1.0, 51)[:, None] * np.array([0.0, 0.1, -0.05])
    tracked = track_positions(panda, q0, positions, pose.rotation, dt=0.04)
    assert tracked.q.shape == (51, 7) and not tracked.hit_limit
    np.testing.assert_array_equal(tracked.q[0], q0)
    ee = np.array([panda.ee_position(q) for q in tracked.q])
    np.testing.assert_allclose(ee, positions, atol=1e-3)
    for q in tracked.q[::10]:
        np.testing.assert_allclose(panda.ee_pose(q).rotation, pose.rotation, atol=1e-3)


def test_one_step_is_the_damped_least_squares_step(panda: RobotModel):
    q0 = np.asarray(panda.q_default, dtype=float)
    pose = panda.ee_pose(q0)
    target = pose.position + np.array([0.002, 0.0, 0.0])
    dt, damping = 0.04, 0.02
    tracked = track_positions(panda, q0, np.stack([pose.position, target]), pose.rotation, dt)
    jacobian = panda.evaluate(q0, (), 0.0).ee_jacobian  # (6, n)
    twist = np.concatenate([target - pose.position, np.zeros(3)]) / dt
    # by hand: J^T (J J^T + lambda^2 I)^-1 twist, below the velocity limits here
    dq = jacobian.T @ np.linalg.solve(jacobian @ jacobian.T + damping**2 * np.eye(6), twist)
    assert np.all(np.abs(dq) < np.asarray(panda.dq_max))
    np.testing.assert_allclose(tracked.q[1], q0 + dq * dt, atol=1e-12)


def test_a_path_past_a_joint_limit_hits_it_and_stays_inside(panda: RobotModel):
    q0 = np.asarray(panda.q_default, dtype=float).copy()
    q0[0] = float(panda.q_upper[0]) - 0.05  # joint 1 near its upper limit
    pose = panda.ee_pose(q0)
    # along the direction joint 1 moves the EE (linear part of its Jacobian column)
    direction = panda.evaluate(q0, (), 0.0).ee_jacobian[:3, 0]
    direction /= np.linalg.norm(direction)
    path = pose.position + np.linspace(0.0, 0.3, 40)[:, None] * direction
    tracked = track_positions(panda, q0, path, pose.rotation, dt=0.04)
    assert tracked.hit_limit
    assert np.all(tracked.q >= np.asarray(panda.q_lower))
    assert np.all(tracked.q <= np.asarray(panda.q_upper))
    assert np.isclose(tracked.q[:, 0].max(), panda.q_upper[0])
