"""The nominal path of a drawn scenario (rwoa.bench.nominal_path)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rwoa.bench.nominal_path import ds_path, nominal_path
from rwoa.robot import RobotModel, load_robot


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


def test_ds_path_closed_form():
    path = ds_path(np.array([1.0, 0.0, 0.0]), np.zeros(3), 2.0, np.array([0.0, 0.5]))
    np.testing.assert_allclose(path, [[1.0, 0.0, 0.0], [math.exp(-1.0), 0.0, 0.0]])


def test_nominal_path_tracks_the_straight_line(panda: RobotModel):
    q0 = np.asarray(panda.q_default, dtype=float)
    pose = panda.ee_pose(q0)
    target = pose.position + np.array([0.0, 0.25, -0.1])
    path = nominal_path(panda, q0, target, 1.0, 6.0)
    assert path.converged
    ee = np.array([panda.ee_position(q) for q in path.q])
    np.testing.assert_allclose(ee, path.ee_position, atol=5e-3)  # on the line at all times
    np.testing.assert_allclose(ee[-1], target, atol=2e-3)
    rotations = [panda.ee_pose(q).rotation for q in path.q[::25]]
    for rotation in rotations:  # constant orientation
        np.testing.assert_allclose(rotation, pose.rotation, atol=5e-3)
    # straight: every point is on the segment start-target
    direction = (target - pose.position) / np.linalg.norm(target - pose.position)
    offsets = path.ee_position - pose.position
    np.testing.assert_allclose(offsets - np.outer(offsets @ direction, direction), 0, atol=1e-12)
