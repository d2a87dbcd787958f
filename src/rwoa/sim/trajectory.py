"""``trajectory.npz``: save, load, and recompute every clearance with Pinocchio and coal alone.

Arrays (design.md §4), one row per **physics step** (sample 0 = initial state), so that
the minimum clearances of ``metrics.json`` (taken over physics steps) can be recomputed
exactly from the file:

    t (T,)  q (T, n)  dq_cmd (T, n)  ee_position (T, 3)
    obstacle_center (T, N, 3)  obstacle_quat_wxyz (T, N, 4)
    obstacle_axes (N, 3)  obstacle_powers (N, 3)
    meta  (a JSON string)
    floor_clearance (T,)  self_clearance (T,)   (optional; files before them lack them)

``floor_clearance`` and ``self_clearance`` [m] are the simulator's floor and
self-collision clearances (:class:`rwoa.sim.clearance.RobotClearanceProbe`, held between
measurements); they are written when the simulator measured them and read as None
otherwise.

``dq_cmd[k]`` is the command applied from ``t[k]`` to ``t[k + 1]`` (the control rate's
zero-order hold; the last row repeats the last command). ``meta`` holds: ``robot,
urdf_path, package_dirs, ee_frame, ee_offset (4x4), joint_names, locked {name: value},
ee_geometry_names, body_geometry_names`` (Pinocchio names), and ``method, scenario,
simulator, control_rate_hz, physics_rate_hz, obstacle_mesh_resolution, robot_meshes,
sampling``.

:func:`recompute_clearances` is the independent check: it builds the robot from
``meta['urdf_path']`` with Pinocchio, locks ``meta['locked']`` with
``buildReducedModel``, and measures with coal. Obstacles are coal ellipsoids (powers 1)
or the convex hull of ``superquadric_mesh(axes, powers, obstacle_mesh_resolution)``;
robot meshes are their convex hulls, as in MuJoCo.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from rwoa.errors import InvalidInput

if TYPE_CHECKING:
    import coal as coal_types
    import pinocchio as pin_types

    from rwoa.sim.episode import Episode

TRAJECTORY_KEYS = (
    "t",
    "q",
    "dq_cmd",
    "ee_position",
    "obstacle_center",
    "obstacle_quat_wxyz",
    "obstacle_axes",
    "obstacle_powers",
    "meta",
)
OPTIONAL_TRAJECTORY_KEYS = ("floor_clearance", "self_clearance")
"""Arrays added after the first files: absent from older ones (then None)."""


@dataclass(frozen=True)
class Trajectory:
    """The content of a ``trajectory.npz`` (shapes in the module docstring)."""

    t: np.ndarray
    q: np.ndarray
    dq_cmd: np.ndarray
    ee_position: np.ndarray
    obstacle_center: np.ndarray
    obstacle_quat_wxyz: np.ndarray
    obstacle_axes: np.ndarray
    obstacle_powers: np.ndarray
    meta: dict[str, Any]
    floor_clearance: np.ndarray | None = None
    self_clearance: np.ndarray | None = None


def save_trajectory(path: str | Path, episode: Episode) -> Path:
    """Write ``episode`` (an :class:`~rwoa.sim.episode.Episode`) to ``path`` (.npz)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    physics = episode.physics
    optional = {
        key: getattr(physics, key)
        for key in OPTIONAL_TRAJECTORY_KEYS
        if getattr(physics, key, None) is not None
    }
    with path.open("wb") as stream:
        np.savez_compressed(
            stream,
            **optional,
            t=physics.t,
            q=physics.q,
            dq_cmd=physics.dq_cmd,
            ee_position=episode.ee_position,
            obstacle_center=physics.obstacle_center,
            obstacle_quat_wxyz=physics.obstacle_quat_wxyz,
            obstacle_axes=episode.obstacle_axes,
            obstacle_powers=episode.obstacle_powers,
            meta=np.array(json.dumps(episode.meta, allow_nan=False)),
        )
    return path


