"""The replay as MeshCat scene commands: the static objects and the per-frame transforms.

MeshCat's viewer (three.js) takes commands ``set_object``, ``set_transform``,
``set_property`` on slash paths. The objects are built here with ``meshcat.geometry`` and
packed with ``umsgpack`` as the viewer reads them; the page (:mod:`rwoa.replay.html`) and
the live viewer (:mod:`rwoa.replay.live`) send the same commands.

Paths (one robot and one set of obstacles, the runs' own objects under ``/runs/<i>``):

- ``/robot/<visual name>``: the URDF's visual meshes (or primitives);
- ``/obstacles/<k>``: obstacle ``k``'s pose; ``/obstacles/<k>/shape`` its true shape,
  ``/obstacles/<k>/margin`` the shape scaled by its margin ``eta`` (Eq 8);
- ``/ee``: the EE point; ``/target``: the EE target;
- ``/critical/point``, ``/critical/obstacle_point``, ``/critical/direction``: ``C_0``, the
  obstacle's closest point and the segment from it to ``C_0`` (the direction ``n_0``);
- ``/runs/<i>/ee_path``: run ``i``'s EE path.

A per-frame transform is a 4x4 matrix in MeshCat's column-major order. The critical
segment is a unit segment along x mapped onto the obstacle point -> ``C_0``; absent
critical points get an all-zero scale, which hides the object.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from rwoa.replay.frames import RunFrames

if TYPE_CHECKING:
    from rwoa.replay.frames import VisualGeometry

ROBOT_COLOR = 0xD8D8D8
OBSTACLE_COLOR = 0xE0502F
MARGIN_COLOR = 0xF0B030
PATH_COLOR = 0x1060E0
TARGET_COLOR = 0x10A040
CRITICAL_COLOR = 0xC000C0
POINT_RADIUS_M = 0.012


def _rgb(color: np.ndarray) -> int:
    r, g, b = (int(round(255 * float(np.clip(c, 0.0, 1.0)))) for c in color[:3])
    return (r << 16) | (g << 8) | b


def _visual_geometry(visual: VisualGeometry) -> Any:
    import meshcat.geometry as mg

    if visual.kind == "mesh":
        assert visual.mesh_path is not None
        suffix = visual.mesh_path.rsplit(".", 1)[-1].lower()
        readers = {"dae": mg.DaeMeshGeometry, "stl": mg.StlMeshGeometry, "obj": mg.ObjMeshGeometry}
        if suffix not in readers:
            return mg.Box([0.01, 0.01, 0.01])  # a format the viewer cannot read: a marker
        return readers[suffix].from_file(visual.mesh_path)
    if visual.kind == "box":
        return mg.Box(visual.size.tolist())
    if visual.kind == "sphere":
        return mg.Sphere(float(visual.size[0]))
    return _z_cylinder(float(visual.size[0]), float(visual.size[1]))


def _z_cylinder(radius: float, length: float) -> Any:
    """A cylinder along z (URDF's axis; MeshCat's own cylinders lie along y)."""
    import meshcat.geometry as mg

    angle = np.linspace(0.0, 2.0 * np.pi, 25)[:-1]
    ring = np.stack([radius * np.cos(angle), radius * np.sin(angle)], axis=1)  # (24, 2)
    bottom = np.column_stack([ring, np.full(24, -length / 2)])
    top = np.column_stack([ring, np.full(24, length / 2)])
    vertices = np.vstack([bottom, top, [[0, 0, -length / 2], [0, 0, length / 2]]])
    faces = []
    for i in range(24):
        j = (i + 1) % 24
        faces += [[i, j, 24 + j], [i, 24 + j, 24 + i], [48, j, i], [49, 24 + i, 24 + j]]
    return mg.TriangularMeshGeometry(vertices, np.array(faces))


def _obstacle_geometry(axes: np.ndarray, powers: np.ndarray) -> Any:
    import meshcat.geometry as mg

    if np.all(powers == 1):
        return mg.Ellipsoid(np.asarray(axes, dtype=float).tolist())
    from rwoa.geometry import superquadric_mesh

    vertices, faces = superquadric_mesh(axes, powers, resolution=16)
    return mg.TriangularMeshGeometry(np.asarray(vertices), np.asarray(faces))


def pack_command(command: Any) -> bytes:
    """A MeshCat command as the viewer's ``handle_command_bytearray`` reads it (msgpack)."""
    import umsgpack

    return bytes(umsgpack.packb(command.lower()))


