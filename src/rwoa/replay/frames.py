"""What a replay shows, sampled from a run directory: one row per frame.

A run directory (``rwoa run --out DIR``, design.md §4) holds ``trajectory.npz`` (one sample
per physics step), ``metrics.json`` and, written by :func:`write_scene_info` when the run
knew its scenario, ``replay_scene.json``: the obstacles' names and margins ``eta`` (Eq 8),
the EE target and the distances ``d_m``, ``d_i`` (Eq 22-24), which the trajectory does not
hold. Without that file the margins, target and distance lines are left out.

:func:`load_frames` samples the trajectory at ``fps`` frames per second of run time and
computes, per frame (F frames, G visual geometries, N obstacles), besides ``t`` and ``q``:

- ``visual_pose (F, G, 4, 4)``: world placement of every ``<visual>`` of the URDF (Pinocchio,
  the full model with the run's locked joints);
- ``obstacle_pose (F, N, 4, 4)``: obstacle centre and orientation;
- ``clearance (F, N)`` [m]: signed distance robot - obstacle (true shapes, no margin), min
  over the EE and body geometries, by :func:`rwoa.sim.recompute_clearances` on the frame
  rows (the check that reproduces ``metrics.json``);
- ``critical_point (F, 3)``, ``critical_obstacle_point (F, 3)``, ``critical_distance (F,)``:
  the paper's ``C_0`` (Eq 20), the body point closest to any obstacle, and the closest point
  of that obstacle (``d_0`` points from it to ``C_0``), recomputed from ``q`` with rwoa's own
  robot model (the controller's geometry; the trajectory does not log the controller's);
  NaN where the body is farther than ``d_i`` (the controller ignores it there) or there are
  no obstacles.
"""

from __future__ import annotations

import json
import math
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from rwoa.errors import InvalidInput
from rwoa.rotations import quat_wxyz_to_matrix
from rwoa.sim.trajectory import Trajectory, load_trajectory

if TYPE_CHECKING:
    from rwoa.robot.model import RobotModel

SCENE_FILE = "replay_scene.json"
DEFAULT_FPS = 50.0


@dataclass(frozen=True)
class VisualGeometry:
    """One ``<visual>`` element of the URDF.

    Attributes:
        name: Pinocchio's name (``{link}_{k}``).
        kind: ``"mesh"``, ``"box"``, ``"sphere"``, ``"cylinder"`` or ``"capsule"`` (another
            shape becomes a 2 cm ``"box"`` marker).
        mesh_path: The mesh file (``kind == "mesh"``), else None.
        scale: (3,) mesh scale; size: box (3,) full lengths [m], sphere (1,) radius,
            cylinder/capsule (2,) radius and length [m].
        color: (4,) RGBA in [0, 1] (the URDF material, grey without one).
    """

    name: str
    kind: str
    mesh_path: str | None
    scale: np.ndarray
    size: np.ndarray
    color: np.ndarray


@dataclass(frozen=True)
class SceneInfo:
    """What the trajectory does not hold (``replay_scene.json``); every field optional.

    Attributes:
        obstacle_names: One name per obstacle.
        obstacle_margins: (N, 3) safety margin ``eta`` per axis (Eq 8, >= 1).
        target_position: (3,) EE target [m].
        critical_distance: ``d_m`` [m] (Eq 22); influence_distance: ``d_i`` [m] (Eq 24).
    """

    obstacle_names: tuple[str, ...] = ()
    obstacle_margins: np.ndarray | None = None
    target_position: np.ndarray | None = None
    critical_distance: float | None = None
    influence_distance: float | None = None


@dataclass(frozen=True)
class RunFrames:
    """One run sampled for a replay (shapes in the module docstring)."""

    name: str
    t: np.ndarray  # (F,) [s]
    q: np.ndarray  # (F, n) joint positions (meta's joint_names)
    visuals: tuple[VisualGeometry, ...]
    visual_pose: np.ndarray  # (F, G, 4, 4)
    obstacle_pose: np.ndarray  # (F, N, 4, 4)
    obstacle_axes: np.ndarray  # (N, 3) [m]
    obstacle_powers: np.ndarray  # (N, 3)
    ee_position: np.ndarray  # (F, 3) [m]
    ee_path: np.ndarray  # (P, 3) [m], the EE at every physics sample (thinned to <= 2000)
    clearance: np.ndarray  # (F, N) [m]
    critical_point: np.ndarray  # (F, 3) [m], NaN where none
    critical_obstacle_point: np.ndarray  # (F, 3) [m], NaN where none
    critical_distance: np.ndarray  # (F,) [m], NaN where none
    scene: SceneInfo
    metrics: dict[str, Any]
    meta: dict[str, Any]


