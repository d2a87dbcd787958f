"""Tests of rwoa.tracking.ellipsoid: enclosing ellipsoids against known optima, outlier
trimming and depth clusters."""

from __future__ import annotations

import numpy as np
import pytest

from rwoa import InvalidInput
from rwoa.rotations import exp_so3
from rwoa.tracking.ellipsoid import (
    enclosing_ellipsoid,
    obstacle_from_depth_cluster,
    robust_enclosing_ellipsoid,
)

AXES = np.array([0.1, 0.2, 0.3])
ROTATION = exp_so3([0.3, -0.5, 0.8])
CENTER = np.array([0.5, -0.2, 1.0])


def _surface(count: int, seed: int = 1) -> np.ndarray:
    directions = np.random.default_rng(seed).normal(size=(count, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    return (directions * AXES) @ ROTATION.T + CENTER


def test_points_on_a_known_ellipsoid_recover_it() -> None:
    """Its surface points' minimum enclosing ellipsoid is the ellipsoid itself: axes and
    centre within 0.1 %, volume within 1 % below to 0.02 % above (the tolerance)."""
    fit = enclosing_ellipsoid(_surface(2000))
    np.testing.assert_allclose(fit.axes, AXES, rtol=1e-3)
    np.testing.assert_allclose(fit.center, CENTER, atol=1e-3)
    np.testing.assert_allclose(np.abs(fit.rotation.T @ ROTATION), np.eye(3), atol=1e-2)
    ratio = fit.volume / (4.0 / 3.0 * np.pi * np.prod(AXES))
    assert 0.99 <= ratio <= 1.0002
    assert np.all(fit.contains(_surface(2000)))


def test_cube_corners_give_the_circumscribed_sphere() -> None:
    """The optimum for the corners of [-1, 1]^3 (plus interior points) is the sphere of
    radius sqrt(3); the interior points end with no weight (drop steps)."""
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    inside = np.random.default_rng(0).uniform(-0.9, 0.9, (200, 3))
    fit = enclosing_ellipsoid(np.vstack((corners, inside)))
    np.testing.assert_allclose(fit.axes, np.sqrt(3.0), rtol=2e-4)
    np.testing.assert_allclose(fit.center, 0.0, atol=1e-4)


def test_every_point_is_contained() -> None:
    x = np.random.default_rng(4).uniform(-1.0, 1.0, (300, 3)) * [0.5, 0.1, 2.0]
    fit = enclosing_ellipsoid(x, tolerance=1e-2)  # loose: still contains every point
    assert np.all(fit.contains(x))


def test_outliers_are_set_aside_and_inliers_kept() -> None:
    inliers = _surface(1000)
    far = CENTER + np.random.default_rng(2).normal(size=(30, 3)) * 2.0
    far = far[np.linalg.norm(far - CENTER, axis=1) > 1.0]
    fit = robust_enclosing_ellipsoid(np.vstack((inliers, far)), outlier_fraction=0.05)
    assert np.all(fit.contains(inliers))
    assert np.all(fit.inliers[: len(inliers)]) and not np.any(fit.inliers[len(inliers) :])
    np.testing.assert_allclose(fit.axes, AXES, rtol=1e-2)


def test_a_fraction_larger_than_the_outliers_keeps_every_inlier() -> None:
    inliers = _surface(500)
    fit = robust_enclosing_ellipsoid(inliers, outlier_fraction=0.2)
    assert np.all(fit.inliers) and np.all(fit.contains(inliers))


def test_depth_cluster_to_obstacle() -> None:
    """A camera 1 m in front of a sphere (radius 0.1 m) sees its front cap; the obstacle
    contains every visible point, in world coordinates."""
    rng = np.random.default_rng(5)
    directions = rng.normal(size=(800, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    cap = 0.1 * directions[directions[:, 2] < -0.2] + [0.0, 0.0, 1.0]  # camera frame, z ahead
    T_world_camera = np.eye(4)
    T_world_camera[:3, :3] = exp_so3([0.0, np.pi / 2, 0.0])
    T_world_camera[:3, 3] = [0.2, 0.3, 0.5]
    obstacle = obstacle_from_depth_cluster(cap, T_world_camera, outlier_fraction=0.0, margin=1.1)
    p_world = cap @ T_world_camera[:3, :3].T + T_world_camera[:3, 3]
    assert np.all(obstacle.gamma(p_world, with_margin=False) <= 1.0 + 1e-6)
    assert obstacle.axes.max() < 0.12 and np.all(obstacle.margin == 1.1)  # about the cap's size


def test_flat_cluster_is_thickened() -> None:
    patch = np.column_stack((np.random.default_rng(6).uniform(-0.2, 0.2, (100, 2)), np.ones(100)))
    obstacle = obstacle_from_depth_cluster(patch, np.eye(4), min_axis_m=0.02)
    assert obstacle.axes.min() >= 0.02 - 1e-12
    assert np.all(obstacle.gamma(patch, with_margin=False) <= 1.0 + 1e-6)


@pytest.mark.parametrize(
    ("call", "field"),
    [
        (lambda: enclosing_ellipsoid(np.zeros((3, 3))), "x"),
        (lambda: enclosing_ellipsoid(np.column_stack((np.eye(5)[:, :2], np.zeros(5)))), "x"),
        (lambda: enclosing_ellipsoid([["a", 1, 2]] * 5), "x"),
        (lambda: enclosing_ellipsoid(_surface(10), tolerance=-1.0), "tolerance"),
        (
            lambda: robust_enclosing_ellipsoid(_surface(10), outlier_fraction=0.5),
            "outlier_fraction",
        ),
        (lambda: obstacle_from_depth_cluster(_surface(10), np.zeros((4, 4))), "T_world_camera"),
        (lambda: obstacle_from_depth_cluster(_surface(10), np.eye(4), axes=1), "axes"),
    ],
)
def test_bad_input_names_the_field(call, field: str) -> None:
    with pytest.raises(InvalidInput) as error:
        call()
    assert error.value.field == field
