"""Drive a Franka arm through a scenario: the library function behind ``rwoa drive``.

:func:`drive` builds the scenario's controller for the scenario's robot (``fr3`` or
``panda``: the connected robot's model; a model whose EE pose differs from the robot's
``O_T_EE`` is refused, :mod:`rwoa.hardware.franka`), a tracker over the scenario's
obstacle shapes and a feed (:mod:`rwoa.hardware.feeds`: the scenario's motions played in
wall-clock time, or a ZeroMQ endpoint), runs the loop (:mod:`rwoa.hardware.loop`) on the
robot at ``host`` (with ``simulate``, first on franky-sim started on 127.0.0.1,
:mod:`rwoa.hardware.simulator`), and writes what ``rwoa run`` writes, from the robot's
*reported* joints (:class:`~rwoa.sim.recorded.RecordedSimulator` measures the clearances
in the same scene, against the scripted obstacles' true poses, or, for a live feed, the
poses the feed reported), plus ``drive.json`` (:func:`drive_report`).

The controller steps every ``every``-th cycle: by default every cycle (1 kHz) for every
method but ``predictive``, which steps every 10th (100 Hz, the rate its parameters were
tuned and measured at; its step, about 0.35 ms, still fits one cycle). See
``docs/hardware.md``.
"""

from __future__ import annotations

import dataclasses
import json
from contextlib import nullcontext
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from rwoa.hardware.feeds import NetworkFeed, ScriptedFeed, track_names
from rwoa.hardware.franka import DriveError, connect, run_motion
from rwoa.hardware.loop import RUN, STOP, DriveLoop, DriveSettings
from rwoa.hardware.shaping import CommandShaper

if TYPE_CHECKING:
    from rwoa.sim import Episode
    from rwoa.sim.scenario import Scenario

DEFAULT_EVERY = {"predictive": 10}
"""The controller's step period in robot cycles, by method (others: 1)."""
DRIVE_FILE = "drive.json"


class DriveResult(NamedTuple):
    """One drive: ``metrics.json``'s and ``drive.json``'s dictionaries and the episode
    (None when the scenario never started: the stop came during the move or the wait)."""

    metrics: dict[str, Any] | None
    report: dict[str, Any]
    episode: Episode | None


def default_every(method: str) -> int:
    return DEFAULT_EVERY.get(method, 1)


def drive(
    scenario: Scenario | str | Path,
    method: str,
    out_dir: str | Path | None = None,
    *,
    host: str = "127.0.0.1",
    simulate: bool = False,
    obstacles: str | None = None,
    every: int | None = None,
    realtime: str | None = None,
    recover: bool = False,
    feed_rate_hz: float = 100.0,
    tracker_params: Any = None,
    settings: DriveSettings | None = None,
    plots: bool = True,
    replay: bool = True,
) -> DriveResult:
    """Drive ``method`` through ``scenario`` on the Franka at ``host`` (module notes).

    Args:
        scenario: A Scenario, a path or a shipped name.
        method: A method of the registry (``rwoa``, ``predictive``, ...).
        out_dir: Where to write the outputs (None: none).
        host: The robot's address (with ``simulate``: the loopback address the simulator
            binds to).
        simulate: Start franky-sim on ``host`` first, and stop it at the end.
        obstacles: A ZeroMQ endpoint (``tcp://HOST:PORT``) to take the obstacles' poses
            from, or None: the scenario's motions, played in wall-clock time.
        every: The controller steps every ``every``-th cycle (default by method).
        realtime: libfranka's realtime config, "enforce" or "ignore" (default: "ignore"
            with ``simulate``, else "enforce").
        recover: Run libfranka's automatic error recovery before the motion.
        feed_rate_hz: The scripted feed's rate [Hz].
        tracker_params: :class:`~rwoa.tracking.TrackerParams` (default: its defaults).
        settings: :class:`~rwoa.hardware.loop.DriveSettings` (its ``every`` is replaced by
            ``every``).
    """
    built = build_loop(
        scenario,
        method,
        obstacles=obstacles,
        every=every,
        feed_rate_hz=feed_rate_hz,
        tracker_params=tracker_params,
        settings=settings,
    )
    scenario, robot, setup, params, loop = built
    loop.warm_up(setup.obstacles)
    realtime = realtime or ("ignore" if simulate else "enforce")
    if simulate:
        from rwoa.hardware.simulator import protocol_simulator

        context: Any = protocol_simulator(host)
    else:
        context = nullcontext()
    with context:
        connection = connect(host, realtime, recover)
        motion = run_motion(connection, loop, robot, host)
    episode = recorded_episode(loop, robot, setup, method, obstacles is None)
    metrics = None
    if episode is not None:
        from rwoa.sim import compute_metrics

        metrics = compute_metrics(episode)
    report = drive_report(loop, motion, method, robot.name, host, simulate, obstacles)
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        if episode is not None and metrics is not None:
            from rwoa.scenario_run import write_run_outputs

            write_run_outputs(out, episode, metrics, scenario, setup, params, plots, replay)
        (out / DRIVE_FILE).write_text(json.dumps(report, indent=2, allow_nan=False) + "\n")
    return DriveResult(metrics, report, episode)


