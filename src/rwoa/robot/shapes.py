"""The coal shapes of the distance queries, in one place for both evaluation paths (the
brute-force :mod:`rwoa.robot.distance` and the compiled :mod:`rwoa.robot._evaluator`).

**Robot shapes** are the URDF collision geometries of the EE and body portions
(:func:`build_collision_shapes`). Meshes are replaced by their convex hulls (scipy's
Qhull; coal here is built without Qhull), so a distance to a non-convex mesh is measured
to its hull. A cylinder with a sphere of the same radius on each end cap (the Franka
"capsule" pattern) is merged into one ``coal.Capsule``, which is the same set to within
0.1 mm (the URDF writes pi/2 as 1.57); its name joins the Pinocchio names with ``+``.

**Obstacle shapes** are the obstacles' **true** surfaces (``Obstacle.axes``; the safety
margin ``eta`` belongs to the controller) (:func:`obstacle_shape`):

* ``p = 1`` on all axes: an exact ``coal.Ellipsoid``;
* any ``p > 1``: a ``coal.Convex`` built from :func:`rwoa.geometry.superquadric_mesh`,
  inscribed in the surface with a Hausdorff error at most ``mesh_tolerance`` (the
  resolution is raised until the measured error is below it). Distances to such
  obstacles are too large by at most that error, never too small by more than coal's
  tolerance.

**Queries** (:func:`signed_distance`) are configured by :func:`configure_request`, the
same for both paths.
"""

from __future__ import annotations

import functools
import math
import warnings
from dataclasses import dataclass
from typing import NamedTuple

import coal
import numpy as np
import numpy.typing as npt
import pinocchio as pin
from scipy.spatial import ConvexHull

from rwoa.geometry import superquadric_mesh, superquadric_mesh_error

EE = "ee"
BODY = "body"

_MERGE_TOLERANCE = 1e-4  # [m] distance between a sphere centre and a cylinder end cap
_RESOLUTIONS = (8, 12, 16, 24, 32, 48, 64)
_OBSTACLE_SHAPES = 256  # obstacle shapes kept built (a p > 1 mesh takes about 40 ms)


@dataclass(frozen=True)
class CollisionShape:
    """One robot collision shape as the distance queries see it.

    Attributes:
        name: Pinocchio geometry name, or ``"a+b+c"`` for a merged capsule.
        geometry_names: The Pinocchio geometries it stands for.
        link: URDF link (Pinocchio BODY frame) that carries it.
        joint: Index of its parent joint in the (reduced) Pinocchio model.
        parent_frame: Index of its parent frame.
        placement: Pose of the shape in the parent joint's frame.
        geometry: The coal shape (convex).
        portion: ``"ee"`` or ``"body"``.
        center: Bounding-sphere centre in the shape's own frame [m], (3,).
        radius: Bounding-sphere radius [m].
    """

    name: str
    geometry_names: tuple[str, ...]
    link: str
    joint: int
    parent_frame: int
    placement: pin.SE3
    geometry: coal.CollisionGeometry
    portion: str
    center: np.ndarray
    radius: float


