"""``rwoa run ... --view``: watch the episode while it runs, in MeshCat's viewer (server mode).

:class:`LiveView` starts MeshCat's server (a subprocess of the ``meshcat`` package: ZeroMQ
for the commands, a web server on 127.0.0.1 for the browser), sends the same scene as the
replay page (:mod:`rwoa.replay.scene`) and, once per control step (the episode's
``on_step`` hook, outside the timed controller call), the robot's visual placements, the
obstacles, the EE and the critical point. It paces the episode to ``speed`` times real
time, so what the browser shows is the run as it happens, and sends at most ``rate_hz``
updates a second.

The obstacles cannot be dragged: MeshCat's viewer sends nothing back to Python. When the
viewer cannot run (the ``meshcat`` package or its ZeroMQ / web server cannot start),
:func:`start_view` raises :class:`rwoa.errors.RwoaError` with the reason.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, TextIO

import numpy as np

from rwoa.errors import InvalidInput, RwoaError
from rwoa.replay.frames import RunFrames, SceneInfo, VisualPoser
from rwoa.replay.scene import (
    camera_commands,
    set_transform,
    static_commands,
    track_matrices,
    track_paths,
)

if TYPE_CHECKING:
    from rwoa.obstacles import Obstacle
    from rwoa.robot.model import RobotModel


def robot_meta(robot: RobotModel) -> dict[str, Any]:
    """The part of a ``trajectory.npz`` meta record the viewer needs, from the robot."""
    return {
        "urdf_path": str(robot.urdf_path),
        "package_dirs": [str(p) for p in robot.package_dirs],
        "locked": {name: np.asarray(v, dtype=float).tolist() for name, v in robot.locked.items()},
        "joint_names": list(robot.joint_names),
        "robot": getattr(robot, "name", None),
    }


def _obstacle_pose(obstacle: Obstacle) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = obstacle.rotation, obstacle.center
    return pose


class LiveView:
    """Publish an episode to a MeshCat server while it runs (see the module docstring).

    Args:
        robot: The robot model of the episode.
        q0: The initial joint positions (n,).
        obstacles: The obstacles' snapshots at t = 0 (their shapes and margins are drawn).
        scene: Target and distances (:class:`~rwoa.replay.frames.SceneInfo`).
        window: A started MeshCat ``ViewerWindow`` (:func:`start_view` makes one).
        speed: Episode time per wall-clock time (1 = real time; ``inf``: no pacing).
        rate_hz: Most updates sent per second of episode time.
    """

    def __init__(
        self,
        robot: RobotModel,
        q0: np.ndarray,
        obstacles: Sequence[Obstacle],
        scene: SceneInfo,
        window: Any,
        speed: float = 1.0,
        rate_hz: float = 30.0,
    ) -> None:
        if not speed > 0:
            raise InvalidInput("speed", speed, "episode seconds per wall second > 0")
        self.robot, self.window, self.scene = robot, window, scene
        self.speed, self.period = float(speed), 1.0 / float(rate_hz)
        self.poser = VisualPoser(robot_meta(robot))
        self.paths = track_paths([g.name for g in self.poser.geometries], len(obstacles))
        self._start: float | None = None
        self._last_sent = -math.inf
        q0 = np.asarray(q0, dtype=float)
        first = self._frame(q0, 0.0, obstacles)
        from rwoa.replay.html import camera_pose

        # The camera of the first frame, backed off: the motion to come is not known yet.
        position, target = camera_pose([first])
        camera = camera_commands(target + 1.6 * (position - target), target)
        for command in static_commands([first]) + camera:
            window.send(command)
        self.publish(q0, obstacles)

    def _frame(self, q: np.ndarray, t: float, obstacles: Sequence[Obstacle]) -> RunFrames:
        count = len(obstacles)
        nothing = np.full((1, 3), np.nan)
        ee = np.asarray(self.robot.ee_position(q), dtype=float)[None]
        return RunFrames(
            name="live",
            t=np.array([t]),
            q=q[None],
            visuals=self.poser.geometries,
            visual_pose=self.poser.poses(q)[None],
            obstacle_pose=np.array([_obstacle_pose(o) for o in obstacles]).reshape(1, count, 4, 4),
            obstacle_axes=np.array([o.axes for o in obstacles]).reshape(count, 3),
            obstacle_powers=np.array([o.powers for o in obstacles]).reshape(count, 3),
            ee_position=ee,
            ee_path=ee,
            clearance=np.zeros((1, count)),
            critical_point=nothing,
            critical_obstacle_point=nothing,
            critical_distance=np.full(1, np.nan),
            scene=self.scene,
            metrics={},
            meta={},
        )

    def publish(self, q: np.ndarray, obstacles: Sequence[Obstacle]) -> None:
        """Send the robot at ``q`` and the obstacle snapshots ``obstacles`` to the viewer."""
        reach = self.scene.influence_distance
        body = self.robot.evaluate_exact(q, list(obstacles), math.inf if reach is None else reach)
        point = np.full((1, 3), np.nan) if body.body is None else body.body.point_on_robot[None]
        start = np.full((1, 3), np.nan) if body.body is None else body.body.point_on_obstacle[None]
        obstacle_pose = np.array([_obstacle_pose(o) for o in obstacles]).reshape(1, -1, 4, 4)
        matrices = track_matrices(
            self.poser.poses(q)[None], obstacle_pose, body.ee_position[None], point, start
        )[0]
        for path, matrix in zip(self.paths, matrices, strict=True):
            self.window.send(set_transform(path, matrix))

    def on_step(self, t: float, q: np.ndarray, obstacles: Sequence[Obstacle]) -> None:
        """The episode's hook: pace to ``speed`` x real time, send at most ``rate_hz``."""
        now = time.perf_counter()
        if self._start is None:
            self._start = now - t / self.speed
        if math.isfinite(self.speed):
            wait = self._start + t / self.speed - now
            if wait > 0:
                time.sleep(wait)
        if t - self._last_sent >= self.period:
            self._last_sent = t
            self.publish(q, obstacles)


def start_view(out: TextIO | None = None) -> Any:
    """Start MeshCat's server and return its window; print the URL to open on ``out``
    (default: standard output).

    Raises:
        RwoaError: The ``meshcat`` package is missing or its server could not start.
    """
    try:
        from meshcat.visualizer import ViewerWindow
    except ImportError as exc:
        raise RwoaError(f"--view needs the meshcat package (pip install meshcat): {exc}") from None
    try:
        window = ViewerWindow(zmq_url=None, start_server=True, server_args=[])
    except Exception as exc:  # noqa: BLE001  the server's failures come as several types
        raise RwoaError(f"--view: MeshCat's server could not start ({exc})") from None
    stream = sys.stdout if out is None else out
    print(f"rwoa: live view at {window.web_url} (open it in a browser)", file=stream, flush=True)
    return window


def stop_view(window: Any, wait: bool = False) -> None:
    """End the MeshCat server that :func:`start_view` started; with ``wait``, first ask the
    user to press Enter (the browser keeps the last state until then)."""
    if wait:
        try:
            input("rwoa: the run is over; press Enter to close the live view ")
        except EOFError:
            pass
    process = getattr(window, "server_proc", None)
    if process is not None:
        process.terminate()
        process.wait(timeout=10)


__all__ = ["LiveView", "robot_meta", "start_view", "stop_view"]
