"""Superquadric meshes: on the surface, closed, convex, inscribed, error bound."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rwoa.errors import InvalidInput
from rwoa.geometry import (
    DEFAULT_RESOLUTION,
    superquadric_mesh,
    superquadric_mesh_error,
    superquadric_support,
)


def gamma(axes, powers, points):
    """Eq 5 in the obstacle frame, no margin."""
    return np.sum(np.abs(points / axes) ** (2 * np.asarray(powers, dtype=float)), axis=-1)


def unit_vectors(count, seed=0):
    u = np.random.default_rng(seed).normal(size=(count, 3))
    return u / np.linalg.norm(u, axis=1, keepdims=True)


def assert_closed_convex(vertices, faces):
    # Every directed edge appears once and its reverse once: a closed, consistently
    # oriented 2-manifold.
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    directed = {tuple(e) for e in edges.tolist()}
    assert len(directed) == len(edges)
    assert all((b, a) in directed for a, b in directed)
    # Euler characteristic of a sphere.
    assert len(vertices) - len(directed) // 2 + len(faces) == 2
    # Outward normals, and every vertex on the inner side of every face plane (convex).
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    normals = np.cross(b - a, c - a)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    assert np.all(np.einsum("ij,ij->i", normals, a) > 0)
    heights = vertices @ normals.T - np.einsum("ij,ij->i", normals, a)
    assert heights.max() < 1e-12


def test_error_bound_for_a_02_m_obstacle_with_p_2():
    axes = np.array([0.2, 0.2, 0.2])
    vertices, faces = superquadric_mesh(axes, 2)
    # Inscribed: the analytic support is never below the mesh support, and the largest
    # gap (the Hausdorff distance for convex bodies) is well under 2 mm.
    directions = unit_vectors(50000)
    gap = superquadric_support(axes, 2, directions) - np.max(directions @ vertices.T, axis=1)
    assert gap.min() > -1e-12
    error = superquadric_mesh_error(axes, 2, vertices, faces)
    assert gap.max() <= error + 1e-12
    assert error <= 2e-3
    assert error <= 0.5e-3  # the documented value at the default resolution


def test_extent_matches_the_analytic_surface():
    axes = np.array([0.2, 0.1, 0.15])
    vertices, _ = superquadric_mesh(axes, 2)
    # The mesh reaches the surface's extreme points along each axis (grid poles).
    np.testing.assert_allclose(vertices.max(axis=0), axes, atol=1e-12)
    np.testing.assert_allclose(vertices.min(axis=0), -axes, atol=1e-12)


@pytest.mark.parametrize(
    ("axes", "powers"),
    [((0.2, 0.2, 0.2), 1), ((0.2, 0.2, 0.2), 2), ((0.1, 0.3, 0.2), (1, 2, 3)), ((1, 1, 1), 4)],
)
def test_vertices_on_surface_and_closed_convex_hull(axes, powers):
    axes = np.array(axes, dtype=float)
    vertices, faces = superquadric_mesh(axes, powers, resolution=12)
    assert faces.dtype.kind == "i" and faces.shape[1] == 3
    np.testing.assert_allclose(gamma(axes, np.broadcast_to(powers, 3), vertices), 1.0, atol=1e-9)
    assert_closed_convex(vertices, faces)


def test_support_function_closed_forms():
    u = unit_vectors(200, seed=1)
    axes = np.array([0.1, 0.2, 0.3])
    # Ellipsoid: h(u) = |diag(a) u|.
    np.testing.assert_allclose(
        superquadric_support(axes, 1, u), np.linalg.norm(axes * u, axis=1), rtol=1e-10
    )
    # Equal powers p: the dual norm, h(u) = (sum |a_i u_i|^q)^(1/q), q = 2p / (2p - 1);
    # the general (bisection) path, taken for unequal powers, tends to it.
    q = 4.0 / 3.0
    expected = np.sum(np.abs(axes * u) ** q, axis=1) ** (1.0 / q)
    np.testing.assert_allclose(superquadric_support(axes, 2, u), expected, rtol=1e-10)
    nearly_equal = (2.0, 2.0, 2.0 + 1e-9)
    np.testing.assert_allclose(superquadric_support(axes, nearly_equal, u), expected, rtol=1e-8)
    # Mixed powers: the maximum of u . x over dense surface samples, from below.
    powers = (1, 2, 3)
    vertices, _ = superquadric_mesh(axes, powers, resolution=48)
    sampled = np.max(u @ vertices.T, axis=1)
    exact = superquadric_support(axes, powers, u)
    assert np.all(exact >= sampled - 1e-12)
    assert np.all(exact - sampled < 2e-4)


def test_error_shrinks_with_resolution_and_scales_with_size():
    errors = []
    for resolution in (8, 16, 32):
        vertices, faces = superquadric_mesh([0.2, 0.2, 0.2], 2, resolution)
        errors.append(superquadric_mesh_error([0.2, 0.2, 0.2], 2, vertices, faces))
    assert errors[0] > 3 * errors[1] > 9 * errors[2]
    vertices, faces = superquadric_mesh([0.4, 0.4, 0.4], 2, 16)
    larger = superquadric_mesh_error([0.4, 0.4, 0.4], 2, vertices, faces)
    np.testing.assert_allclose(larger, 2 * errors[1], rtol=0.05)


@settings(max_examples=15, deadline=None)
@given(
    axes=st.lists(st.floats(0.02, 0.5), min_size=3, max_size=3),
    powers=st.lists(st.integers(1, 4), min_size=3, max_size=3),
)
def test_any_superquadric_gives_an_inscribed_closed_mesh(axes, powers):
    axes = np.array(axes)
    vertices, faces = superquadric_mesh(axes, powers, resolution=6)
    np.testing.assert_allclose(gamma(axes, powers, vertices), 1.0, atol=1e-9)
    assert_closed_convex(vertices, faces)
    directions = unit_vectors(500, seed=2)
    gap = superquadric_support(axes, powers, directions) - np.max(directions @ vertices.T, axis=1)
    assert gap.min() > -1e-9 * axes.max()


def test_default_resolution_and_bad_input():
    vertices, _ = superquadric_mesh([0.1, 0.1, 0.1], 1)
    assert len(vertices) == 6 * DEFAULT_RESOLUTION**2 + 2
    for kwargs in (
        {"axes": [0.1, 0.1], "powers": 1},
        {"axes": [0.1, -0.1, 0.1], "powers": 1},
        {"axes": [0.1, 0.1, 0.1], "powers": 0.5},
        {"axes": [0.1, 0.1, 0.1], "powers": 1, "resolution": 1},
        {"axes": [0.1, np.nan, 0.1], "powers": 1},
    ):
        with pytest.raises(InvalidInput):
            superquadric_mesh(**kwargs)