def write_scene_info(
    run_dir: str | Path,
    obstacle_names: Sequence[str],
    obstacle_margins: Sequence[float | Sequence[float]],
    target_position: np.ndarray | None,
    critical_distance: float,
    influence_distance: float,
) -> Path:
    """Write ``run_dir/replay_scene.json`` (see :class:`SceneInfo`); returns its path.

    ``obstacle_margins`` holds one margin per obstacle, a number or three (per axis).
    """
    if len(obstacle_margins) != len(obstacle_names):
        raise InvalidInput("obstacle_margins", list(obstacle_margins), "one per obstacle name")
    margins = [np.broadcast_to(np.asarray(m, dtype=float), (3,)).tolist() for m in obstacle_margins]
    target = None if target_position is None else np.asarray(target_position, float).tolist()
    record = {
        "obstacle_names": list(obstacle_names),
        "obstacle_margins": margins,
        "target_position": target,
        "critical_distance_m": float(critical_distance),
        "influence_distance_m": float(influence_distance),
    }
    path = Path(run_dir) / SCENE_FILE
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(record, indent=2, allow_nan=False) + "\n")
    return path


def read_scene_info(run_dir: str | Path, obstacles: int) -> SceneInfo:
    """``run_dir/replay_scene.json`` as :class:`SceneInfo` (empty when the file is absent)."""
    path = Path(run_dir) / SCENE_FILE
    if not path.is_file():
        return SceneInfo()
    try:
        record = json.loads(path.read_text())
        names = tuple(str(n) for n in record["obstacle_names"])
        margins = np.asarray(record["obstacle_margins"], dtype=float).reshape(-1, 3)
        target = record.get("target_position")
    except (KeyError, TypeError, ValueError) as exc:
        raise InvalidInput(str(path), str(exc), "the replay_scene.json rwoa writes") from None
    if len(names) != obstacles or margins.shape[0] != obstacles:
        raise InvalidInput(str(path), len(names), f"{obstacles} obstacles, as in trajectory.npz")
    return SceneInfo(
        obstacle_names=names,
        obstacle_margins=margins,
        target_position=None if target is None else np.asarray(target, dtype=float),
        critical_distance=record.get("critical_distance_m"),
        influence_distance=record.get("influence_distance_m"),
    )


def _run_files(run_dir: Path) -> tuple[Trajectory, dict[str, Any]]:
    path = run_dir / "trajectory.npz"
    if not path.is_file():
        raise InvalidInput("RUN_DIR", str(run_dir), "a run directory with trajectory.npz")
    metrics_path = run_dir / "metrics.json"
    metrics = json.loads(metrics_path.read_text()) if metrics_path.is_file() else {}
    return load_trajectory(path), metrics


def _frame_indices(t: np.ndarray, fps: float) -> np.ndarray:
    """Indices of the samples nearest to ``0, 1/fps, 2/fps, ...`` up to the last time."""
    if not (math.isfinite(fps) and fps > 0):
        raise InvalidInput("fps", fps, "frames per second > 0")
    wanted = np.arange(0.0, t[-1] + 0.5 / fps, 1.0 / fps)
    indices = np.clip(np.searchsorted(t, wanted), 0, t.size - 1)
    earlier = np.clip(indices - 1, 0, t.size - 1)
    closer = np.abs(t[earlier] - wanted) < np.abs(t[indices] - wanted)
    return np.unique(np.where(closer, earlier, indices))


