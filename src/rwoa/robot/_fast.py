"""Tables of a robot for the compiled evaluation (:mod:`rwoa.robot._compiled`), built
once from the reduced Pinocchio model and the distance engine's shapes, and the call
that turns one step's obstacles into kernel arrays."""

from __future__ import annotations

from typing import NamedTuple

import coal
import numpy as np
import pinocchio as pin

from rwoa._layout import ROW_SIZE
from rwoa.errors import InvalidInput
from rwoa.robot import _compiled as K
from rwoa.robot.distance import DistanceEngine, configure_request, convex_hull

_REVOLUTE = {"JointModelRX": 0, "JointModelRY": 1, "JointModelRZ": 2}
_PRISMATIC = {"JointModelPX": 0, "JointModelPY": 1, "JointModelPZ": 2}
_MAX_MESH_SETS = 64  # cached obstacle-mesh buffers before the cache starts afresh


class Hull(NamedTuple):
    """A convex polytope for hill-climbing support queries."""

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


def _join(hulls: list[Hull]) -> tuple[np.ndarray, np.ndarray, list[int]]:
    """One vertex buffer for several hulls: vertices, the graph (``graph[v]:graph[v+1]``
    are the positions in ``graph`` of vertex v's neighbours, global indices) and each
    hull's first vertex."""
    firsts, offset = [], 0
    for hull in hulls:
        firsts.append(offset)
        offset += hull.vertices.shape[0]
    vertices = np.concatenate([np.zeros((0, 3))] + [h.vertices for h in hulls])
    starts = [np.zeros(0, np.int64)]
    neighbours = [np.zeros(0, np.int64)]
    edges = 0
    for hull, first in zip(hulls, firsts, strict=True):
        starts.append(hull.adjacency_start[:-1] + edges)
        neighbours.append(hull.adjacency + first)
        edges += hull.adjacency.shape[0]
    offsets = np.concatenate(starts + [np.array([edges], np.int64)]) + (offset + 1)
    graph = np.concatenate([offsets] + neighbours).astype(np.int64)
    return np.ascontiguousarray(vertices, dtype=float), graph, firsts


def _shape_row(geometry: coal.CollisionGeometry, first_vertex: int) -> np.ndarray | None:
    row = np.zeros(K.SHAPE_COLUMNS)
    if isinstance(geometry, coal.Sphere):
        row[K.KIND], row[K.INFLATION] = K.SPHERE, geometry.radius
    elif isinstance(geometry, coal.Capsule):
        row[K.KIND], row[K.INFLATION] = K.CAPSULE, geometry.radius
        row[K.HALF_LENGTH] = geometry.halfLength
    elif isinstance(geometry, coal.Cylinder):
        row[K.KIND], row[K.SIZE], row[K.HALF_LENGTH] = (
            K.CYLINDER,
            geometry.radius,
            geometry.halfLength,
        )
    elif isinstance(geometry, coal.Box):
        row[K.KIND] = K.BOX
        row[K.SIZE : K.SIZE + 3] = geometry.halfSide
    elif isinstance(geometry, coal.Ellipsoid):
        row[K.KIND] = K.ELLIPSOID
        row[K.SIZE : K.SIZE + 3] = geometry.radii
    elif isinstance(geometry, coal.ConvexBase):
        row[K.KIND], row[K.FIRST_VERTEX] = K.CONVEX, first_vertex
    else:
        return None
    return row