def load_trajectory(path: str | Path) -> Trajectory:
    """Read a ``trajectory.npz`` written by :func:`save_trajectory`."""
    with np.load(Path(path), allow_pickle=False) as data:
        missing = [key for key in TRAJECTORY_KEYS if key not in data.files]
        if missing:
            raise InvalidInput("trajectory.npz", str(path), f"a file with the arrays {missing}")
        arrays = {key: data[key] for key in TRAJECTORY_KEYS if key != "meta"}
        arrays |= {key: data[key] for key in OPTIONAL_TRAJECTORY_KEYS if key in data.files}
        meta = json.loads(str(data["meta"]))
    return Trajectory(meta=meta, **arrays)


class RecomputedClearances(NamedTuple):
    """Clearances recomputed from a trajectory (T samples, N obstacles), signed [m]."""

    t: np.ndarray  # (T,)
    ee: np.ndarray  # (T, N) min over the EE geometries (inf without any)
    body: np.ndarray  # (T, N) min over the body geometries

    @property
    def min_clearance(self) -> float:
        return float(np.min(np.minimum(self.ee, self.body), initial=np.inf))

    @property
    def min_ee_clearance(self) -> float:
        return float(np.min(self.ee, initial=np.inf))

    @property
    def min_body_clearance(self) -> float:
        return float(np.min(self.body, initial=np.inf))


def _quat_to_matrix(quat: np.ndarray) -> np.ndarray:
    w, x, y, z = quat / np.linalg.norm(quat)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def _coal_convex(coal: ModuleType, vertices: np.ndarray) -> coal_types.Convex:
    points = coal.StdVec_Vec3s()
    points.extend([np.asarray(v, dtype=float) for v in vertices])
    return coal.Convex.convexHull(points, False, "Qt")


def _obstacle_shape(
    coal: ModuleType, axes: np.ndarray, powers: np.ndarray, resolution: int | None
) -> coal_types.ShapeBase:
    if np.all(powers == 1):
        return coal.Ellipsoid(*[float(a) for a in axes])
    from rwoa.geometry import superquadric_mesh

    if resolution is None:
        raise InvalidInput(
            "meta.obstacle_mesh_resolution", None, "a mesh resolution for superquadric obstacles"
        )
    vertices, _ = superquadric_mesh(axes, powers.astype(int), resolution=int(resolution))
    return _coal_convex(coal, vertices)


def _robot_shape(
    coal: ModuleType, geometry: coal_types.CollisionGeometry
) -> coal_types.CollisionGeometry:
    if isinstance(geometry, coal.BVHModelBase):
        geometry.buildConvexHull(True, "Qt")
        return geometry.convex
    return geometry


def _set_joint(
    model: pin_types.Model, q: np.ndarray, joint_id: int, value: float | Sequence[float]
) -> None:
    """Write a joint value: a number, or the joint's own ``nq`` coordinates (a list)."""
    joint = model.joints[joint_id]
    values = np.asarray(value, dtype=float).reshape(-1)
    if values.size == joint.nq:
        q[joint.idx_q : joint.idx_q + joint.nq] = values
    elif values.size == 1 and joint.nq == 2:  # continuous revolute: (cos, sin)
        q[joint.idx_q : joint.idx_q + 2] = np.cos(values[0]), np.sin(values[0])
    else:
        raise InvalidInput("joint", model.names[joint_id], f"{joint.nq} coordinate(s)")


def _reduced_robot(meta: dict[str, Any]):
    import pinocchio as pin

    model = pin.buildModelFromUrdf(meta["urdf_path"])
    collision = pin.buildGeomFromUrdf(
        model,
        meta["urdf_path"],
        pin.GeometryType.COLLISION,
        package_dirs=list(meta["package_dirs"]),
    )  # collision only: loading the visual meshes (.dae) would take most of the time
    locked = meta["locked"]
    q_reference = pin.neutral(model)
    lock_ids = []
    for name, value in locked.items():
        if not model.existJointName(name):
            raise InvalidInput("meta.locked", name, "joints of the URDF")
        joint_id = model.getJointId(name)
        _set_joint(model, q_reference, joint_id, value)
        lock_ids.append(joint_id)
    reduced, geometry_models = pin.buildReducedModel(model, [collision], lock_ids, q_reference)
    return pin, reduced, geometry_models[0]


