"""The compiled GJK (rwoa.robot._gjk) against coal, per robot shape kind and obstacle
kind; the overlap report; hill-climbing supports on convex hulls."""

from __future__ import annotations

import coal
import numpy as np
import pytest

from rwoa.geometry import superquadric_mesh
from rwoa.robot import _kernel_layout as L
from rwoa.robot._gjk import _climb, gjk
from rwoa.robot.shapes import convex_from_points, hull_of
from rwoa.rotations import as_rotation_matrix

DISTANCE_TOLERANCE = 1e-6  # [m] both GJKs stop on a 1e-9 m duality gap
POINT_TOLERANCE = 2e-4  # [m] witness points converge as the square root of the gap


def random_rotation(rng):
    return as_rotation_matrix(rng.normal(size=4))


# --- GJK against coal, per shape kind ---------------------------------------------------
def robot_shape(kind, rng):
    """A (row, coal geometry, vertices, graph) of the given kind with random sizes."""
    row = np.zeros(L.SHAPE_COLUMNS)
    row[L.KIND] = kind
    vertices, graph = np.zeros((0, 3)), np.ones(1, np.int64)
    radius, half = rng.uniform(0.03, 0.1), rng.uniform(0.02, 0.15)
    sizes = rng.uniform(0.03, 0.12, 3)
    if kind == L.SPHERE:
        row[L.INFLATION] = radius
        geometry = coal.Sphere(radius)
    elif kind == L.CAPSULE:
        row[L.INFLATION], row[L.HALF_LENGTH] = radius, half
        geometry = coal.Capsule(radius, 2 * half)
    elif kind == L.CYLINDER:
        row[L.SIZE], row[L.HALF_LENGTH] = radius, half
        geometry = coal.Cylinder(radius, 2 * half)
    elif kind == L.BOX:
        row[L.SIZE : L.SIZE + 3] = sizes
        geometry = coal.Box(*(2 * sizes))
    elif kind == L.ELLIPSOID:
        row[L.SIZE : L.SIZE + 3] = sizes
        geometry = coal.Ellipsoid(*sizes)
    else:
        points = rng.normal(size=(60, 3)) * sizes
        hull = hull_of(points)
        vertices, graph = hull.vertices, _graph(hull)
        geometry = _coal_convex(points)
    return row, geometry, vertices, graph


def _graph(hull):
    count = hull.vertices.shape[0]
    return np.concatenate((hull.adjacency_start + count + 1, hull.adjacency)).astype(np.int64)


def _coal_convex(points):
    return convex_from_points(points)


def coal_distance(geometry_a, pose_a, geometry_b, pose_b):
    request = coal.DistanceRequest()
    request.enable_signed_distance = True
    request.gjk_tolerance = 1e-10
    result = coal.DistanceResult()
    coal.distance(
        geometry_a,
        coal.Transform3s(*pose_a),
        geometry_b,
        coal.Transform3s(*pose_b),
        request,
        result,
    )
    return result.min_distance, result.getNearestPoint1(), result.getNearestPoint2()


@pytest.mark.parametrize("kind", [L.SPHERE, L.CAPSULE, L.CYLINDER, L.BOX, L.ELLIPSOID, L.CONVEX])
@pytest.mark.parametrize("obstacle_kind", [L.ELLIPSOID, L.CONVEX])
def test_gjk_matches_coal_for_separated_shapes(kind, obstacle_kind):
    rng = np.random.default_rng(100 * kind + obstacle_kind)
    checked = 0
    for _ in range(40):
        row_a, geometry_a, vertices_a, graph_a = robot_shape(kind, rng)
        row_b, geometry_b, vertices_b, graph_b = robot_shape(obstacle_kind, rng)
        pose_a = (random_rotation(rng), rng.uniform(-0.3, 0.3, 3))
        pose_b = (random_rotation(rng), rng.uniform(-0.3, 0.3, 3))
        expected, on_a, on_b = coal_distance(geometry_a, pose_a, geometry_b, pose_b)
        if expected <= 1e-3:
            continue  # overlapping: coal's EPA answers those (tested below)
        points, simplex = np.empty(6), np.empty((4, 10))
        core, converged, _, _ = gjk(
            row_a, pose_a[0], pose_a[1], vertices_a, graph_a, 0,
            row_b, pose_b[0], pose_b[1], vertices_b, graph_b, 0, points, simplex,
        )  # fmt: skip
        assert converged
        distance = core - row_a[L.INFLATION]
        assert abs(distance - expected) < DISTANCE_TOLERANCE
        normal = (points[:3] - points[3:]) / core
        np.testing.assert_allclose(
            points[:3] - row_a[L.INFLATION] * normal, on_a, atol=POINT_TOLERANCE
        )
        np.testing.assert_allclose(points[3:], on_b, atol=POINT_TOLERANCE)
        checked += 1
    assert checked >= 15


def test_gjk_reports_overlapping_cores():
    rng = np.random.default_rng(3)
    row_a, _, vertices, graph = robot_shape(L.CAPSULE, rng)
    row_b, _, _, _ = robot_shape(L.ELLIPSOID, rng)
    points, simplex = np.empty(6), np.empty((4, 10))
    core, converged, _, _ = gjk(
        row_a, np.eye(3), np.zeros(3), vertices, graph, 0,
        row_b, random_rotation(rng), np.array([0.0, 0.01, 0.0]), vertices, graph, 0,
        points, simplex,
    )  # fmt: skip
    assert converged and core == 0.0


def test_hill_climbing_finds_the_support_vertex():
    rng = np.random.default_rng(4)
    vertices, faces = superquadric_mesh(np.array([0.1, 0.05, 0.2]), np.array([2, 2, 2]), 24)
    hull = hull_of(vertices)
    graph = _graph(hull)
    for _ in range(200):
        direction = rng.normal(size=3)
        start = int(rng.integers(hull.vertices.shape[0]))
        best = _climb(hull.vertices, graph, 0, start, *direction)
        assert hull.vertices[best] @ direction == pytest.approx((hull.vertices @ direction).max())