class FastEvaluator:
    """The compiled evaluation of one robot; ``None`` from :meth:`build` when the model
    has a joint or shape type the kernel does not handle (the caller keeps the
    Pinocchio + coal path)."""

    def __init__(self, dof: int, tables: tuple, engine: DistanceEngine):
        self.dof = dof
        self.tables = tables
        self.engine = engine
        self._request = coal.DistanceRequest()
        configure_request(self._request)
        self._mesh_sets: dict[tuple, tuple] = {}
        self._hulls: dict[tuple[bytes, bytes], Hull] = {}

    @classmethod
    def build(cls, model: pin.Model, ee_frame: int, engine: DistanceEngine) -> FastEvaluator | None:
        count = model.njoints
        if model.nq != count - 1 or model.nv != count - 1:
            return None
        joints = np.zeros((count, 5, 3))
        joint_info = np.zeros((count, K.ANCESTORS + count), dtype=np.int64)
        for j in range(1, count):
            joint = model.joints[j]
            name = joint.shortname()
            if name in _REVOLUTE:
                joints[j, 4, _REVOLUTE[name]] = 1.0
            elif name in _PRISMATIC:
                joints[j, 4, _PRISMATIC[name]] = 1.0
                joint_info[j, K.PRISMATIC] = 1
            elif name in ("JointModelRevoluteUnaligned", "JointModelPrismaticUnaligned"):
                joints[j, 4] = np.asarray(joint.extract().axis, dtype=float)
                joint_info[j, K.PRISMATIC] = name == "JointModelPrismaticUnaligned"
            else:
                return None
            if joint.idx_q != j - 1 or joint.idx_v != j - 1:
                return None
            joints[j, :3] = model.jointPlacements[j].rotation
            joints[j, 3] = model.jointPlacements[j].translation
            joint_info[j, K.PARENT] = model.parents[j]
            a = j
            while a > 0:
                joint_info[j, K.ANCESTORS + a] = 1
                a = model.parents[a]

        frame = model.frames[ee_frame]
        ee = np.vstack((frame.placement.rotation, frame.placement.translation))
        rows, hulls, first = [], [], 0
        for shape in engine.shapes:
            row = _shape_row(shape.geometry, first)
            if row is None:
                return None
            if isinstance(shape.geometry, coal.ConvexBase):
                hulls.append(hull_of(np.asarray(shape.geometry.points(), dtype=float)))
                first += hulls[-1].vertices.shape[0]
            row[K.SHAPE_JOINT] = shape.joint
            placement = np.vstack((shape.placement.rotation, shape.placement.translation))
            row[K.SHAPE_PLACEMENT : K.SHAPE_PLACEMENT + 12] = placement.ravel()
            row[K.SPHERE_CENTER : K.SPHERE_CENTER + 3] = shape.center
            row[K.SPHERE_RADIUS] = shape.radius
            rows.append(row)
        vertices, graph, _ = _join(hulls)
        infos = engine._group_info
        groups = np.zeros((len(infos), 6))
        members = np.zeros((len(infos), 1 + max((len(m) for _, m in infos), default=0)), np.int64)
        for g, (frame_id, (which, indices)) in enumerate(
            zip(engine._group_frames, infos, strict=True)
        ):
            group_frame = model.frames[frame_id]
            groups[g, K.GROUP_JOINT] = group_frame.parentJoint
            groups[g, K.GROUP_CENTER : K.GROUP_CENTER + 3] = group_frame.placement.translation
            groups[g, K.GROUP_RADIUS] = float(engine._group_radii[g, 0])
            groups[g, K.GROUP_PORTION] = which
            members[g, 0] = len(indices)
            members[g, 1 : 1 + len(indices)] = indices
        tables = (
            joints, joint_info, ee, int(frame.parentJoint),
            np.array(rows).reshape(-1, K.SHAPE_COLUMNS), groups, members, vertices, graph,
        )  # fmt: skip
        return cls(model.nq, tables, engine)

    # --- obstacles ----------------------------------------------------------------------
    def _hull(self, obstacle) -> Hull:
        key = obstacle.shape_key
        hull = self._hulls.get(key)
        if hull is None:
            if len(self._hulls) >= _MAX_MESH_SETS:
                self._hulls.clear()
            geometry = self.engine.obstacle_shape(obstacle).geometry
            hull = self._hulls[key] = hull_of(np.asarray(geometry.points(), dtype=float))
        return hull

    def _meshes(self, obstacles, keys: tuple) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """First vertex of each obstacle's mesh (-1 for an ellipsoid), the vertices and
        their graph, cached on the obstacles' shapes (``keys``)."""
        cached = self._mesh_sets.get(keys)
        if cached is None:
            if len(self._mesh_sets) >= _MAX_MESH_SETS:
                self._mesh_sets.clear()
            meshed = [k for k, o in enumerate(obstacles) if np.any(o.powers != 1)]
            first = np.full(len(obstacles), -1, dtype=np.int64)
            if meshed:
                vertices, graph, firsts = _join([self._hull(obstacles[k]) for k in meshed])
                first[meshed] = firsts
                cached = (first, vertices, graph)
            else:
                cached = (first, _NO_MESH[1], _NO_MESH[2])
            cached = self._mesh_sets[keys] = cached
        return cached

    def _inputs(self, obstacles, rows: np.ndarray | None) -> tuple:
        """The per-step kernel arguments for snapshots ``obstacles`` (and their packed
        ``rows``, if the caller has them)."""
        if not obstacles:
            return (_NO_ROWS, *_NO_MESH)
        try:  # list comprehensions and one C call: several µs under np.array
            keys = tuple([o.shape_key for o in obstacles])
            if rows is None:
                joined = b"".join([o.kernel_row for o in obstacles])
                rows = np.frombuffer(joined).reshape(len(keys), ROW_SIZE)
        except (AttributeError, TypeError, ValueError):
            raise InvalidInput("obstacles", obstacles, "a sequence of rwoa.Obstacle") from None
        return (rows, *self._meshes(obstacles, keys))

    def __call__(
        self, q: np.ndarray, obstacles, influence: float, rows: np.ndarray | None = None
    ) -> np.ndarray:
        """The kernel's output (``rwoa.robot._compiled.evaluate``) for snapshots
        ``obstacles``; its status is FOUND or NOT_FINITE (pairs in deep contact are
        answered by coal, see :meth:`_exact_pair`)."""
        return self._answered(K.evaluate, q, obstacles, influence, rows)

    def pairs(
        self, q: np.ndarray, obstacles, influence: float, rows: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """``rwoa.robot._compiled.evaluate_pairs``: the output and every near pair."""
        return self._answered(K.evaluate_pairs, q, obstacles, influence, rows)

    def _answered(self, kernel, q, obstacles, influence: float, rows):
        """``kernel``'s result, called again with coal's answer while it names a pair
        in deep contact."""
        inputs = self._inputs(obstacles, rows)
        exact = _NO_EXACT
        while True:
            result = kernel(q, *self.tables, *inputs, influence, exact)
            out = result[0] if type(result) is tuple else result
            if out.item(K.OUT_STATUS, 0) != K.NEEDS_EXACT:
                return result
            exact = self._exact_pair(out, obstacles, exact)

    def _exact_pair(self, out: np.ndarray, obstacles, exact: np.ndarray) -> np.ndarray:
        """``exact`` with the pair the kernel asked for answered by coal (signed
        distance with EPA, configured as the exact path's queries)."""
        shape, k = int(out.item(K.OUT_STATUS, 1)), int(out.item(K.OUT_STATUS, 2))
        pose = out[K.OUT_POSE : K.OUT_POSE + 4, :3]
        obstacle = obstacles[k]
        result = coal.DistanceResult()
        coal.distance(
            self.engine.shapes[shape].geometry,
            coal.Transform3s(np.ascontiguousarray(pose[:3]), pose[3].copy()),
            self.engine.obstacle_shape(obstacle).geometry,
            coal.Transform3s(obstacle.rotation, obstacle.center),
            self._request,
            result,
        )
        row = np.empty((1, K.EXACT_COLUMNS))
        row[0, K.EXACT_SHAPE], row[0, K.EXACT_OBSTACLE] = shape, k
        row[0, K.EXACT_DISTANCE] = result.min_distance
        row[0, K.EXACT_ROBOT_POINT : K.EXACT_ROBOT_POINT + 3] = result.getNearestPoint1()
        row[0, K.EXACT_OBSTACLE_POINT : K.EXACT_OBSTACLE_POINT + 3] = result.getNearestPoint2()
        row[0, K.EXACT_NORMAL : K.EXACT_NORMAL + 3] = -result.normal  # obstacle -> robot
        return np.concatenate((exact, row))


_NO_ROWS = np.zeros((0, ROW_SIZE))
_NO_ROWS.flags.writeable = False  # like the rows of obstacle_rows (one specialization)
_NO_EXACT = np.zeros((0, K.EXACT_COLUMNS))
_NO_MESH = (np.zeros(0, dtype=np.int64), np.zeros((0, 3)), np.ones(1, dtype=np.int64))
