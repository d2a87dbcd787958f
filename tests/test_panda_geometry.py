"""The Panda facts the scenario drawing relies on (rwoa.bench.panda_geometry)."""

from __future__ import annotations

import numpy as np
import pytest

from rwoa.bench.panda_geometry import (
    BASE_CAPSULES,
    BODY_POINTS,
    CHAIN_RADIUS,
    base_gap,
    body_point,
    chain_distance,
    robot_chain,
    segment_distance,
)
from rwoa.obstacles import Obstacle
from rwoa.robot import RobotModel, load_robot
from rwoa.rotations import quat_wxyz_to_matrix


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


def test_robot_chain_bounds_all_geometry(panda: RobotModel):
    """The polyline bound used to skip exact distance checks holds (seeded draws)."""
    rng = np.random.default_rng(11)
    lower, upper = np.asarray(panda.q_lower), np.asarray(panda.q_upper)
    probe_axes = (1e-3, 1e-3, 1e-3)
    for _ in range(300):
        q = np.clip(np.asarray(panda.q_default) + rng.uniform(-1.5, 1.5, 7), lower, upper)
        chain = robot_chain(panda, q)
        points = rng.uniform([-0.9, -0.9, -0.3], [0.9, 0.9, 1.3], size=(3, 3))
        bounds = chain_distance(points, chain) - CHAIN_RADIUS
        for point, bound in zip(points, bounds, strict=True):
            true = panda.clearance(q, [Obstacle(center=point, axes=probe_axes)]).minimum + 1e-3
            assert true >= bound - 1e-9


def test_base_gap_is_a_lower_bound():
    """The support-function bound of the base check never exceeds the exact distance."""
    rng = np.random.default_rng(5)
    for _ in range(200):
        rotation = quat_wxyz_to_matrix(rng.normal(size=4))
        axes = rng.uniform(0.05, 0.25, 3)
        center = rng.uniform([-1, -1, -0.5], [1, 1, 1.2])
        gap = base_gap(center[None, :], rotation, axes)[0]
        # exact: sample the ellipsoid surface densely
        u = rng.normal(size=(4000, 3))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        surface = center + (u * axes) @ rotation.T
        exact = min(
            np.min(segment_distance(surface, start, end)) - radius
            for start, end, radius in BASE_CAPSULES
        )
        assert gap <= exact + 1e-9


def test_base_capsules_contain_links_0_and_1(panda: RobotModel):
    rng = np.random.default_rng(2)
    for _ in range(200):  # a point outside the capsules is outside links 0-1
        point = rng.uniform([-0.4, -0.4, -0.2], [0.4, 0.4, 0.6])
        gap = base_gap(point[None, :], np.eye(3), np.zeros(3))[0]
        if gap <= 0:
            continue
        probe = Obstacle(center=point, axes=(1e-3, 1e-3, 1e-3))
        q = np.clip(rng.uniform(-3, 3, 7), panda.q_lower, panda.q_upper)
        pairs = panda.pair_distances(q, [probe])
        assert min(p.distance for p in pairs if p.link == "panda_link1") > -1e-3


def test_body_points_are_on_their_links(panda: RobotModel):
    q = np.asarray(panda.q_default, dtype=float)
    for name, (frame, offset) in BODY_POINTS.items():
        pose = panda.frame_pose(q, frame)
        expected = pose.position + pose.rotation @ np.asarray(offset)
        np.testing.assert_allclose(body_point(panda, q, name), expected)
    elbow = body_point(panda, q, "elbow")
    np.testing.assert_allclose(elbow, panda.frame_pose(q, "panda_link4").position)