def meshcat_path(path: str) -> Any:
    """``"a/b"`` as a MeshCat path (from the scene root, not under ``/meshcat``)."""
    from meshcat.path import Path

    return Path(tuple(path.strip("/").split("/")))


def _set_object(path: str, geometry: Any, material: Any) -> Any:
    from meshcat.commands import SetObject

    return SetObject(geometry, material, meshcat_path(path))


def _lambert(color: int, opacity: float = 1.0) -> Any:
    import meshcat.geometry as mg

    return mg.MeshLambertMaterial(color=color, opacity=opacity)


def static_commands(runs: list[RunFrames]) -> list[Any]:
    """The MeshCat commands that create every object of the module docstring."""
    import meshcat.geometry as mg

    first = runs[0]
    commands = []
    for visual in first.visuals:
        material = _lambert(_rgb(visual.color) if visual.kind != "mesh" else ROBOT_COLOR)
        commands.append(_set_object(f"robot/{visual.name}", _visual_geometry(visual), material))
    margins = first.scene.obstacle_margins
    for k, (axes, powers) in enumerate(
        zip(first.obstacle_axes, first.obstacle_powers, strict=True)
    ):
        shape = _obstacle_geometry(axes, powers)
        commands.append(_set_object(f"obstacles/{k}/shape", shape, _lambert(OBSTACLE_COLOR, 0.75)))
        if margins is not None:
            scaled = _obstacle_geometry(axes * margins[k], powers)
            material = mg.MeshBasicMaterial(color=MARGIN_COLOR, opacity=0.18, depthWrite=False)
            commands.append(_set_object(f"obstacles/{k}/margin", scaled, material))
    commands.append(_set_object("ee", mg.Sphere(POINT_RADIUS_M), _lambert(PATH_COLOR)))
    if first.scene.target_position is not None:
        commands.append(_set_object("target", mg.Sphere(0.02), _lambert(TARGET_COLOR, 0.8)))
    commands.append(
        _set_object("critical/point", mg.Sphere(POINT_RADIUS_M), _lambert(CRITICAL_COLOR))
    )
    commands.append(
        _set_object("critical/obstacle_point", mg.Sphere(0.008), _lambert(CRITICAL_COLOR))
    )
    segment = mg.PointsGeometry(np.array([[0, 1], [0, 0], [0, 0]], dtype=np.float32))
    line = mg.Line(segment, mg.LineBasicMaterial(color=CRITICAL_COLOR, linewidth=3))
    commands.append(_set_object_raw("critical/direction", line))
    if first.scene.target_position is not None:
        commands.append(set_transform("target", _translation(first.scene.target_position[None])[0]))
    for i, run in enumerate(runs):
        path = mg.PointsGeometry(np.ascontiguousarray(run.ee_path.T, dtype=np.float32))
        line = mg.Line(path, mg.LineBasicMaterial(color=PATH_COLOR, linewidth=2))
        commands.append(_set_object_raw(f"runs/{i}/ee_path", line))
    return commands


def _set_object_raw(path: str, item: Any) -> Any:
    from meshcat.commands import SetObject

    return SetObject(item, path=meshcat_path(path))


def set_transform(path: str, matrix: np.ndarray) -> Any:
    """The MeshCat command that places ``path`` at the 4x4 ``matrix``."""
    from meshcat.commands import SetTransform

    return SetTransform(matrix, meshcat_path(path))


def camera_commands(position: np.ndarray, target: np.ndarray) -> list[Any]:
    """MeshCat commands that put the default camera at ``position`` looking at ``target``
    (world frame [m]): the orbit centre is ``/Cameras/default``, and the camera under it
    lives in a y-up frame (world x, z, -y)."""
    from meshcat.commands import SetProperty

    offset = np.asarray(position, dtype=float) - np.asarray(target, dtype=float)
    centre = np.eye(4)
    centre[:3, 3] = target
    camera = meshcat_path("Cameras/default/rotated/<object>")
    return [
        set_transform("Cameras/default", centre),
        SetProperty("position", [float(offset[0]), float(offset[2]), float(-offset[1])], camera),
    ]