class BuiltLoop(NamedTuple):
    """What :func:`build_loop` makes of a scenario and a method."""

    scenario: Scenario
    robot: Any  # RobotModel
    setup: Any  # EpisodeSetup
    params: Any  # ControllerParams
    loop: DriveLoop


def build_loop(
    scenario: Scenario | str | Path,
    method: str,
    *,
    obstacles: str | Any = None,
    every: int | None = None,
    feed_rate_hz: float = 100.0,
    tracker_params: Any = None,
    settings: DriveSettings | None = None,
) -> BuiltLoop:
    """The drive's loop for ``method`` on ``scenario``: its robot's controller behind a
    tracker of its obstacles' shapes, the feed (``obstacles``: None for the scripted
    one, a ZeroMQ endpoint, or any :class:`~rwoa.hardware.feeds.ObstacleSource`), and the
    command shaper with the robot's datasheet limits. See :func:`drive`."""
    from rwoa.control import make_controller
    from rwoa.robot.robots import FRANKA_LIMITS
    from rwoa.scenario_run import as_scenario, scenario_params
    from rwoa.tracking import TrackedController, Tracker

    scenario = as_scenario(scenario)
    robot = scenario.load_robot()
    limits = FRANKA_LIMITS.get(robot.name)
    if limits is None:
        raise DriveError(
            f"rwoa drive drives Franka arms; the scenario's robot is {robot.name!r} "
            f"(choose one of {sorted(FRANKA_LIMITS)} in its [robot] table)"
        )
    params = scenario_params(scenario)
    setup = scenario.episode_setup(robot)
    controller = make_controller(
        method, robot, scenario.make_ds(), params, target_orientation=setup.target_rotation
    )
    names = track_names(setup.obstacles, _names(scenario))
    tracker = Tracker(
        {name: moving.shape for name, moving in zip(names, setup.obstacles, strict=True)},
        tracker_params,
    )
    if obstacles is None:
        source: Any = ScriptedFeed(setup.obstacles, names, feed_rate_hz)
    elif isinstance(obstacles, str):
        source = NetworkFeed(obstacles, names)
    else:
        source = obstacles
    settings = dataclasses.replace(
        DriveSettings() if settings is None else settings,
        every=default_every(method) if every is None else every,
    )
    shaper = CommandShaper(
        limits.dq_max, limits.ddq_max, limits.dddq_max, settings.period_s, settings.limit_fraction
    )
    loop = DriveLoop(
        TrackedController(controller, tracker),
        source,
        setup.q0,
        setup.duration_s,
        shaper,
        settings,
    )
    return BuiltLoop(scenario, robot, setup, params, loop)


def _names(scenario: Any) -> list[str] | None:
    names = list(getattr(scenario, "obstacle_names", ()) or [])
    return (
        names if len(names) == len(scenario.obstacles) and len(set(names)) == len(names) else None
    )


def drive_report(
    loop: DriveLoop,
    motion: Any,
    method: str,
    robot: str,
    host: str,
    simulated: bool,
    endpoint: str | None,
) -> dict[str, Any]:
    """The ``drive.json`` dictionary: the cycle figures (:meth:`DriveLoop.cycle_stats`),
    the stop reason, libfranka's errors, the feed's counts and the robot's final state."""
    stats = loop.cycle_stats()
    final_speed = (
        float(np.max(np.abs(motion.final_dq))) if np.all(np.isfinite(motion.final_dq)) else None
    )
    return {
        "method": method,
        "robot": robot,
        "host": host,
        "simulated": simulated,
        "obstacles": endpoint or "scripted",
        **stats,
        "stop_reason": loop.stop_reason,
        "libfranka_error": loop.error,
        "libfranka_errors": len(motion.errors) + (1 if loop.error else 0),
        "robot_errors_at_end": motion.errors,
        "robot_mode_at_end": motion.robot_mode,
        "final_joint_speed_radps": final_speed,
        "controller_errors": loop.step_errors,
        "feed": loop.source.stats.to_dict(),
        "run_started": loop.run_start_s is not None,
        "newest_observation_run_s": _run_time(loop, loop.newest_observation_s),
        "stale_after_s": loop.tracker.params.stale_after_s,
        "braking_time_s": loop.shaper.braking_time_s(from_full_speed=True),
        "run_duration_s": _run_duration(loop),
    }


