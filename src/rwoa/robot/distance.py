"""Signed distances between a robot's collision geometry and superquadric obstacles (coal).

Conventions (every result here):

* ``distance`` [m] is signed: the gap between the two shapes, negative when they
  overlap (then minus the penetration depth, from coal's EPA).
* ``normal`` is a unit vector that points **from the obstacle to the robot**; moving the
  robot shape by ``-distance * normal`` makes the two shapes touch.
* Points are in the world frame, (3,).

Obstacle shapes are the obstacles' **true** surfaces (``Obstacle.axes``; the safety
margin ``eta`` belongs to the controller and is not used here):

* ``p = 1`` on all axes: an exact ``coal.Ellipsoid``;
* any ``p > 1``: a ``coal.Convex`` built from :func:`rwoa.geometry.superquadric_mesh`,
  inscribed in the surface with a Hausdorff error at most ``mesh_tolerance`` (default
  1 mm; the resolution is raised until the measured error is below it). Distances to
  such obstacles are too large by at most that error, never too small by more than
  coal's tolerance.

Robot shapes are the URDF collision geometries. Meshes are replaced by their convex hulls
(scipy's Qhull; coal here is built without Qhull), so a distance to a non-convex mesh is
measured to its hull. A cylinder with a sphere of the same radius on each end cap (the
Franka "capsule" pattern) is merged into one ``coal.Capsule``, which is the same set to
within 0.1 mm (the URDF writes pi/2 as 1.57); its name joins the Pinocchio names with ``+``.

Broad phase: the shapes on one joint and one portion (EE or body) form a group with one
bounding sphere, carried as an operational frame of the Pinocchio model; each obstacle has
a bounding sphere about its centre (its largest semi-axis for an ellipsoid, the norm of
its semi-axes otherwise). A (shape, obstacle) pair is queried exactly only when the gap
between the spheres of its group and of its obstacle is at most the influence distance,
which never drops a pair whose true distance is within it.

Exact queries run in C++: a Pinocchio ``GeometryModel`` holds the robot shapes and a pool
of obstacle "slots" (geometries on the universe joint), with one collision pair per
(shape, slot); a step poses the slots of the obstacles it needs and
calls ``pin.computeDistance`` per pair (the closest point, by branch and bound) or
``pin.computeDistances`` over the activated pairs (every pair). Slots are reused across
steps, keyed on the obstacle shape; the pool and the shape cache start afresh past a
size cap. They save work only: every result is that of a fresh model.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import NamedTuple

import coal
import numpy as np
import pinocchio as pin
from scipy.spatial import ConvexHull
from scipy.spatial.distance import cdist

from rwoa.geometry import superquadric_mesh, superquadric_mesh_error

EE = "ee"
BODY = "body"

_MERGE_TOLERANCE = 1e-4  # [m] distance between a sphere centre and a cylinder end cap
_RESOLUTIONS = (8, 12, 16, 24, 32, 48, 64)
_MAX_SLOTS = 64  # obstacle slots before the pool starts afresh
_MAX_SHAPES = 256  # cached obstacle shapes before the cache starts afresh


class PairDistance(NamedTuple):
    """Signed distance between one robot collision shape and one obstacle."""

    distance: float  # [m], < 0 when penetrating
    point_on_robot: np.ndarray  # (3,) world [m]
    point_on_obstacle: np.ndarray  # (3,) world [m]
    normal: np.ndarray  # (3,) unit, from the obstacle to the robot
    link: str  # URDF link that carries the shape
    geometry: str  # collision shape name (Pinocchio name; merged ones joined by "+")
    obstacle_index: int  # index into the obstacle list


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


def _convex_from_points(points: np.ndarray) -> coal.Convex:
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
        return _convex_from_points(np.asarray(geometry.vertices(), dtype=float))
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


@dataclass
class _ObstacleShape:
    """coal shape of one obstacle shape (axes, powers)."""

    geometry: coal.CollisionGeometry
    radius: float  # bounding sphere about the obstacle centre [m]
    error: float  # Hausdorff error of the shape against the true surface [m]


@dataclass(frozen=True)
class _Group:
    portion: str
    frame: int  # operational frame at the bounding-sphere centre
    radius: float
    shapes: tuple[int, ...]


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


class _Pool:
    """The robot shapes and a pool of obstacle slots in one Pinocchio ``GeometryModel``,
    with a collision pair per (shape, slot), so that exact queries run in C++ on
    placements Pinocchio computes (no pose conversion in Python).

    A slot is a geometry on the universe joint holding one obstacle shape, keyed on
    (shape key, occurrence within a step); adding one rebuilds the ``GeometryData``.
    Pair ``pair_base[slot] + i`` is (robot shape ``i``, slot).
    """

    def __init__(self, shapes: list[CollisionShape]):
        self._robot = pin.GeometryModel()
        for shape in shapes:
            self._robot.addGeometryObject(
                pin.GeometryObject(
                    shape.name, shape.joint, shape.parent_frame, shape.placement, shape.geometry
                )
            )
        self.count = len(shapes)
        self.reset()

    def reset(self) -> None:
        """Drop every obstacle slot."""
        self.geometry_model = self._robot.copy()
        self.slots: dict[tuple[tuple[bytes, bytes], int], int] = {}
        self.pair_base: dict[int, int] = {}  # slot geometry id -> its first pair index
        self._rebuild()

    def _rebuild(self) -> None:
        self.geometry_data = pin.GeometryData(self.geometry_model)
        for request in self.geometry_data.distanceRequests:
            configure_request(request)
        self.geometry_data.deactivateAllCollisionPairs()
        self.placements = self.geometry_data.oMg
        self.results = self.geometry_data.distanceResults

    def add_slot(self, key: tuple[bytes, bytes], occurrence: int, record: _ObstacleShape) -> int:
        slot = self.geometry_model.addGeometryObject(
            pin.GeometryObject(
                f"obstacle_slot_{len(self.slots)}", 0, 0, pin.SE3.Identity(), record.geometry
            )
        )
        self.pair_base[slot] = len(self.geometry_model.collisionPairs)
        for shape in range(self.count):
            self.geometry_model.addCollisionPair(pin.CollisionPair(shape, slot))
        self.slots[(key, occurrence)] = slot
        self._rebuild()
        return slot

    def place(self, slot: int, obstacle) -> None:
        pose = self.placements[slot]  # a reference into the GeometryData
        pose.rotation = obstacle.rotation
        pose.translation = obstacle.center


class _NewSlot(Exception):
    """A slot was added during a query (rare: a new obstacle shape)."""


class DistanceEngine:
    """Distance queries between fixed robot shapes and a changing list of obstacles.

    It owns a Pinocchio ``GeometryModel`` of the shapes plus obstacle slots (placements
    from ``updateGeometryPlacements``) and caches coal obstacle shapes keyed on the exact
    ``(axes, powers)`` values. Caches only save work: results never depend on them.

    Construction adds one operational frame per bounding group to ``model``; build the
    ``pin.Data`` after it.
    """

    def __init__(
        self, model: pin.Model, shapes: list[CollisionShape], mesh_tolerance: float = 1e-3
    ):
        self.model = model
        self.shapes = tuple(shapes)
        self.mesh_tolerance = float(mesh_tolerance)
        self.shape_index = {shape.name: i for i, shape in enumerate(shapes)}
        self._portion_of_shape = tuple(0 if s.portion == BODY else 1 for s in shapes)
        self._pool = _Pool(list(shapes))
        groups = self._make_groups(model, shapes)
        self._group_frames = tuple(group.frame for group in groups)
        self._group_radii = np.array([[group.radius] for group in groups])  # (G, 1)
        self._group_info = tuple(
            (0 if group.portion == BODY else 1, group.shapes) for group in groups
        )
        self._cache: dict[tuple[bytes, bytes], _ObstacleShape] = {}

    # --- construction -----------------------------------------------------------------
    @staticmethod
    def _make_groups(model: pin.Model, shapes: list[CollisionShape]) -> tuple[_Group, ...]:
        members: dict[tuple[int, str], list[int]] = {}
        for i, shape in enumerate(shapes):
            members.setdefault((shape.joint, shape.portion), []).append(i)
        groups = []
        for (joint, portion), indices in sorted(members.items()):
            centres = np.array([shapes[i].placement.act(shapes[i].center) for i in indices])
            radii = np.array([shapes[i].radius for i in indices])
            centre = 0.5 * ((centres - radii[:, None]).min(0) + (centres + radii[:, None]).max(0))
            radius = float(np.max(np.linalg.norm(centres - centre, axis=1) + radii))
            name = f"rwoa_bound_{portion}_{model.names[joint]}"
            parent_frame = model.getFrameId(model.names[joint]) if joint > 0 else 0
            frame = model.addFrame(
                pin.Frame(
                    name, joint, parent_frame, pin.SE3(np.eye(3), centre), pin.FrameType.OP_FRAME
                )
            )
            groups.append(_Group(portion, int(frame), radius, tuple(indices)))
        return tuple(groups)

    def obstacle_shape(self, obstacle) -> _ObstacleShape:
        """The cached coal shape of an obstacle's true surface (see the module notes)."""
        key = (obstacle.axes.tobytes(), obstacle.powers.tobytes())
        return self._cache.get(key) or self._add_shape(key, obstacle)

    def _add_shape(self, key: tuple[bytes, bytes], obstacle) -> _ObstacleShape:
        if len(self._cache) >= _MAX_SHAPES:
            self._cache.clear()
            self._pool.reset()
        axes = np.array(obstacle.axes, dtype=float)
        powers = np.array(obstacle.powers, dtype=float)
        if np.all(powers == 1):
            geometry: coal.CollisionGeometry = coal.Ellipsoid(*axes)
            error = 0.0
        else:
            for resolution in _RESOLUTIONS:
                vertices, faces = superquadric_mesh(axes, powers, resolution)
                error = superquadric_mesh_error(axes, powers, vertices, faces)
                if error <= self.mesh_tolerance:
                    break
            geometry = _convex_from_points(vertices)
        geometry.computeLocalAABB()
        radius = float(np.max(axes)) if np.all(powers == 1) else float(np.linalg.norm(axes))
        record = _ObstacleShape(geometry, radius, error)
        self._cache[key] = record
        return record

    def mesh_error(self, obstacle) -> float:
        """Hausdorff error [m] of the coal shape used for ``obstacle`` (0 for ellipsoids)."""
        return self.obstacle_shape(obstacle).error

    # --- steps shared by the queries --------------------------------------------------
    def update_placements(self, data: pin.Data) -> None:
        """Robot shape placements from ``data`` (which holds the forward kinematics)."""
        pool = self._pool
        pin.updateGeometryPlacements(self.model, data, pool.geometry_model, pool.geometry_data)

    def _keyed(self, obstacles) -> list[tuple[tuple[bytes, bytes], _ObstacleShape]]:
        cache = self._cache
        keys = [(o.axes.tobytes(), o.powers.tobytes()) for o in obstacles]
        return [
            (key, cache.get(key) or self._add_shape(key, o))
            for key, o in zip(keys, obstacles, strict=True)
        ]

    def _bounds(self, data: pin.Data, obstacles, keyed) -> list[float]:
        """Lower bounds [m] on the distance of each group to each obstacle: the gap
        between their bounding spheres, flattened (group-major, G * N)."""
        update = pin.updateFramePlacement
        model = self.model
        centres = np.array([update(model, data, f).translation for f in self._group_frames])
        gaps = cdist(centres, np.array([o.center for o in obstacles]))
        gaps -= self._group_radii
        gaps -= np.array([record.radius for _, record in keyed])
        return gaps.ravel().tolist()

    def _start_step(self, data: pin.Data) -> None:
        if len(self._pool.slots) > _MAX_SLOTS:  # start afresh (one step may exceed the cap)
            self._pool.reset()
            self.update_placements(data)

    def _slot(self, data: pin.Data, keyed_obstacle, used: dict) -> int:
        """Slot for the next obstacle of this shape in this step.

        Raises _NewSlot after adding a slot: the GeometryData was rebuilt, so the poses
        and results computed so far in this step are gone."""
        key, record = keyed_obstacle
        occurrence = used.get(key, 0)
        used[key] = occurrence + 1
        slot = self._pool.slots.get((key, occurrence))
        if slot is None:
            self._pool.add_slot(key, occurrence, record)
            self.update_placements(data)
            raise _NewSlot
        return slot

    # --- queries (update_placements first, for the current configuration) ---------------
    def closest(
        self, data: pin.Data, obstacles, influence_distance: float
    ) -> tuple[PairDistance | None, PairDistance | None]:
        """Closest (body, EE) pairs within ``influence_distance`` [m], None where none is.

        Branch and bound: (group, obstacle) candidates in increasing order of their
        bounding-sphere gap; a candidate is queried (every shape of the group, one exact
        coal query each) only while its gap is below the best distance found so far in
        its portion, so the result is the exact minimum over all pairs.
        """
        if not obstacles or not self.shapes:
            return None, None
        keyed = self._keyed(obstacles)
        candidates = [
            (bound, index)
            for index, bound in enumerate(self._bounds(data, obstacles, keyed))
            if bound <= influence_distance
        ]
        if not candidates:
            return None, None
        candidates.sort()
        self._start_step(data)
        while True:
            try:
                return self._branch_and_bound(
                    data, obstacles, keyed, candidates, influence_distance
                )
            except _NewSlot:  # a new GeometryData was built: start the search again
                continue

    def _branch_and_bound(self, data, obstacles, keyed, candidates, influence_distance):
        count = len(obstacles)
        pool = self._pool
        model, geometry_data, pair_base = pool.geometry_model, pool.geometry_data, pool.pair_base
        placements = pool.placements
        group_info = self._group_info
        compute = pin.computeDistance
        best = [math.inf, math.inf]  # body, EE
        best_pair: list[tuple | None] = [None, None]
        slot_of: dict[int, int] = {}
        used: dict = {}
        for bound, index in candidates:
            group, k = divmod(index, count)
            which, shapes = group_info[group]
            if bound >= best[which]:
                if bound >= best[0] and bound >= best[1]:
                    break
                continue
            slot = slot_of.get(k)
            if slot is None:
                slot = self._slot(data, keyed[k], used)
                obstacle = obstacles[k]
                pose = placements[slot]  # a reference into the GeometryData
                pose.rotation = obstacle.rotation
                pose.translation = obstacle.center
                slot_of[k] = slot
            base = pair_base[slot]
            for shape in shapes:
                result = compute(model, geometry_data, base + shape)
                distance = result.min_distance
                if distance < best[which]:
                    best[which] = distance
                    best_pair[which] = (result, shape, k)
        found = [None, None]
        for which in (0, 1):
            if best[which] <= influence_distance:
                result, shape, k = best_pair[which]
                found[which] = self._result(result, shape, k)
        return found[0], found[1]

    def _result(self, result, shape: int, obstacle: int) -> PairDistance:
        robot_shape = self.shapes[shape]
        return PairDistance(
            result.min_distance,
            result.getNearestPoint1(),
            result.getNearestPoint2(),
            -result.normal,
            robot_shape.link,
            robot_shape.name,
            obstacle,
        )

    def _compute_all(self, data, obstacles, needed) -> dict[int, int]:
        """Pose and activate the slots of the obstacles ``needed`` and compute every pair
        they are in (one C++ call); obstacle index -> slot."""
        keyed = self._keyed(obstacles)
        self._start_step(data)
        while True:
            try:
                used: dict = {}
                slot_of = {k: self._slot(data, keyed[k], used) for k in needed}
                break
            except _NewSlot:
                continue
        pool = self._pool
        geometry_data = pool.geometry_data
        geometry_data.deactivateAllCollisionPairs()
        for k, slot in slot_of.items():
            pool.place(slot, obstacles[k])
            geometry_data.setGeometryCollisionStatus(pool.geometry_model, slot, True)
        pin.computeDistances(pool.geometry_model, geometry_data)
        return slot_of

    def pairs(
        self,
        data: pin.Data,
        obstacles,
        influence_distance: float = math.inf,
        broad_phase: bool = True,
    ) -> list[PairDistance]:
        """Every (shape, obstacle) pair with signed distance <= ``influence_distance``.

        With ``broad_phase=False`` every pair is queried exactly (for checks); the
        returned list is the same. Ordered by obstacle, then shape.
        """
        if not obstacles or not self.shapes:
            return []
        count = len(obstacles)
        if broad_phase:
            keyed = self._keyed(obstacles)
            near: list[set[int]] = [set() for _ in range(count)]  # groups near each obstacle
            for index, bound in enumerate(self._bounds(data, obstacles, keyed)):
                if bound <= influence_distance:
                    near[index % count].add(index // count)
            shapes_of = [
                sorted(s for g in groups for s in self._group_info[g][1]) for groups in near
            ]
        else:
            shapes_of = [list(range(len(self.shapes)))] * count
        needed = [k for k in range(count) if shapes_of[k]]
        slot_of = self._compute_all(data, obstacles, needed)
        found = []
        results = self._pool.results
        for k in needed:
            base = self._pool.pair_base[slot_of[k]]
            for shape in shapes_of[k]:
                result = results[base + shape]
                if result.min_distance <= influence_distance:
                    found.append(self._result(result, shape, k))
        return found

    def minima(self, data: pin.Data, obstacles) -> dict[str, np.ndarray]:
        """Per portion, the minimum signed distance [m] to each obstacle, (N,) (inf where
        the portion has no shapes). Every pair is exact (no broad phase)."""
        count = len(obstacles)
        found = np.full((2, count), math.inf)
        if obstacles and self.shapes:
            slot_of = self._compute_all(data, obstacles, range(count))
            results = self._pool.results
            for k, slot in slot_of.items():
                base = self._pool.pair_base[slot]
                for shape, which in enumerate(self._portion_of_shape):
                    found[which, k] = min(found[which, k], results[base + shape].min_distance)
        return {BODY: found[0], EE: found[1]}


__all__ = [
    "BODY",
    "EE",
    "CollisionShape",
    "DistanceEngine",
    "PairDistance",
    "build_collision_shapes",
    "configure_request",
    "convex_hull",
]