def _translation(points: np.ndarray) -> np.ndarray:
    """(F, 4, 4) translations to ``points`` (F, 3); rows with NaN get a zero scale."""
    matrices = np.tile(np.eye(4), (points.shape[0], 1, 1))
    matrices[:, :3, 3] = points
    missing = ~np.all(np.isfinite(points), axis=1)
    matrices[missing] = np.diag([0.0, 0.0, 0.0, 1.0])
    return matrices


def _segment(start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """(F, 4, 4) maps of the unit x segment onto ``start -> end`` (F, 3); NaN: hidden."""
    matrices = np.tile(np.diag([0.0, 0.0, 0.0, 1.0]), (start.shape[0], 1, 1))
    for k, (a, b) in enumerate(zip(start, end, strict=True)):
        d = b - a
        length = float(np.linalg.norm(d))
        if not np.isfinite(length) or length < 1e-9:
            continue
        u = d / length
        helper = np.array([0.0, 0.0, 1.0]) if abs(u[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
        v = np.cross(u, helper)
        v /= np.linalg.norm(v)
        matrices[k, :3, 0], matrices[k, :3, 1], matrices[k, :3, 2] = d, v, np.cross(u, v)
        matrices[k, :3, 3] = a
    return matrices


def frame_tracks(run: RunFrames) -> tuple[list[str], np.ndarray]:
    """The animated paths and their transforms ``(F, P, 16)`` float32, column-major."""
    paths = track_paths([visual.name for visual in run.visuals], run.obstacle_pose.shape[1])
    matrices = track_matrices(
        run.visual_pose,
        run.obstacle_pose,
        run.ee_position,
        run.critical_point,
        run.critical_obstacle_point,
    )
    column_major = np.swapaxes(matrices, -1, -2).reshape(matrices.shape[0], len(paths), 16)
    return paths, np.ascontiguousarray(column_major, dtype=np.float32)


def view_box(runs: list[RunFrames]) -> tuple[np.ndarray, float]:
    """Centre (3,) [m] and radius [m] of what the camera should show: the robot over the
    runs, its EE paths, and the obstacles' centres while within 0.25 m of the robot's box."""
    robot = np.concatenate([run.visual_pose[:, :, :3, 3].reshape(-1, 3) for run in runs])
    low, high = robot.min(axis=0), robot.max(axis=0)
    points = [robot] + [run.ee_path for run in runs]
    for run in runs:
        centres = run.obstacle_pose[:, :, :3, 3].reshape(-1, 3)
        near = np.all((centres > low - 0.25) & (centres < high + 0.25), axis=1)
        points.append(centres[near])
    cloud = np.concatenate(points)
    centre = 0.5 * (cloud.min(axis=0) + cloud.max(axis=0))
    radius = float(np.max(np.linalg.norm(cloud - centre, axis=1))) + 0.15
    return centre, max(radius, 0.3)


def track_matrices(
    visual_pose: np.ndarray,
    obstacle_pose: np.ndarray,
    ee_position: np.ndarray,
    critical_point: np.ndarray,
    critical_obstacle_point: np.ndarray,
) -> np.ndarray:
    """(F, P, 4, 4) transforms of the paths of :func:`track_paths`, F frames."""
    blocks = [
        visual_pose,
        obstacle_pose,
        _translation(ee_position)[:, None],
        _translation(critical_point)[:, None],
        _translation(critical_obstacle_point)[:, None],
        _segment(critical_obstacle_point, critical_point)[:, None],
    ]
    return np.concatenate(blocks, axis=1)


def track_paths(visual_names: list[str], obstacles: int) -> list[str]:
    """The animated paths: the visuals (by name), the obstacles, EE and critical point."""
    paths = [f"robot/{name}" for name in visual_names]
    paths += [f"obstacles/{k}" for k in range(obstacles)]
    return paths + ["ee", "critical/point", "critical/obstacle_point", "critical/direction"]


__all__ = [
    "camera_commands",
    "frame_tracks",
    "meshcat_path",
    "pack_command",
    "set_transform",
    "static_commands",
    "track_matrices",
    "track_paths",
    "view_box",
]
