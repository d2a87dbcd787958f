"""Obstacles from points: minimum-volume enclosing ellipsoids (the paper bounds real
objects with ellipsoids, its [24]).

:func:`enclosing_ellipsoid` solves

    minimize  -log det A   subject to  (x_i - c)^T A (x_i - c) <= 1  for every point

by Khachiyan's algorithm with Todd and Yildirim's "drop" steps (weights move toward the
point farthest outside and away from the one deepest inside, so that interior points
lose their weight and the iteration converges fast). The weights ``u`` (K,) stop when

    max_i M_i <= (1 + tolerance) (d + 1),   M_i = q_i^T (Q diag(u) Q^T)^-1 q_i,
    q_i = [x_i; 1], d = 3,

after which the ellipsoid is scaled to contain every point exactly. Its volume is then
at most ``(1 + tolerance)^((d + 1) / 2)`` times the optimum (Khachiyan 1996; the
lifted ellipsoid's volume bound): 1.0002 for the default tolerance 1e-4.

Robustness to outliers (:func:`robust_enclosing_ellipsoid`): a stated ``outlier_fraction``
of the points, those farthest by a trimmed Mahalanobis distance (concentration steps of
the minimum-covariance-determinant estimator: keep the closest ``1 - fraction``,
re-estimate mean and covariance, repeat), are set aside; the ellipsoid of the rest is
fitted; every set-aside point inside that ellipsoid grown by ``readmit_scale`` is taken
back and the fit repeated, so that inliers trimmed only because the fraction was larger
than the true share of outliers are still enclosed.

:func:`obstacle_from_depth_cluster` takes a depth camera's cluster (camera-frame
points and the camera pose) to an :class:`rwoa.Obstacle`.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from rwoa._validate import finite_array, nonnegative_scalar, points, positive_scalar
from rwoa.errors import InvalidInput
from rwoa.obstacles import AXIS_RANGE, Obstacle
from rwoa.rotations import as_rotation_matrix, matrix_to_quat_wxyz

_DIM = 3


class Ellipsoid(NamedTuple):
    """``{x : (x - center)^T shape (x - center) <= 1}``.

    ``center`` (3,) [m]; ``shape`` (3, 3) symmetric positive definite [1/m^2]; ``axes``
    (3,) semi-axes [m], ascending; ``rotation`` (3, 3) proper, its columns the axes'
    directions (world <- ellipsoid); ``iterations`` of the solver; ``inliers`` (K,) bool:
    the points it was fitted to (all of them without outlier rejection).
    """

    center: np.ndarray
    shape: np.ndarray
    axes: np.ndarray
    rotation: np.ndarray
    iterations: int
    inliers: np.ndarray

    @property
    def volume(self) -> float:
        """``4/3 pi a b c`` [m^3]."""
        return float(4.0 / 3.0 * np.pi * np.prod(self.axes))

    def contains(self, x: ArrayLike, tolerance: float = 1e-9) -> np.ndarray:
        """Whether points (..., 3) lie inside (``<= 1 + tolerance``) -> (...) bool."""
        offset = points("x", x) - self.center
        return np.einsum("...i,ij,...j->...", offset, self.shape, offset) <= 1.0 + tolerance


def _point_set(value: ArrayLike, field: str = "points") -> np.ndarray:
    array = points(field, value)
    if array.ndim != 2 or array.shape[0] < _DIM + 1:
        raise InvalidInput(field, value, "an array (K, 3) of at least 4 points")
    scale = np.ptp(array, axis=0).max()
    singular = np.linalg.svd(array - array.mean(axis=0), compute_uv=False)
    if scale == 0.0 or singular[-1] <= 1e-9 * singular[0]:
        raise InvalidInput(field, "points on one plane or line", "points that span 3-D")
    return array


def _khachiyan(x: np.ndarray, tolerance: float, max_iterations: int) -> tuple[np.ndarray, int]:
    """Weights (K,) of the lifted problem, and the iterations used."""
    k = x.shape[0]
    lifted = np.hstack((x, np.ones((k, 1))))  # (K, d + 1)
    u = np.full(k, 1.0 / k)
    d1 = _DIM + 1
    for iteration in range(1, max_iterations + 1):
        scatter = lifted.T @ (lifted * u[:, None])  # (d+1, d+1)
        try:
            inverse = np.linalg.inv(scatter)
        except np.linalg.LinAlgError:  # rank checked, but nearly flat: name the input
            raise InvalidInput("x", "nearly coplanar points", "points that span 3-D") from None
        m = np.einsum("ki,ij,kj->k", lifted, inverse, lifted)  # (K,)
        far = int(np.argmax(m))
        support = np.flatnonzero(u > 0.0)
        near = int(support[np.argmin(m[support])])
        grow, shrink = m[far] / d1 - 1.0, 1.0 - m[near] / d1
        if max(grow, shrink) <= tolerance:
            return u, iteration
        if grow >= shrink:
            step = (m[far] - d1) / (d1 * (m[far] - 1.0))
            u *= 1.0 - step
            u[far] += step
        else:  # drop step: move weight off the deepest interior support point
            step = min((d1 - m[near]) / (d1 * (m[near] - 1.0)), u[near] / (1.0 - u[near]))
            u *= 1.0 + step
            u[near] = max(u[near] - step, 0.0)
    return u, max_iterations


def _from_weights(x: np.ndarray, u: np.ndarray, iterations: int, inliers: np.ndarray) -> Ellipsoid:
    center = u @ x
    offset = x - center
    covariance = offset.T @ (offset * u[:, None])  # (3, 3)
    try:
        shape = np.linalg.inv(covariance) / _DIM
    except np.linalg.LinAlgError:
        raise InvalidInput("x", "nearly coplanar points", "points that span 3-D") from None
    shape = 0.5 * (shape + shape.T)
    # scale so that every point is inside (the stopping rule leaves up to 1 + tolerance)
    reach = np.einsum("ki,ij,kj->k", offset, shape, offset).max()
    shape = shape / reach
    values, vectors = np.linalg.eigh(shape)  # ascending values: descending axes
    if not (np.all(np.isfinite(values)) and values[0] > 0.0):
        raise InvalidInput("x", "nearly coplanar points", "points that span 3-D")
    axes = 1.0 / np.sqrt(values[::-1])
    rotation = vectors[:, ::-1]
    if np.linalg.det(rotation) < 0.0:
        rotation[:, -1] *= -1.0
    return Ellipsoid(center, shape, axes, rotation, iterations, inliers)


def enclosing_ellipsoid(
    x: ArrayLike, tolerance: float = 1e-4, max_iterations: int = 10_000
) -> Ellipsoid:
    """The minimum-volume ellipsoid that contains every point of ``x`` (K, 3) [m],
    ``K >= 4`` points spanning 3-D; its volume within ``(1 + tolerance)^2`` of the
    optimum (module notes)."""
    x = _point_set(x, "x")
    tolerance = positive_scalar("tolerance", tolerance)
    if (
        isinstance(max_iterations, bool)
        or int(max_iterations) != max_iterations
        or max_iterations < 1
    ):
        raise InvalidInput("max_iterations", max_iterations, "an integer >= 1")
    u, iterations = _khachiyan(x, tolerance, int(max_iterations))
    return _from_weights(x, u, iterations, np.ones(len(x), dtype=bool))


def _trimmed(x: np.ndarray, keep: int, steps: int = 20) -> np.ndarray:
    """Indices of the ``keep`` points closest by a Mahalanobis distance re-estimated on
    the kept points (concentration steps from the median)."""
    center = np.median(x, axis=0)
    kept = np.argsort(np.linalg.norm(x - center, axis=1))[:keep]
    for _ in range(steps):
        mean = x[kept].mean(axis=0)
        covariance = np.cov(x[kept].T) + 1e-12 * np.eye(_DIM)
        offset = x - mean
        distance = np.einsum("ki,ij,kj->k", offset, np.linalg.pinv(covariance), offset)
        new = np.sort(np.argsort(distance)[:keep])
        if np.array_equal(new, np.sort(kept)):
            break
        kept = new
    return np.sort(kept)


def robust_enclosing_ellipsoid(
    x: ArrayLike,
    outlier_fraction: float = 0.05,
    readmit_scale: float = 1.1,
    tolerance: float = 1e-4,
) -> Ellipsoid:
    """:func:`enclosing_ellipsoid` of ``x`` (K, 3) without up to ``outlier_fraction`` (in
    [0, 0.5)) of its points, those far from the rest (module notes). Set-aside points
    within ``readmit_scale`` (>= 1) times the fitted ellipsoid are enclosed again.
    ``Ellipsoid.inliers`` says which points were enclosed."""
    x = _point_set(x, "x")
    fraction = nonnegative_scalar("outlier_fraction", outlier_fraction)
    if fraction >= 0.5:
        raise InvalidInput("outlier_fraction", outlier_fraction, "a fraction in [0, 0.5)")
    readmit = positive_scalar("readmit_scale", readmit_scale)
    if readmit < 1.0:
        raise InvalidInput("readmit_scale", readmit_scale, "a scale >= 1")
    keep = max(len(x) - int(np.floor(fraction * len(x))), _DIM + 1)
    inliers = np.zeros(len(x), dtype=bool)
    inliers[_trimmed(x, keep) if keep < len(x) else np.arange(len(x))] = True
    for _ in range(5):
        try:
            fit = enclosing_ellipsoid(x[inliers], tolerance)
        except InvalidInput:  # the kept points lie on a plane: trim nothing
            inliers[:] = True
            fit = enclosing_ellipsoid(x, tolerance)
        offset = x - fit.center
        reach = np.einsum("ki,ij,kj->k", offset, fit.shape, offset)
        grown = inliers | (reach <= readmit**2)
        if np.array_equal(grown, inliers):
            return fit._replace(inliers=inliers)
        inliers = grown
    fit = enclosing_ellipsoid(x[inliers], tolerance)
    return fit._replace(inliers=inliers)


def _transform(value: Any) -> tuple[np.ndarray, np.ndarray]:
    """A homogeneous (4, 4) transform -> rotation (3, 3), translation (3,)."""
    matrix = finite_array("T_world_camera", value, (4, 4))
    if not np.allclose(matrix[3], (0.0, 0.0, 0.0, 1.0)):
        raise InvalidInput(
            "T_world_camera", value, "a homogeneous transform, last row [0, 0, 0, 1]"
        )
    try:
        rotation = as_rotation_matrix(matrix[:3, :3])
    except InvalidInput as exc:
        raise InvalidInput("T_world_camera", value, f"a rotation block ({exc.allowed})") from None
    return rotation, matrix[:3, 3]


def obstacle_from_depth_cluster(
    p_camera: ArrayLike,
    T_world_camera: ArrayLike,
    *,
    outlier_fraction: float = 0.05,
    min_axis_m: float = 0.01,
    **obstacle_options: Any,
) -> Obstacle:
    """An ellipsoidal :class:`rwoa.Obstacle` bounding one depth-camera cluster.

    Args:
        p_camera: The cluster's points (K, 3) [m] in the camera frame.
        T_world_camera: The camera pose (4, 4), world <- camera.
        outlier_fraction: Share of points that may be set aside as outliers
            (:func:`robust_enclosing_ellipsoid`).
        min_axis_m: Smallest semi-axis [m]. A camera sees one side of an object; a
            flat cluster (a wall, a box face) is thickened to this along its thinnest
            direction before the fit.
        obstacle_options: Other :class:`rwoa.Obstacle` fields (margin, reactivity,
            smoothing, linear_velocity, ...).

    The obstacle bounds the *visible* points: the far side of an object is not seen, so
    give a margin (or a tracker's uncertainty) for what lies behind.
    """
    for key in ("center", "axes", "orientation"):
        if key in obstacle_options:
            raise InvalidInput(key, obstacle_options[key], "not given: the fit sets it")
    rotation, translation = _transform(T_world_camera)
    cluster = points("p_camera", p_camera)
    if cluster.ndim != 2 or len(cluster) < 1:
        raise InvalidInput("p_camera", p_camera, "an array (K, 3) of points, K >= 1")
    thickness = positive_scalar("min_axis_m", min_axis_m)
    if thickness < AXIS_RANGE[0]:
        raise InvalidInput("min_axis_m", min_axis_m, f">= {AXIS_RANGE[0]:g} [m]")
    p_world = cluster @ rotation.T + translation
    mean = p_world.mean(axis=0)
    _, _, directions = np.linalg.svd(p_world - mean, full_matrices=True)  # rows: (3, 3)
    # thicken along every direction in which the cluster is thinner than min_axis_m
    for axis in range(3):
        extent = np.abs((p_world - mean) @ directions[axis]).max()
        if extent < thickness:
            shift = (thickness - extent) * directions[axis]
            p_world = np.vstack((p_world, p_world + shift, p_world - shift))
    fit = robust_enclosing_ellipsoid(p_world, outlier_fraction)
    axes = np.clip(np.maximum(fit.axes, thickness), AXIS_RANGE[0], AXIS_RANGE[1])
    return Obstacle(
        center=fit.center,
        axes=axes,
        orientation=matrix_to_quat_wxyz(fit.rotation),
        **obstacle_options,
    )


__all__ = [
    "Ellipsoid",
    "enclosing_ellipsoid",
    "obstacle_from_depth_cluster",
    "robust_enclosing_ellipsoid",
]
