"""The coal shapes both distance paths use (rwoa.robot.shapes): capsule merging, convex
hulls with their edge graph, and obstacle shapes (exact ellipsoids, p > 1 meshes within
the tolerance)."""

from __future__ import annotations

import coal
import numpy as np
import pytest

from rwoa.obstacles import Obstacle
from rwoa.robot import load_robot
from rwoa.robot.shapes import hull_of, obstacle_shape


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


def test_cylinders_with_end_spheres_become_capsules(panda):
    separate = load_robot("panda", merge_capsules=False)
    merged = panda._distances.shapes
    assert len(merged) == 12 and len(separate.collision_shapes) == 36
    objects = {g.name: g for g in panda.collision_model.geometryObjects}
    for shape in merged:
        assert isinstance(shape.geometry, coal.Capsule)
        cylinder, *spheres = (objects[name] for name in shape.geometry_names)
        assert isinstance(cylinder.geometry, coal.Cylinder)
        assert all(isinstance(s.geometry, coal.Sphere) for s in spheres) and len(spheres) == 2
        assert shape.geometry.radius == cylinder.geometry.radius
        assert shape.geometry.halfLength == cylinder.geometry.halfLength
    # the same set to within 0.1 mm: the same clearances
    q = panda.q_default
    obstacle = Obstacle(center=panda.ee_position(q) + [0.1, 0.05, -0.1], axes=[0.05, 0.06, 0.07])
    one, other = panda.clearance(q, [obstacle]), separate.clearance(q, [obstacle])
    assert abs(one.ee - other.ee) < 1e-4 and abs(one.body - other.body) < 1e-4


def test_ellipsoids_are_exact_and_superquadrics_meshed_within_the_tolerance():
    axes = np.array([0.08, 0.06, 0.1])
    ellipsoid = obstacle_shape(axes, np.ones(3), 1e-3)
    assert isinstance(ellipsoid.geometry, coal.Ellipsoid) and ellipsoid.hull is None
    np.testing.assert_array_equal(ellipsoid.geometry.radii, axes)
    assert ellipsoid.error == 0.0 and ellipsoid.radius == 0.1
    for tolerance in (3e-4, 1e-3):
        mesh = obstacle_shape(axes, np.full(3, 2.0), tolerance)
        assert isinstance(mesh.geometry, coal.Convex)
        assert 0.0 < mesh.error <= tolerance
        vertices = np.asarray(mesh.geometry.points())
        # inscribed: every vertex on or inside the true surface (Eq 5 <= 1)
        gamma = np.sum((vertices / axes) ** 4, axis=1)
        assert np.all(gamma <= 1.0 + 1e-9)
        np.testing.assert_array_equal(mesh.hull.vertices, vertices)
        assert mesh.radius == pytest.approx(np.linalg.norm(axes))
    coarse = obstacle_shape(axes, np.full(3, 2.0), 1e-3)
    fine = obstacle_shape(axes, np.full(3, 2.0), 3e-4)
    assert coarse.hull.vertices.shape[0] < fine.hull.vertices.shape[0]
    # a pure function of the values: equal shapes are the same (kept) object
    assert obstacle_shape(axes.copy(), [2, 2, 2], 3e-4) is fine


def test_hull_edge_graph_is_symmetric_and_connects_every_vertex():
    rng = np.random.default_rng(3)
    hull = hull_of(rng.normal(size=(80, 3)))
    count = hull.vertices.shape[0]
    neighbours = [
        set(hull.adjacency[hull.adjacency_start[v] : hull.adjacency_start[v + 1]].tolist())
        for v in range(count)
    ]
    assert all(len(n) >= 3 and v not in n for v, n in enumerate(neighbours))
    assert all(v in neighbours[w] for v, n in enumerate(neighbours) for w in n)