def _run_time(loop: DriveLoop, drive_time: float) -> float | None:
    """A drive time [s] on the run's clock (None before the run or without data)."""
    if loop.run_start_s is None or not np.isfinite(drive_time):
        return None
    return float(drive_time - loop.run_start_s)


def _run_duration(loop: DriveLoop) -> float | None:
    if loop.run_first_row is None:
        return None
    log = loop.log
    return float(log.t[log.count - 1] - log.t[loop.run_first_row])


def recorded_episode(
    loop: DriveLoop, robot: Any, setup: Any, method: str, scripted: bool
) -> Episode | None:
    """The drive's run and stop as an :class:`~rwoa.sim.Episode`: the reported joints,
    measured in the simulators' scene (:class:`~rwoa.sim.recorded.RecordedSimulator`), the
    controller's steps as its control log. None when the run never started."""
    from rwoa.obstacles import MovingObstacle, Waypoints
    from rwoa.sim import Episode
    from rwoa.sim.episode import EpisodeSetup, episode_meta
    from rwoa.sim.recorded import RecordedSimulator

    first = loop.run_first_row
    if first is None or loop.run_start_s is None:
        return None
    log = loop.log
    rows = slice(first, log.count)
    phase = log.phase[rows]
    keep = (phase == RUN) | (phase == STOP)
    t = log.t[rows][keep] - loop.run_start_s
    if t.size < 2:
        return None
    q, dq, dq_cmd = log.q[rows][keep], log.dq[rows][keep], log.dq_cmd[rows][keep]
    if scripted:
        obstacles = list(setup.obstacles)
    else:  # the feed's reported poses, held between messages
        centers = log.observed_center[rows][keep]
        obstacles = [
            MovingObstacle(moving.shape, Waypoints(t, centers[:, j], log.observed_quat[first, j]))
            for j, moving in enumerate(setup.obstacles)
        ]
    simulator = RecordedSimulator(robot, obstacles, t, q, dq, loop.settings.period_s)
    simulator.reset(q[0])
    for k in range(t.size - 1):
        simulator.advance(dq_cmd[k], simulator.physics_dt)
    physics = simulator.log()
    steps = log.step_ns[rows][keep] > 0
    rate = 1.0 / (loop.settings.every * loop.settings.period_s)
    count = max(int(np.sum(steps)), 1)
    run_setup = EpisodeSetup(
        q0=q[0],
        obstacles=tuple(obstacles),
        duration_s=count / rate,
        control_rate_hz=rate,
        physics_rate_hz=1.0 / loop.settings.period_s,
        target_position=setup.target_position,
        target_rotation=setup.target_rotation,
        name=setup.name,
        robot_name=setup.robot_name,
    )
    poses = [robot.ee_pose(sample) for sample in physics.q]
    meta = episode_meta(robot, simulator, robot.name)
    meta.update(
        method=method,
        scenario=setup.name,
        simulator="robot (reported joints)",
        control_rate_hz=rate,
        sampling="one sample per robot cycle, the reported joints; sample 0 is the run's start",
    )
    return Episode(
        method=method,
        robot_name=robot.name,
        scenario_name=setup.name,
        simulator="robot",
        setup=run_setup,
        control_t=t[steps],
        control_q=q[steps],
        control_dq_cmd=log.dq_target[rows][keep][steps],
        step_time_ns=log.step_ns[rows][keep][steps],
        physics=physics,
        ee_position=np.array([pose.position for pose in poses]).reshape(-1, 3),
        ee_rotation=np.array([pose.rotation for pose in poses]).reshape(-1, 3, 3),
        obstacle_axes=np.array([m.shape.axes for m in obstacles]).reshape(-1, 3),
        obstacle_powers=np.array([m.shape.powers for m in obstacles]).reshape(-1, 3),
        meta=meta,
    )


__all__ = [
    "BuiltLoop",
    "build_loop",
    "DEFAULT_EVERY",
    "DRIVE_FILE",
    "DriveResult",
    "default_every",
    "drive",
    "recorded_episode",
]