def _write_joint(model: Any, q: np.ndarray, name: str, value: Any) -> None:
    """Set joint ``name`` in the full configuration ``q`` (continuous joints take an angle)."""
    if not model.existJointName(name):
        raise InvalidInput("meta joint", name, "joints of the run's URDF")
    joint = model.joints[model.getJointId(name)]
    values = np.atleast_1d(np.asarray(value, dtype=float))
    if values.size == joint.nq:
        q[joint.idx_q : joint.idx_q + joint.nq] = values
    elif values.size == 1 and joint.nq == 2:
        q[joint.idx_q : joint.idx_q + 2] = math.cos(values[0]), math.sin(values[0])
    else:
        raise InvalidInput(f"meta joint {name}", values.tolist(), f"{joint.nq} coordinate(s)")


class VisualPoser:
    """World placements of a robot's URDF ``<visual>`` elements for its joint values.

    Args:
        meta: A ``trajectory.npz`` meta record, or anything with its ``urdf_path``,
            ``package_dirs``, ``locked`` and ``joint_names`` entries.
    """

    def __init__(self, meta: dict[str, Any]) -> None:
        import pinocchio as pin

        self._pin = pin
        self.model = pin.buildModelFromUrdf(meta["urdf_path"])
        self.visual = pin.buildGeomFromUrdf(
            self.model,
            meta["urdf_path"],
            pin.GeometryType.VISUAL,
            package_dirs=list(meta["package_dirs"]),
        )
        self._data, self._visual_data = self.model.createData(), pin.GeometryData(self.visual)
        self._q = pin.neutral(self.model)
        for name, value in meta["locked"].items():
            _write_joint(self.model, self._q, name, value)
        self.joint_names = tuple(meta["joint_names"])
        self.geometries = tuple(_visual_geometry(item) for item in self.visual.geometryObjects)

    def poses(self, q: np.ndarray) -> np.ndarray:
        """(G, 4, 4) world placements of the visuals for the joint values ``q`` (n,)."""
        for name, value in zip(self.joint_names, q, strict=True):
            _write_joint(self.model, self._q, name, value)
        pin = self._pin
        pin.forwardKinematics(self.model, self._data, self._q)
        pin.updateGeometryPlacements(self.model, self._data, self.visual, self._visual_data)
        return np.array([placement.homogeneous for placement in self._visual_data.oMg])


def _visual_geometry(item: Any) -> VisualGeometry:
    import coal

    shape = item.geometry
    color = np.asarray(item.meshColor, dtype=float)
    if not np.all(np.isfinite(color)) or color.shape != (4,):
        color = np.array([0.8, 0.8, 0.8, 1.0])
    scale = np.asarray(item.meshScale, dtype=float)
    common = dict(name=item.name, scale=scale, color=color)
    if item.meshPath and Path(item.meshPath).is_file():
        return VisualGeometry(kind="mesh", mesh_path=item.meshPath, size=np.zeros(0), **common)
    if isinstance(shape, coal.Box):
        size = 2.0 * np.asarray(shape.halfSide, dtype=float)
        return VisualGeometry(kind="box", mesh_path=None, size=size, **common)
    if isinstance(shape, coal.Sphere):
        size = np.array([shape.radius])
        return VisualGeometry(kind="sphere", mesh_path=None, size=size, **common)
    if isinstance(shape, coal.Cylinder | coal.Capsule):
        kind = "cylinder" if isinstance(shape, coal.Cylinder) else "capsule"
        size = np.array([shape.radius, 2.0 * shape.halfLength])
        return VisualGeometry(kind=kind, mesh_path=None, size=size, **common)
    # Another shape (a mesh whose file is gone, a plane...): a 2 cm box marks its place, so
    # that the replay of a run never fails on a visual it cannot draw.
    return VisualGeometry(kind="box", mesh_path=None, size=np.full(3, 0.02), **common)


def _obstacle_poses(trajectory: Trajectory, rows: np.ndarray) -> np.ndarray:
    centers = trajectory.obstacle_center[rows]  # (F, N, 3)
    quats = trajectory.obstacle_quat_wxyz[rows]  # (F, N, 4)
    poses = np.tile(np.eye(4), (*centers.shape[:2], 1, 1))
    for k in range(centers.shape[0]):
        for j in range(centers.shape[1]):
            poses[k, j, :3, :3] = quat_wxyz_to_matrix(quats[k, j])
            poses[k, j, :3, 3] = centers[k, j]
    return poses


