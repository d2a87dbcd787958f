"""What ``rwoa run``, ``rwoa paper`` and ``rwoa replay`` call: the logic behind their flags.

* :func:`record_scene`: ``replay_scene.json`` of a run (margins, target, ``d_m``, ``d_i``),
  written with the run so a later ``rwoa replay RUN_DIR`` can draw them;
* :func:`live_view`: ``rwoa run --view``'s publisher for one episode;
* :func:`replay_command`: ``rwoa replay RUN_DIR --out FILE.html | --video FILE.mp4 |
  --gif FILE.gif`` (any of them together), with the time each file took.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from rwoa.errors import InvalidInput

if TYPE_CHECKING:
    from rwoa.replay.live import LiveView

# rwoa.replay.frames (and through it rwoa.sim, which imports MuJoCo) is imported inside the
# functions: `rwoa replay --video` must import rwoa.replay.video first, which picks MuJoCo's
# offscreen OpenGL before MuJoCo is imported.

REPLAY_FILE = "replay.html"


def _names(scenario: Any) -> list[str]:
    count = len(scenario.obstacles)
    names = list(getattr(scenario, "obstacle_names", ()) or [])
    return names if len(names) == count else [f"obstacle {k + 1}" for k in range(count)]


def record_scene(out_dir: str | Path, scenario: Any, setup: Any, params: Any) -> Path:
    """Write ``out_dir/replay_scene.json`` from a scenario (its obstacles' names and margins),
    its episode setup (the EE target) and the controller parameters (``d_m``, ``d_i``)."""
    from rwoa.replay.frames import write_scene_info

    return write_scene_info(
        out_dir,
        _names(scenario),
        [moving.shape.margin for moving in scenario.obstacles],
        setup.target_position,
        params.critical_distance,
        params.influence_distance,
    )


def live_view(window: Any, robot: Any, scenario: Any, setup: Any, params: Any) -> LiveView:
    """A :class:`~rwoa.replay.live.LiveView` of the episode ``setup`` of ``scenario`` in the
    MeshCat ``window`` (:func:`rwoa.replay.live.start_view`); pass its ``on_step`` to the
    episode."""
    from rwoa.replay.frames import SceneInfo
    from rwoa.replay.live import LiveView

    margins = [np.broadcast_to(np.asarray(m.shape.margin, float), (3,)) for m in setup.obstacles]
    scene = SceneInfo(
        obstacle_names=tuple(_names(scenario)),
        obstacle_margins=np.array(margins).reshape(-1, 3),
        target_position=setup.target_position,
        critical_distance=params.critical_distance,
        influence_distance=params.influence_distance,
    )
    snapshots = [moving.at(0.0) for moving in setup.obstacles]
    return LiveView(robot, setup.q0, snapshots, scene, window)


def replay_command(
    run_dir: str | Path,
    out: str | Path | None = None,
    video: str | Path | None = None,
    gif: str | Path | None = None,
    fps: float | None = None,
) -> list[str]:
    """Write the replay page, MP4 and/or GIF of the run in ``run_dir``; one line per file
    (its path, size, frames and the seconds it took)."""
    if out is None and video is None and gif is None:
        raise InvalidInput("rwoa replay", None, "at least one of --out, --video, --gif")
    if not (Path(run_dir) / "trajectory.npz").is_file():
        raise InvalidInput("RUN_DIR", str(run_dir), "a run directory with trajectory.npz")
    if video is not None or gif is not None:
        import rwoa.replay.video  # noqa: F401  first: it picks MuJoCo's offscreen GL

    lines = []
    if out is not None:
        from rwoa.replay.html import write_replay

        start = time.perf_counter()
        path = write_replay(run_dir, out) if fps is None else write_replay(run_dir, out, fps=fps)
        seconds = time.perf_counter() - start
        lines.append(f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB, {seconds:.1f} s)")
    for target in (video, gif):
        if target is None:
            continue
        from rwoa.replay.video import write_video

        start = time.perf_counter()
        result = write_video(run_dir, target, fps=fps)
        seconds = time.perf_counter() - start
        lines.append(
            f"wrote {result.path} ({result.frames} frames at {result.fps:.1f} fps of run time, "
            f"{result.width}x{result.height}, {result.path.stat().st_size / 1e6:.1f} MB, "
            f"{seconds:.1f} s)"
        )
    return lines


__all__ = ["REPLAY_FILE", "live_view", "record_scene", "replay_command"]
