"""The compiled evaluation of one robot: its tables for :mod:`rwoa.robot._compiled`,
built once from the reduced Pinocchio model and the collision shapes, and the call that
turns one step's obstacles into kernel arrays and the kernel's output into a
:class:`~rwoa.robot.results.KinematicState` (layouts: :mod:`rwoa.robot._kernel_layout`)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import coal
import numpy as np
import pinocchio as pin

from rwoa._layout import ROW_SIZE
from rwoa.errors import InvalidInput
from rwoa.robot import _compiled
from rwoa.robot import _kernel_layout as L
from rwoa.robot.results import CriticalPoint, KinematicState
from rwoa.robot.shapes import (
    BODY,
    CollisionShape,
    Hull,
    configure_request,
    hull_of,
    obstacle_shape,
    signed_distance,
)

if TYPE_CHECKING:
    from rwoa.obstacles import Obstacle

_REVOLUTE = {"JointModelRX": 0, "JointModelRY": 1, "JointModelRZ": 2}
_PRISMATIC = {"JointModelPX": 0, "JointModelPY": 1, "JointModelPZ": 2}
_MAX_MESH_SETS = 64  # joined obstacle-mesh buffers kept before starting afresh
# The states and points below are built with tuple.__new__, which skips the NamedTuple's
# Python-level __new__ (about 0.3 us a tuple; the same tuple). Measured on the Panda scene
# of benchmarks/bench_robot.py (10 obstacles), interleaved A/B runs of 3000 calls: median
# 19.6 against 20.6 us per evaluate (4 %), 77.3 against 82.6 us per evaluate(pairs=True)
# with its 21 near pairs (6 %).
_new_tuple = tuple.__new__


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
    row = np.zeros(L.SHAPE_COLUMNS)
    if isinstance(geometry, coal.Sphere):
        row[L.KIND], row[L.INFLATION] = L.SPHERE, geometry.radius
    elif isinstance(geometry, coal.Capsule):
        row[L.KIND], row[L.INFLATION] = L.CAPSULE, geometry.radius
        row[L.HALF_LENGTH] = geometry.halfLength
    elif isinstance(geometry, coal.Cylinder):
        row[L.KIND], row[L.SIZE], row[L.HALF_LENGTH] = (
            L.CYLINDER,
            geometry.radius,
            geometry.halfLength,
        )
    elif isinstance(geometry, coal.Box):
        row[L.KIND] = L.BOX
        row[L.SIZE : L.SIZE + 3] = geometry.halfSide
    elif isinstance(geometry, coal.Ellipsoid):
        row[L.KIND] = L.ELLIPSOID
        row[L.SIZE : L.SIZE + 3] = geometry.radii
    elif isinstance(geometry, coal.ConvexBase):
        row[L.KIND], row[L.FIRST_VERTEX] = L.CONVEX, first_vertex
    else:
        return None
    return row


def _joint_tables(model: pin.Model) -> tuple[np.ndarray, np.ndarray] | None:
    """``joints`` and ``joint_info`` of a model of 1-DoF revolute or prismatic joints in
    q order, else None."""
    count = model.njoints
    if model.nq != count - 1 or model.nv != count - 1:
        return None
    joints = np.zeros((count, 5, 3))
    joint_info = np.zeros((count, L.ANCESTORS + count), dtype=np.int64)
    for j in range(1, count):
        joint = model.joints[j]
        name = joint.shortname()
        if name in _REVOLUTE:
            joints[j, 4, _REVOLUTE[name]] = 1.0
        elif name in _PRISMATIC:
            joints[j, 4, _PRISMATIC[name]] = 1.0
            joint_info[j, L.PRISMATIC] = 1
        elif name in ("JointModelRevoluteUnaligned", "JointModelPrismaticUnaligned"):
            joints[j, 4] = np.asarray(joint.extract().axis, dtype=float)
            joint_info[j, L.PRISMATIC] = name == "JointModelPrismaticUnaligned"
        else:
            return None
        if joint.idx_q != j - 1 or joint.idx_v != j - 1:
            return None
        joints[j, :3] = model.jointPlacements[j].rotation
        joints[j, 3] = model.jointPlacements[j].translation
        joint_info[j, L.PARENT] = model.parents[j]
        a = j
        while a > 0:
            joint_info[j, L.ANCESTORS + a] = 1
            a = model.parents[a]
    return joints, joint_info


def _group_tables(shapes: Sequence[CollisionShape]) -> tuple[np.ndarray, np.ndarray]:
    """``groups`` and ``members``: the shapes on one joint and one portion share a
    bounding sphere (the broad phase's first level)."""
    by_group: dict[tuple[int, str], list[int]] = {}
    for i, shape in enumerate(shapes):
        by_group.setdefault((shape.joint, shape.portion), []).append(i)
    width = 1 + max((len(indices) for indices in by_group.values()), default=0)
    groups = np.zeros((len(by_group), L.GROUP_COLUMNS))
    members = np.zeros((len(by_group), width), np.int64)
    for g, ((joint, portion), indices) in enumerate(sorted(by_group.items())):
        centres = np.array([shapes[i].placement.act(shapes[i].center) for i in indices])
        radii = np.array([shapes[i].radius for i in indices])
        centre = 0.5 * ((centres - radii[:, None]).min(0) + (centres + radii[:, None]).max(0))
        groups[g, L.GROUP_JOINT] = joint
        groups[g, L.GROUP_CENTER : L.GROUP_CENTER + 3] = centre
        groups[g, L.GROUP_RADIUS] = float(np.max(np.linalg.norm(centres - centre, axis=1) + radii))
        groups[g, L.GROUP_PORTION] = L.BODY_PORTION if portion == BODY else L.EE_PORTION
        members[g, 0] = len(indices)
        members[g, 1 : 1 + len(indices)] = indices
    return groups, members


class CompiledEvaluator:
    """The compiled evaluation of one robot; ``None`` from :meth:`build` when the model
    has a joint or shape type the kernel does not handle (the caller keeps the
    brute-force Pinocchio + coal path)."""

    def __init__(
        self, dof: int, tables: tuple, shapes: Sequence[CollisionShape], mesh_tolerance: float
    ):
        self.dof = dof
        self.tables = tables
        self.shapes = tuple(shapes)
        self.mesh_tolerance = float(mesh_tolerance)
        self._request = coal.DistanceRequest()
        configure_request(self._request)
        self._mesh_sets: dict[tuple, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self._names = tuple((s.link, s.name) for s in shapes)
        R, C = L.RECORD_ROWS, L.OUT_POINT_JACOBIAN
        # where each portion's critical point lies in the output (row, column), or slice
        self._records = tuple(
            (
                (record + L.SCALARS, L.SHAPE),
                (record + L.ROBOT_POINT, slice(0, 3)),
                (record + L.OBSTACLE_POINT, slice(0, 3)),
                (record + L.NORMAL, slice(0, 3)),
                (record + L.SCALARS, L.DISTANCE),
                (record + L.SCALARS, L.OBSTACLE),
                slice(C + 3 * portion, C + 3 * portion + 3),
            )
            for portion, record in enumerate((L.OUT_RECORDS, L.OUT_RECORDS + R))
        )

    @classmethod
    def build(
        cls,
        model: pin.Model,
        ee_frame: int,
        shapes: Sequence[CollisionShape],
        mesh_tolerance: float,
    ) -> CompiledEvaluator | None:
        """Tables of ``model`` (reduced, with the EE frame ``ee_frame`` added) and its
        collision ``shapes``; None where the kernel does not handle them."""
        joint_tables = _joint_tables(model)
        if joint_tables is None:
            return None
        frame = model.frames[ee_frame]
        ee = np.vstack((frame.placement.rotation, frame.placement.translation))
        rows, hulls, first = [], [], 0
        for shape in shapes:
            row = _shape_row(shape.geometry, first)
            if row is None:
                return None
            if isinstance(shape.geometry, coal.ConvexBase):
                hulls.append(hull_of(np.asarray(shape.geometry.points(), dtype=float)))
                first += hulls[-1].vertices.shape[0]
            row[L.SHAPE_JOINT] = shape.joint
            placement = np.vstack((shape.placement.rotation, shape.placement.translation))
            row[L.SHAPE_PLACEMENT : L.SHAPE_PLACEMENT + 12] = placement.ravel()
            row[L.SPHERE_CENTER : L.SPHERE_CENTER + 3] = shape.center
            row[L.SPHERE_RADIUS] = shape.radius
            rows.append(row)
        vertices, graph, _ = _join(hulls)
        tables = (
            *joint_tables, ee, int(frame.parentJoint),
            np.array(rows).reshape(-1, L.SHAPE_COLUMNS), *_group_tables(shapes), vertices, graph,
        )  # fmt: skip
        return cls(model.nq, tables, shapes, mesh_tolerance)

    # --- obstacles ----------------------------------------------------------------------
    def _meshes(
        self, obstacles: Sequence[Obstacle], keys: tuple
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """First vertex of each obstacle's mesh (-1 for an ellipsoid), the vertices and
        their graph; the joined buffers are kept for the obstacles' shapes (``keys``,
        their exact bytes: it saves work and changes no result)."""
        cached = self._mesh_sets.get(keys)
        if cached is None:
            if len(self._mesh_sets) >= _MAX_MESH_SETS:
                self._mesh_sets.clear()
            meshed = [k for k, o in enumerate(obstacles) if np.any(o.powers != 1)]
            first = np.full(len(obstacles), -1, dtype=np.int64)
            if meshed:
                hulls = [self._obstacle(obstacles[k]).hull for k in meshed]
                vertices, graph, firsts = _join([h for h in hulls if h is not None])
                first[meshed] = firsts
                cached = (first, vertices, graph)
            else:
                cached = (first, _NO_MESH[1], _NO_MESH[2])
            self._mesh_sets[keys] = cached
        return cached

    def _obstacle(self, obstacle: Obstacle):  # -> ObstacleShape
        return obstacle_shape(obstacle.axes, obstacle.powers, self.mesh_tolerance)

    def _inputs(self, obstacles: Sequence[Obstacle], rows: np.ndarray | None) -> tuple:
        """The per-step kernel arguments for snapshots ``obstacles`` (and their packed
        ``rows``, if the caller has them)."""
        if not obstacles:
            return (_NO_ROWS, *_NO_MESH)
        try:  # list comprehensions and one C call: several µs under np.array
            keys = tuple([o.shape_key for o in obstacles])
            if rows is None:
                joined = b"".join([o.kernel_row for o in obstacles])  # type: ignore[misc]
                rows = np.frombuffer(joined).reshape(len(keys), ROW_SIZE)
        except (AttributeError, TypeError, ValueError):
            raise InvalidInput("obstacles", obstacles, "a sequence of rwoa.Obstacle") from None
        return (rows, *self._meshes(obstacles, keys))

    # --- the evaluation -----------------------------------------------------------------
    def evaluate(
        self,
        q: np.ndarray,
        obstacles: Sequence[Obstacle],
        influence: float,
        pairs: bool,
        rows: np.ndarray | None,
    ) -> KinematicState | None:
        """The state at ``q`` (float64 (n,)), with every near pair if ``pairs``; None
        where q or an obstacle is not finite (the caller's checked path reports it)."""
        if pairs:
            out, near = self._answered(_compiled.evaluate_pairs, q, obstacles, influence, rows)
        else:
            out = self._answered(_compiled.evaluate, q, obstacles, influence, rows)
        if out.item(L.OUT_STATUS, 0) != L.FOUND:
            return None
        state = self._state(out)
        return state._replace(pairs=self._pairs(near)) if pairs else state

    def _answered(
        self,
        kernel: Callable,
        q: np.ndarray,
        obstacles: Sequence[Obstacle],
        influence: float,
        rows: np.ndarray | None,
    ):  # -> the kernel's result
        """``kernel``'s result, called again with coal's answer while it names a pair
        in deep contact."""
        inputs = self._inputs(obstacles, rows)
        exact = _NO_EXACT
        while True:
            result = kernel(q, *self.tables, *inputs, influence, exact)
            out = result[0] if type(result) is tuple else result
            if out.item(L.OUT_STATUS, 0) != L.NEEDS_EXACT:
                return result
            exact = self._exact_pair(out, obstacles, exact)

    def _exact_pair(
        self, out: np.ndarray, obstacles: Sequence[Obstacle], exact: np.ndarray
    ) -> np.ndarray:
        """``exact`` with the pair the kernel asked for answered by coal (signed
        distance with EPA, as the brute-force path queries it)."""
        shape, k = int(out.item(L.OUT_STATUS, 1)), int(out.item(L.OUT_STATUS, 2))
        pose = out[L.OUT_POSE : L.OUT_POSE + 4, :3]
        obstacle = obstacles[k]
        result = signed_distance(
            self.shapes[shape].geometry,
            coal.Transform3s(np.ascontiguousarray(pose[:3]), pose[3].copy()),
            self._obstacle(obstacle).geometry,
            coal.Transform3s(obstacle.rotation, obstacle.center),
            self._request,
        )
        row = np.empty((1, L.EXACT_COLUMNS))
        row[0, L.EXACT_SHAPE], row[0, L.EXACT_OBSTACLE] = shape, k
        row[0, L.EXACT_DISTANCE] = result.min_distance
        row[0, L.EXACT_ROBOT_POINT : L.EXACT_ROBOT_POINT + 3] = result.getNearestPoint1()
        row[0, L.EXACT_OBSTACLE_POINT : L.EXACT_OBSTACLE_POINT + 3] = result.getNearestPoint2()
        row[0, L.EXACT_NORMAL : L.EXACT_NORMAL + 3] = -result.normal  # obstacle -> robot
        return np.concatenate((exact, row))

    def _state(self, out: np.ndarray) -> KinematicState:
        """The state in the kernel's output (its fields are views into it; every call
        returns a new output, so a state never changes after it is returned)."""
        found: list[CriticalPoint | None] = [None, None]
        for portion, (shape, robot, obstacle, normal, distance, index, jacobian) in enumerate(
            self._records
        ):
            shape_index = int(out.item(shape))
            if shape_index >= 0:
                link, name = self._names[shape_index]
                found[portion] = _new_tuple(
                    CriticalPoint,
                    (
                        out.item(distance),
                        out[robot],
                        out[obstacle],
                        out[normal],
                        link,
                        name,
                        int(out.item(index)),
                        out[jacobian],
                    ),
                )
        return _new_tuple(
            KinematicState,
            (
                out[L.OUT_EE_POSITION, :3],
                # a C-contiguous copy, as every other array here (compiled consumers then
                # see one memory layout)
                out[L.OUT_EE_ROTATION : L.OUT_EE_ROTATION + 3, :3].copy(),
                out[L.OUT_EE_JACOBIAN : L.OUT_EE_JACOBIAN + 6],
                found[L.BODY_PORTION],
                found[L.EE_PORTION],
                None,
            ),
        )

    def _pairs(self, near: np.ndarray) -> tuple[CriticalPoint, ...]:
        """The pairs of ``evaluate_pairs`` (views into its rows)."""
        scalars, n = 3 * L.SCALARS, self.dof
        robot, obstacle, normal = 3 * L.ROBOT_POINT, 3 * L.OBSTACLE_POINT, 3 * L.NORMAL
        found = []
        for row in near:
            link, name = self._names[int(row[scalars + L.SHAPE])]
            found.append(
                _new_tuple(
                    CriticalPoint,
                    (
                        float(row[scalars + L.DISTANCE]),
                        row[robot : robot + 3],
                        row[obstacle : obstacle + 3],
                        row[normal : normal + 3],
                        link,
                        name,
                        int(row[scalars + L.OBSTACLE]),
                        row[L.PAIR_COLUMNS :].reshape(3, n),
                    ),
                )
            )
        return tuple(found)


_NO_ROWS = np.zeros((0, ROW_SIZE))
_NO_ROWS.flags.writeable = False  # like the rows of obstacle_rows (one specialization)
_NO_EXACT = np.zeros((0, L.EXACT_COLUMNS))
_NO_MESH = (np.zeros(0, dtype=np.int64), np.zeros((0, 3)), np.ones(1, dtype=np.int64))