def convex_hull(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Convex hull of points (K, 3): its vertices (V, 3) and triangles (F, 3) as vertex
    indices, wound outward (scipy's Qhull)."""
    hull = ConvexHull(points)
    used = np.unique(hull.simplices)
    remap = np.full(points.shape[0], -1, dtype=np.int64)
    remap[used] = np.arange(used.size)
    vertices = np.ascontiguousarray(points[used], dtype=float)
    faces = remap[hull.simplices]
    centre = vertices.mean(axis=0)
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    outward = np.einsum("ij,ij->i", np.cross(b - a, c - a), a - centre) > 0
    faces[~outward] = faces[~outward][:, ::-1]
    return vertices, faces


def convex_from_points(points: np.ndarray) -> coal.Convex:
    """coal.Convex hull of points (K, 3)."""
    vertices, faces = convex_hull(points)
    point_vector = coal.StdVec_Vec3s()
    point_vector.extend(list(vertices))
    triangles = coal.StdVec_Triangle()
    triangles.extend([coal.Triangle(int(i), int(j), int(k)) for i, j, k in faces])
    return coal.Convex(point_vector, triangles)


def _bounding_sphere(geometry: coal.CollisionGeometry) -> tuple[np.ndarray, float]:
    """Centre (3,) in the shape frame and radius [m] of a sphere containing the shape."""
    zero = np.zeros(3)
    if isinstance(geometry, coal.Sphere):
        return zero, float(geometry.radius)
    if isinstance(geometry, coal.Capsule):
        return zero, float(geometry.radius + geometry.halfLength)
    if isinstance(geometry, coal.Cylinder):
        return zero, float(math.hypot(geometry.radius, geometry.halfLength))
    if isinstance(geometry, coal.Box):
        return zero, float(np.linalg.norm(geometry.halfSide))
    if isinstance(geometry, coal.Ellipsoid):
        return zero, float(np.max(geometry.radii))
    if isinstance(geometry, coal.ConvexBase):
        points = np.asarray(geometry.points())
        centre = 0.5 * (points.min(axis=0) + points.max(axis=0))
        return centre, float(np.max(np.linalg.norm(points - centre, axis=1)))
    geometry.computeLocalAABB()
    return np.asarray(geometry.aabb_center, dtype=float), float(geometry.aabb_radius)


def _as_convex(geometry: coal.CollisionGeometry) -> coal.CollisionGeometry | None:
    """The shape itself for coal primitives, its convex hull for a mesh, else None."""
    primitives = (coal.Sphere, coal.Capsule, coal.Cylinder, coal.Box, coal.Ellipsoid, coal.Cone)
    if isinstance(geometry, primitives + (coal.ConvexBase,)):
        return geometry
    if isinstance(geometry, coal.BVHModelBase):
        return convex_from_points(np.asarray(geometry.vertices(), dtype=float))
    return None


def _merge_capsules(
    objects: list[pin.GeometryObject],
) -> list[tuple[list[int], coal.Capsule | None]]:
    """Groups of geometry indices: a cylinder with equal end spheres becomes a Capsule.

    Returns ``[(indices, geometry), ...]`` where ``geometry`` is a ``coal.Capsule`` for a
    merged triple and ``None`` for a shape kept as it is.
    """
    used: set[int] = set()
    merged: list[tuple[list[int], coal.Capsule | None]] = []
    for i, cylinder in enumerate(objects):
        if not isinstance(cylinder.geometry, coal.Cylinder) or i in used:
            continue
        radius = cylinder.geometry.radius
        half = cylinder.geometry.halfLength
        axis = cylinder.placement.rotation[:, 2]
        ends = [cylinder.placement.translation + sign * half * axis for sign in (1.0, -1.0)]
        caps: list[int] = []
        for end in ends:
            for j, sphere in enumerate(objects):
                if (
                    j in used
                    or j in caps
                    or not isinstance(sphere.geometry, coal.Sphere)
                    or sphere.parentJoint != cylinder.parentJoint
                    or sphere.parentFrame != cylinder.parentFrame
                    or abs(sphere.geometry.radius - radius) > 1e-9
                ):
                    continue
                if np.linalg.norm(sphere.placement.translation - end) <= _MERGE_TOLERANCE:
                    caps.append(j)
                    break
        if len(caps) == 2:
            used.update([i, *caps])
            merged.append(([i, *sorted(caps)], coal.Capsule(radius, 2.0 * half)))
    for i in range(len(objects)):
        if i not in used:
            merged.append(([i], None))
    merged.sort(key=lambda item: item[0][0])
    return merged


def build_collision_shapes(
    model: pin.Model,
    geometry_model: pin.GeometryModel,
    portion_of_link: dict[str, str],
    merge_capsules: bool = True,
) -> list[CollisionShape]:
    """Collision shapes of the geometries whose link is in ``portion_of_link``.

    ``portion_of_link`` maps a link name to ``"ee"`` or ``"body"``; other links are left
    out. Meshes become convex hulls; unsupported geometry types are skipped with a warning.
    """
    objects = [
        g
        for g in geometry_model.geometryObjects
        if model.frames[g.parentFrame].name in portion_of_link
    ]
    groups = (
        _merge_capsules(objects) if merge_capsules else [([i], None) for i in range(len(objects))]
    )
    shapes: list[CollisionShape] = []
    for indices, merged in groups:
        first = objects[indices[0]]
        geometry = merged if merged is not None else _as_convex(first.geometry)
        if geometry is None:
            warnings.warn(
                f"collision geometry {first.name!r} of type {type(first.geometry).__name__} "
                "is not supported by the distance queries and is skipped",
                stacklevel=2,
            )
            continue
        link = model.frames[first.parentFrame].name
        geometry.computeLocalAABB()
        centre, radius = _bounding_sphere(geometry)
        names = tuple(objects[i].name for i in indices)
        shapes.append(
            CollisionShape(
                name="+".join(names),
                geometry_names=names,
                link=link,
                joint=int(first.parentJoint),
                parent_frame=int(first.parentFrame),
                placement=pin.SE3(first.placement),
                geometry=geometry,
                portion=portion_of_link[link],
                center=centre,
                radius=radius,
            )
        )
    return shapes


class Hull(NamedTuple):
    """A convex polytope for hill-climbing support queries (compiled GJK)."""

    vertices: np.ndarray  # (V, 3)
    adjacency_start: np.ndarray  # (V + 1,) CSR offsets
    adjacency: np.ndarray  # neighbour vertex indices


def hull_of(points: np.ndarray) -> Hull:
    """Vertices of the convex hull of ``points`` (K, 3) and their edge graph."""
    vertices, faces = convex_hull(points)
    edges = np.concatenate((faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]))
    edges = np.unique(np.sort(edges, axis=1), axis=0)
    edges = np.concatenate((edges, edges[:, ::-1]))
    edges = edges[np.lexsort((edges[:, 1], edges[:, 0]))]
    count = vertices.shape[0]
    start = np.searchsorted(edges[:, 0], np.arange(count + 1)).astype(np.int64)
    return Hull(vertices, start, edges[:, 1].copy())


class ObstacleShape(NamedTuple):
    """The coal shape of one obstacle's true surface (see the module notes)."""

    geometry: coal.CollisionGeometry  # Ellipsoid, or Convex for p > 1 (AABB computed)
    radius: float  # bounding sphere about the obstacle centre [m]
    error: float  # Hausdorff error of the shape against the true surface [m]
    hull: Hull | None  # the Convex's vertices and edge graph (None for an ellipsoid)


def obstacle_shape(
    axes: npt.ArrayLike, powers: npt.ArrayLike, mesh_tolerance: float
) -> ObstacleShape:
    """The coal shape of the superquadric with true semi-axes ``axes`` [m] (3,) and
    powers ``powers`` (3,) (Eq 5), meshed within ``mesh_tolerance`` [m] where p > 1.

    A pure function of its arguments: the last few hundred shapes are kept built (the
    key is the arguments' exact bytes), which saves work and changes no result.
    """
    axes = np.asarray(axes, dtype=float)
    powers = np.asarray(powers, dtype=float)
    return _built_shape(axes.tobytes(), powers.tobytes(), float(mesh_tolerance))


@functools.lru_cache(maxsize=_OBSTACLE_SHAPES)
def _built_shape(axes_bytes: bytes, powers_bytes: bytes, mesh_tolerance: float) -> ObstacleShape:
    axes = np.frombuffer(axes_bytes)
    powers = np.frombuffer(powers_bytes)
    if np.all(powers == 1):
        geometry: coal.CollisionGeometry = coal.Ellipsoid(*axes)
        geometry.computeLocalAABB()
        return ObstacleShape(geometry, float(np.max(axes)), 0.0, None)
    for resolution in _RESOLUTIONS:
        vertices, faces = superquadric_mesh(axes, powers, resolution)
        error = superquadric_mesh_error(axes, powers, vertices, faces)
        if error <= mesh_tolerance:
            break
    convex = convex_from_points(vertices)
    convex.computeLocalAABB()
    hull = hull_of(np.asarray(convex.points(), dtype=float))
    return ObstacleShape(convex, float(np.linalg.norm(axes)), error, hull)


def configure_request(request: coal.DistanceRequest) -> None:
    """Signed distances; GJK stopped on an absolute duality gap of 1e-9: distance error
    about 2e-9 m, witness points and normal within about 5e-4 rad (they converge as the
    square root of the gap; the default relative test is no more accurate and runs smooth
    pairs such as capsule-ellipsoid several times longer in the worst case); no warm
    start from the previous query, so that a result never depends on what came before."""
    request.enable_signed_distance = True
    request.gjk_convergence_criterion = coal.GJKConvergenceCriterion.DualityGap
    request.gjk_convergence_criterion_type = coal.GJKConvergenceCriterionType.Absolute
    request.gjk_tolerance = 1e-9
    # Start GJK along the line between the shapes' bounding boxes (deterministic, ~20 %
    # faster than a fixed direction); shapes must have computeLocalAABB() called.
    request.gjk_initial_guess = coal.GJKInitialGuess.BoundingVolumeGuess
    with warnings.catch_warnings():  # Pinocchio turns the cached guess on; turn it off
        warnings.simplefilter("ignore", DeprecationWarning)
        request.enable_cached_gjk_guess = False


def signed_distance(
    geometry: coal.CollisionGeometry,
    placement: coal.Transform3s,
    obstacle: coal.CollisionGeometry,
    obstacle_placement: coal.Transform3s,
    request: coal.DistanceRequest,
) -> coal.DistanceResult:
    """One coal query between a robot shape and an obstacle shape at world placements
    (``request`` from :func:`configure_request`). In the result, ``min_distance`` [m] is
    signed (< 0: minus the penetration depth, coal's EPA), nearest point 1 is on the
    robot, 2 on the obstacle, and ``normal`` points from the robot to the obstacle."""
    result = coal.DistanceResult()
    coal.distance(geometry, placement, obstacle, obstacle_placement, request, result)
    return result


__all__ = [
    "BODY",
    "EE",
    "CollisionShape",
    "Hull",
    "ObstacleShape",
    "build_collision_shapes",
    "configure_request",
    "convex_from_points",
    "convex_hull",
    "hull_of",
    "obstacle_shape",
    "signed_distance",
]