def _clearances(run_dir: Path, rows: np.ndarray) -> np.ndarray:
    """Per frame and obstacle, min over the robot's geometries (F, N) [m]."""
    from rwoa.sim import recompute_clearances

    with np.load(run_dir / "trajectory.npz", allow_pickle=False) as data:
        arrays = {key: data[key] for key in data.files}
    for key in ("t", "q", "dq_cmd", "ee_position", "obstacle_center", "obstacle_quat_wxyz"):
        arrays[key] = arrays[key][rows]
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "frames.npz"
        np.savez(path, **arrays)
        recomputed = recompute_clearances(path)
    return np.minimum(recomputed.ee, recomputed.body)


def robot_from_meta(meta: dict[str, Any]) -> RobotModel:
    """rwoa's robot model of a run, from its ``meta`` record (URDF, joints, locks, EE)."""
    from rwoa.robot.model import RobotModel

    offset = np.asarray(meta.get("ee_offset", np.eye(4)), dtype=float)
    return RobotModel.from_urdf(
        meta["urdf_path"],
        meta["package_dirs"],
        ee_frame=meta["ee_frame"],
        joints=meta["joint_names"],
        locked=meta["locked"],
        ee_offset=offset[:3, 3].tolist(),
        name=meta.get("robot"),
    )


def _critical_points(
    trajectory: Trajectory, rows: np.ndarray, influence_distance: float | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    from rwoa.obstacles import Obstacle

    frames = rows.size
    points = np.full((frames, 3), np.nan)
    on_obstacle = np.full((frames, 3), np.nan)
    distance = np.full(frames, np.nan)
    if trajectory.obstacle_axes.shape[0] == 0:
        return points, on_obstacle, distance
    robot = robot_from_meta(trajectory.meta)
    reach = math.inf if influence_distance is None else float(influence_distance)
    for k, row in enumerate(rows):
        obstacles = [
            Obstacle(center=c, axes=a, powers=p, orientation=o)
            for c, a, p, o in zip(
                trajectory.obstacle_center[row],
                trajectory.obstacle_axes,
                trajectory.obstacle_powers,
                trajectory.obstacle_quat_wxyz[row],
                strict=True,
            )
        ]
        body = robot.evaluate_exact(trajectory.q[row], obstacles, reach).body
        if body is not None:
            points[k], on_obstacle[k], distance[k] = (
                body.point_on_robot,
                body.point_on_obstacle,
                body.distance,
            )
    return points, on_obstacle, distance


def load_frames(
    run_dir: str | Path, fps: float = DEFAULT_FPS, name: str | None = None
) -> RunFrames:
    """Sample the run in ``run_dir`` for a replay (see the module docstring)."""
    run_dir = Path(run_dir)
    trajectory, metrics = _run_files(run_dir)
    rows = _frame_indices(trajectory.t, fps)
    scene = read_scene_info(run_dir, trajectory.obstacle_axes.shape[0])
    poser = VisualPoser(trajectory.meta)
    visual_pose = np.array([poser.poses(q) for q in trajectory.q[rows]])
    critical = _critical_points(trajectory, rows, scene.influence_distance)
    stride = max(1, trajectory.t.size // 2000)
    count = trajectory.obstacle_axes.shape[0]
    return RunFrames(
        name=name or str(trajectory.meta.get("method") or run_dir.name),
        t=trajectory.t[rows],
        q=trajectory.q[rows],
        visuals=poser.geometries,
        visual_pose=visual_pose,
        obstacle_pose=_obstacle_poses(trajectory, rows),
        obstacle_axes=trajectory.obstacle_axes,
        obstacle_powers=trajectory.obstacle_powers,
        ee_position=trajectory.ee_position[rows],
        ee_path=trajectory.ee_position[::stride],
        clearance=_clearances(run_dir, rows) if count else np.zeros((rows.size, 0)),
        critical_point=critical[0],
        critical_obstacle_point=critical[1],
        critical_distance=critical[2],
        scene=scene,
        metrics=metrics,
        meta=trajectory.meta,
    )


__all__ = [
    "DEFAULT_FPS",
    "RunFrames",
    "SCENE_FILE",
    "SceneInfo",
    "VisualGeometry",
    "VisualPoser",
    "load_frames",
    "read_scene_info",
    "robot_from_meta",
    "write_scene_info",
]