def recompute_clearances(path: str | Path) -> RecomputedClearances:
    """Recompute every EE and body clearance of a ``trajectory.npz`` with Pinocchio and coal.

    Every sample, every obstacle and every geometry of ``meta``'s EE and body lists is
    measured (a bounding-sphere test skips pairs that cannot be the minimum; it never
    changes the result).
    """
    import coal

    trajectory = load_trajectory(path)
    meta = trajectory.meta
    pin, model, geometry_model = _reduced_robot(meta)
    data = model.createData()
    geometry_data = pin.GeometryData(geometry_model)

    joint_names = list(meta["joint_names"])
    for name in joint_names:
        if not model.existJointName(name):
            raise InvalidInput("meta.joint_names", name, "joints left movable in the URDF")
    joint_ids = [model.getJointId(name) for name in joint_names]

    parts = []
    for names in (meta["ee_geometry_names"], meta["body_geometry_names"]):
        indices = [geometry_model.getGeometryId(name) for name in names]
        if any(i >= geometry_model.ngeoms for i in indices):
            raise InvalidInput("meta geometry names", names, "geometry names Pinocchio gives")
        shapes = [_robot_shape(coal, geometry_model.geometryObjects[i].geometry) for i in indices]
        for shape in shapes:
            shape.computeLocalAABB()
        parts.append((indices, shapes))

    resolution = meta.get("obstacle_mesh_resolution")
    obstacles = [
        _obstacle_shape(coal, axes, powers, resolution)
        for axes, powers in zip(trajectory.obstacle_axes, trajectory.obstacle_powers, strict=True)
    ]
    for shape in obstacles:
        shape.computeLocalAABB()

    request, result = coal.DistanceRequest(), coal.DistanceResult()
    samples, count = trajectory.t.size, len(obstacles)
    clearances = [np.full((samples, count), np.inf), np.full((samples, count), np.inf)]
    obstacle_local_center = np.array([s.aabb_center for s in obstacles]).reshape(-1, 3)
    obstacle_radius = np.array([s.aabb_radius for s in obstacles])  # (N,)
    q = pin.neutral(model)
    for k in range(samples):
        for joint_id, value in zip(joint_ids, trajectory.q[k], strict=True):
            _set_joint(model, q, joint_id, value)
        pin.updateGeometryPlacements(model, data, geometry_model, geometry_data, q)
        rotations = [_quat_to_matrix(quat) for quat in trajectory.obstacle_quat_wxyz[k]]
        obstacle_frames = [
            coal.Transform3s(rotation, center)
            for rotation, center in zip(rotations, trajectory.obstacle_center[k], strict=True)
        ]
        obstacle_center = trajectory.obstacle_center[k] + np.einsum(
            "nij,nj->ni", np.array(rotations).reshape(-1, 3, 3), obstacle_local_center
        )  # (N, 3) centers of the bounding spheres
        for part, (indices, shapes) in enumerate(parts):
            if not indices or not count:
                continue
            frames = [geometry_data.oMg[i] for i in indices]
            centers = np.array([f.act(s.aabb_center) for f, s in zip(frames, shapes, strict=True)])
            radius = np.array([s.aabb_radius for s in shapes])
            gap = np.linalg.norm(centers[:, None, :] - obstacle_center[None, :, :], axis=-1)
            lower = gap - radius[:, None] - obstacle_radius[None, :]  # (G, N) lower bounds
            for j in range(count):
                best = np.inf
                for i in np.argsort(lower[:, j]):
                    if lower[i, j] >= best:
                        break
                    result.clear()
                    distance = coal.distance(
                        shapes[i],
                        coal.Transform3s(frames[i].rotation, frames[i].translation),
                        obstacles[j],
                        obstacle_frames[j],
                        request,
                        result,
                    )
                    best = min(best, distance)
                clearances[part][k, j] = best
    return RecomputedClearances(trajectory.t, clearances[0], clearances[1])


__all__ = [
    "OPTIONAL_TRAJECTORY_KEYS",
    "RecomputedClearances",
    "TRAJECTORY_KEYS",
    "Trajectory",
    "load_trajectory",
    "recompute_clearances",
    "save_trajectory",
]
