"""``rwoa replay RUN_DIR --video FILE.mp4 | --gif FILE.gif``: the run rendered offscreen
with MuJoCo on the CPU.

The scene is the simulator's own (:func:`rwoa.sim.scene.build_scene`: the robot's collision
geometry, which is what MuJoCo simulates, since it cannot read the .dae visuals; the
obstacles' true shapes) plus a floor, drawn from a fixed camera that shows the whole arm
and the obstacles near it (:func:`rwoa.replay.html.camera_pose`, the page's camera). Added
per frame as MuJoCo scene geoms: the obstacles' margins (ellipsoids ``eta a``, Eq 8), the
EE target, and the critical point ``C_0`` with an arrow from the obstacle's closest point
(the direction ``n_0``). Drawn on each frame with Pillow: method, time, the clearance of
each obstacle, and a strip plot of the clearance with a cursor.

Rendering needs an offscreen OpenGL: ``MUJOCO_GL=egl`` (set here when unset, before MuJoCo
is imported; ``osmesa`` also works). MP4 is encoded by the ffmpeg binary that the
``imageio-ffmpeg`` package ships (H.264, yuv420p); GIF by Pillow. Frames are taken at
``fps`` frames per second of run time (30 for MP4, 100/3 for GIF, whose delays are
whole hundredths of a second), so the video plays at the run's own speed.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

# MuJoCo picks its OpenGL platform when it is first imported (rwoa.sim imports it): choose
# the offscreen one before that, unless the user chose.
os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

from rwoa.errors import InvalidInput, RwoaError  # noqa: E402
from rwoa.replay.frames import RunFrames, load_frames  # noqa: E402

if TYPE_CHECKING:
    pass

MP4_FPS = 30.0
GIF_FPS = 100.0 / 3.0
MIN_FPS = 30.0
PLOT_FRACTION = 0.15  # of the frame height: the clearance strip plot
PLOT_COLORS = [(208, 48, 32), (32, 96, 208), (32, 160, 64), (160, 64, 192)]


class VideoResult(NamedTuple):
    """A written video: its path, frame count, frame size and frame rate."""

    path: Path
    frames: int
    width: int
    height: int
    fps: float


def _import_mujoco() -> Any:
    import mujoco

    return mujoco


def _scene(run: RunFrames) -> Any:
    from rwoa.obstacles import Obstacle
    from rwoa.replay.frames import robot_from_meta
    from rwoa.sim.base import SimOptions
    from rwoa.sim.scene import build_scene

    resolution = run.meta.get("obstacle_mesh_resolution") or 24
    options = SimOptions(obstacle_mesh_resolution=int(resolution), floor_height_m=0.0)
    shapes = [
        Obstacle(center=pose[:3, 3], axes=axes, powers=powers)
        for pose, axes, powers in zip(
            run.obstacle_pose[0], run.obstacle_axes, run.obstacle_powers, strict=True
        )
    ]
    return build_scene(robot_from_meta(run.meta), shapes, options)


def _add_geom(mujoco: Any, scene: Any, kind: Any, size: Any, pos: Any, mat: Any, rgba: Any) -> Any:
    if scene.ngeom >= scene.maxgeom:
        return None
    geom = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(
        geom,
        kind,
        np.asarray(size, float),
        np.asarray(pos, float),
        np.asarray(mat, float).ravel(),
        np.asarray(rgba, np.float32),
    )
    scene.ngeom += 1
    return geom


def _decorate(mujoco: Any, scene: Any, run: RunFrames, k: int) -> None:
    """Margins, target and critical point of frame ``k`` as extra scene geoms."""
    margins = run.scene.obstacle_margins
    if margins is not None:
        for j, pose in enumerate(run.obstacle_pose[k]):
            if np.all(run.obstacle_powers[j] == 1):
                _add_geom(
                    mujoco,
                    scene,
                    mujoco.mjtGeom.mjGEOM_ELLIPSOID,
                    run.obstacle_axes[j] * margins[j],
                    pose[:3, 3],
                    pose[:3, :3],
                    [0.95, 0.7, 0.2, 0.18],
                )
    if run.scene.target_position is not None:
        _add_geom(
            mujoco,
            scene,
            mujoco.mjtGeom.mjGEOM_SPHERE,
            [0.02, 0, 0],
            run.scene.target_position,
            np.eye(3),
            [0.1, 0.65, 0.25, 0.8],
        )
    point, start = run.critical_point[k], run.critical_obstacle_point[k]
    if np.all(np.isfinite(point)) and np.all(np.isfinite(start)):
        _add_geom(
            mujoco,
            scene,
            mujoco.mjtGeom.mjGEOM_SPHERE,
            [0.015, 0, 0],
            point,
            np.eye(3),
            [0.75, 0.0, 0.75, 1.0],
        )
        if np.linalg.norm(point - start) > 1e-6:
            geom = _add_geom(
                mujoco,
                scene,
                mujoco.mjtGeom.mjGEOM_ARROW,
                [0, 0, 0],
                np.zeros(3),
                np.eye(3),
                [0.75, 0.0, 0.75, 1.0],
            )
            if geom is not None:
                mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_ARROW, 0.006, start, point)


def _camera(mujoco: Any, run: RunFrames) -> Any:
    from rwoa.replay.html import camera_pose

    position, target = camera_pose([run])
    offset = position - target
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    camera.lookat[:] = target
    camera.distance = float(np.linalg.norm(offset)) * 1.55  # MuJoCo's 45 deg field of view
    camera.azimuth = math.degrees(math.atan2(-offset[1], -offset[0]))
    camera.elevation = math.degrees(math.asin(-offset[2] / np.linalg.norm(offset)))
    return camera


def _overlay(image: np.ndarray, run: RunFrames, k: int) -> np.ndarray:
    """Method, time and clearances as text, and the clearance strip plot with a cursor."""
    from PIL import Image, ImageDraw, ImageFont

    picture = Image.fromarray(image)
    draw = ImageDraw.Draw(picture)
    font = ImageFont.load_default(size=max(10, image.shape[0] // 28))
    names = run.scene.obstacle_names or [f"obstacle {j + 1}" for j in range(run.clearance.shape[1])]
    lines = [f"{run.name}   t = {run.t[k]:5.2f} s"]
    lines += [f"{name}: clearance {run.clearance[k, j]:+.3f} m" for j, name in enumerate(names)]
    draw.multiline_text(
        (8, 6),
        "\n".join(lines),
        fill=(255, 255, 255),
        font=font,
        stroke_width=2,
        stroke_fill=(0, 0, 0),
    )
    height, width = image.shape[:2]
    plot_height = int(PLOT_FRACTION * height)
    top, left, right = height - plot_height, 8, width - 8
    draw.rectangle([left, top, right, height - 6], fill=(255, 255, 255), outline=(120, 120, 120))
    values = run.clearance[np.isfinite(run.clearance)]
    if values.size:
        low, high = min(0.0, float(values.min())) - 0.02, min(float(values.max()), 0.6) + 0.02
        duration = max(float(run.t[-1]), 1e-9)

        def xy(t: float, v: float) -> tuple[float, float]:
            v = min(max(v, low), high)
            return left + (right - left) * t / duration, height - 8 - (plot_height - 12) * (
                v - low
            ) / (high - low)

        draw.line([xy(0, 0), xy(duration, 0)], fill=(200, 0, 0), width=1)
        for j in range(run.clearance.shape[1]):
            points = [
                xy(t, v) for t, v in zip(run.t, run.clearance[:, j], strict=True) if np.isfinite(v)
            ]
            draw.line(points, fill=PLOT_COLORS[j % len(PLOT_COLORS)], width=2)
        cursor = xy(float(run.t[k]), low)[0]
        draw.line([(cursor, top), (cursor, height - 6)], fill=(0, 0, 0), width=2)
    return np.asarray(picture)


def _floor_height(run: RunFrames) -> float:
    """z = 0, or 10 cm below the lowest visual link origin when that is more than 20 cm
    below z = 0 (a standing humanoid: Talos' feet are 1 m below its base)."""
    lowest = float(np.min(run.visual_pose[0, :, 2, 3], initial=0.0))
    return lowest - 0.1 if lowest < -0.2 else 0.0


def _brighten(mujoco: Any, scene: Any, floor_height_m: float) -> None:
    """Light grey robot, a brighter headlight and the floor at ``floor_height_m``: the
    simulator's model is built for physics, with MuJoCo's dark defaults."""
    model = scene.model
    robot = np.ones(model.ngeom, dtype=bool)
    robot[scene.obstacle_geom_ids] = False
    floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    if floor >= 0:
        robot[floor] = False
        model.geom_size[floor, :2] = 8.0  # drawn only: to the horizon
        model.geom_rgba[floor] = [0.55, 0.6, 0.65, 1.0]
        model.geom_pos[floor, 2] = floor_height_m
    model.geom_rgba[robot] = [0.85, 0.85, 0.88, 1.0]
    model.geom_rgba[scene.obstacle_geom_ids] = [0.88, 0.31, 0.18, 0.8]
    model.vis.headlight.ambient[:] = 0.35
    model.vis.headlight.diffuse[:] = 0.6
    model.vis.headlight.specular[:] = 0.1


def render_frames(
    run: RunFrames, width: int = 640, height: int = 480, indices: Sequence[int] | None = None
) -> Iterator[np.ndarray]:
    """The frames of ``run`` (RGB uint8, (height, width, 3)), one per sample of ``run.t``
    (or per index of ``indices``)."""
    if width < 64 or height < 64 or width % 2 or height % 2:
        raise InvalidInput("video size", (width, height), "even widths and heights >= 64 px")
    mujoco = _import_mujoco()
    scene = _scene(run)
    model = scene.model
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
    model.vis.global_.offheight = max(model.vis.global_.offheight, height)
    _brighten(mujoco, scene, _floor_height(run))
    data = mujoco.MjData(model)
    try:
        renderer = mujoco.Renderer(model, height, width)
    except Exception as exc:  # noqa: BLE001  MuJoCo raises several kinds when GL is absent
        raise RwoaError(
            f"offscreen rendering failed with MUJOCO_GL={os.environ.get('MUJOCO_GL')} ({exc}); "
            "install EGL (apt-get install libegl1 libgl1-mesa-dri) or set MUJOCO_GL=osmesa "
            "before MuJoCo is first imported"
        ) from None
    camera = _camera(mujoco, run)
    try:
        for k in range(run.t.size) if indices is None else indices:
            data.qpos[scene.qpos_address] = run.q[k]
            for j, pose in enumerate(run.obstacle_pose[k]):
                mocap = scene.obstacle_mocap_ids[j]
                data.mocap_pos[mocap] = pose[:3, 3]
                quaternion = np.zeros(4)
                mujoco.mju_mat2Quat(quaternion, pose[:3, :3].ravel())
                data.mocap_quat[mocap] = quaternion
            mujoco.mj_kinematics(model, data)
            renderer.update_scene(data, camera)
            _decorate(mujoco, renderer.scene, run, k)
            yield _overlay(renderer.render(), run, k)
    finally:
        renderer.close()


def write_video(
    run_dir: str | Path,
    out: str | Path,
    *,
    fps: float | None = None,
    width: int = 640,
    height: int = 480,
    name: str | None = None,
) -> VideoResult:
    """Render the run in ``run_dir`` to ``out`` (.mp4 or .gif; see the module docstring).

    Args:
        run_dir: A run directory (``trajectory.npz``; ``metrics.json`` and
            ``replay_scene.json`` when present).
        out: The file to write; its suffix picks the format.
        fps: Frames per second of run time (>= 30; default 30 for MP4, 100/3 for GIF).
        width, height: Frame size [px], even.
        name: Label drawn on the frames (default: the run's method).
    """
    out = Path(out)
    suffix = out.suffix.lower()
    if suffix not in (".mp4", ".gif"):
        raise InvalidInput("video file", str(out), "a .mp4 or .gif file")
    rate = (MP4_FPS if suffix == ".mp4" else GIF_FPS) if fps is None else float(fps)
    if not (math.isfinite(rate) and rate >= MIN_FPS):
        raise InvalidInput("fps", fps, f"frames per second of run time >= {MIN_FPS:g}")
    run = load_frames(run_dir, rate, name)
    out.parent.mkdir(parents=True, exist_ok=True)
    frames = render_frames(run, width, height)
    count = (
        _write_mp4(out, frames, width, height, rate)
        if suffix == ".mp4"
        else _write_gif(out, frames, rate)
    )
    return VideoResult(out, count, width, height, rate)


def _write_mp4(out: Path, frames: Iterator[np.ndarray], width: int, height: int, fps: float) -> int:
    import imageio_ffmpeg

    writer = imageio_ffmpeg.write_frames(
        str(out),
        (width, height),
        fps=fps,
        codec="libx264",
        pix_fmt_out="yuv420p",
        macro_block_size=2,
        ffmpeg_log_level="error",
    )
    writer.send(None)
    count = 0
    try:
        for frame in frames:
            writer.send(np.ascontiguousarray(frame))
            count += 1
    finally:
        writer.close()
    return count


def _write_gif(out: Path, frames: Iterator[np.ndarray], fps: float) -> int:
    from PIL import Image

    pictures = [
        Image.fromarray(frame).quantize(colors=128, dither=Image.Dither.NONE) for frame in frames
    ]
    if not pictures:
        raise InvalidInput("run", str(out), "a run with at least one sample")
    duration_ms = round(1000.0 / fps / 10.0) * 10  # GIF delays are hundredths of a second
    pictures[0].save(
        out, save_all=True, append_images=pictures[1:], duration=duration_ms, loop=0, optimize=False
    )
    return len(pictures)


def write_strip(
    run_dirs: Sequence[str | Path],
    times_s: Sequence[float],
    out: str | Path,
    *,
    names: Sequence[str] | None = None,
    width: int = 320,
    height: int = 240,
) -> Path:
    """A grid of frames: one row per run, one column per time [s] (the README's Section VI
    strip). Each frame carries the overlay of :func:`render_frames`."""
    from PIL import Image

    if names is not None and len(names) != len(run_dirs):
        raise InvalidInput("names", list(names), f"{len(run_dirs)} names, one per run")
    grid = Image.new("RGB", (width * len(times_s), height * len(run_dirs)), "white")
    for row, run_dir in enumerate(run_dirs):
        run = load_frames(run_dir, 100.0, None if names is None else names[row])
        indices = [int(np.argmin(np.abs(run.t - t))) for t in times_s]
        for column, frame in enumerate(render_frames(run, width, height, indices)):
            grid.paste(Image.fromarray(frame), (column * width, row * height))
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    grid.quantize(colors=128, dither=Image.Dither.NONE).save(out, optimize=True)  # small PNG
    return out


__all__ = [
    "GIF_FPS",
    "MIN_FPS",
    "MP4_FPS",
    "VideoResult",
    "render_frames",
    "write_strip",
    "write_video",
]
