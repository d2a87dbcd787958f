"""Latency of the full controller step versus the number of obstacles.

For each obstacle count N: N ellipsoids oscillate (sinusoidal motion, 0.1-0.5 m/s)
around seeded positions; ``min(N, 3)`` of them are placed near the arm's links so that
several are within the influence distance, the others farther out. The arm follows the
controller's command by kinematic integration at 100 Hz, so configurations change as in
a real run. Only ``controller.step`` is timed (perf_counter_ns), after a warm-up.

``tracked=True`` times the step of a :class:`rwoa.tracking.TrackedController` instead:
the tracker (fusing one observation per obstacle, watchdog, packed snapshot) plus the
controller step. The observations are what a pose feed delivers each cycle
(:func:`feed_observations`: every obstacle's center, orientation, velocities and a
covariance, measured ``FEED_DELAY_S`` before the control time); they are built each
cycle before the timed call, as a feed's receiving thread would, and their building is
timed apart (``observation_*_us``). The tracker alone (the same observations, a tracker
of its own, ``Tracker.packed(t, observations)`` as in the step: the fusion, the snapshot
and the watchdog) is timed apart too (``tracker_*_us``).
"""

from __future__ import annotations

import json
import platform
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from rwoa.control import make_controller
from rwoa.ds import LinearDS
from rwoa.errors import InvalidInput
from rwoa.obstacles import MovingObstacle, Obstacle, Sinusoid

if TYPE_CHECKING:
    from rwoa.control import WholeBodyController
    from rwoa.robot.model import RobotModel
    from rwoa.tracking import Observation


def benchmark_obstacles(
    robot: RobotModel, q0: np.ndarray, count: int, seed: int
) -> list[MovingObstacle]:
    """``count`` oscillating ellipsoids: up to 3 near the arm, the rest 0.4-1.2 m away.

    None starts closer than 3 cm to the arm (a draw that does is drawn again), so the
    benchmark times avoidance, not an arm stuck in a collision."""
    rng = np.random.default_rng(seed)
    anchors = [robot.ee_position(q0)]
    state = robot.evaluate(q0, (), 0.0)
    anchors.append(state.ee_position + np.array([-0.25, 0.0, 0.15]))  # forearm side
    anchors.append(np.array([0.0, 0.0, 0.65]))  # elbow height above the base
    moving = []
    for k in range(count):
        while True:
            radius = rng.uniform(0.05, 0.1)
            direction = rng.normal(size=3)
            direction /= np.linalg.norm(direction)
            if k < 3:
                center = anchors[k] + direction * (radius + rng.uniform(0.12, 0.22))
            else:
                center = np.array([0.3, 0.0, 0.5]) + direction * rng.uniform(0.6, 1.2)
            shape = Obstacle(center=center, axes=np.full(3, radius), margin=1.3)
            if robot.clearance(q0, [shape]).minimum > _START_CLEARANCE:
                break
        speed = rng.uniform(0.1, 0.5)
        frequency = 0.5
        amplitude = rng.normal(size=3)
        amplitude *= speed / (2 * np.pi * frequency * np.linalg.norm(amplitude))
        moving.append(MovingObstacle(shape, Sinusoid(center, amplitude, frequency)))
    return moving


_START_CLEARANCE = 0.03  # [m] between the arm at q0 and any benchmark obstacle


def time_controller(
    robot: RobotModel,
    controller: WholeBodyController,
    q0: np.ndarray,
    moving: Sequence[MovingObstacle],
    steps: int,
    warmup: int,
    dt: float = 0.01,
) -> np.ndarray:
    """Step times [us] of ``steps`` timed calls after ``warmup`` untimed ones."""
    controller.reset()
    run = _timed_steps(
        robot, controller.step, lambda t: [m.at(t) for m in moving], q0, steps, warmup, dt
    )
    return run.step


class _Timed(NamedTuple):
    step: np.ndarray  # (steps,) [us] of the timed calls
    inputs: np.ndarray  # (steps,) [us] of making their inputs


def _timed_steps(
    robot: RobotModel,
    step: Callable[[np.ndarray, float, Any, float], np.ndarray],
    inputs: Callable[[float], Any],
    q0: np.ndarray,
    steps: int,
    warmup: int,
    dt: float,
) -> _Timed:
    """``step(q, t, inputs(t), dt)`` at ``t = k dt`` with the arm following its command
    (kinematic integration), ``steps`` timed calls after ``warmup`` untimed ones; the
    inputs are made before each call, timed apart."""
    q = q0.copy()
    times, made_us = np.empty(steps), np.empty(steps)
    for k in range(warmup + steps):
        t = k * dt
        start = time.perf_counter_ns()
        given = inputs(t)
        middle = time.perf_counter_ns()
        dq = step(q, t, given, dt)
        elapsed = time.perf_counter_ns() - middle
        if k >= warmup:
            times[k - warmup] = elapsed / 1e3
            made_us[k - warmup] = (middle - start) / 1e3
        q = np.clip(q + dq * dt, robot.q_lower, robot.q_upper)
    return _Timed(times, made_us)


FEED_DELAY_S = 0.02
"""[s] between a feed's measurement and the control time in ``tracked`` runs."""


def feed_observations(
    moving: Sequence[MovingObstacle], t: float, delay: float = FEED_DELAY_S
) -> list[Observation]:
    """What a pose feed reports at control time ``t`` [s]: each obstacle's state measured
    ``delay`` [s] earlier (track id k for obstacle k; center, orientation, linear and
    angular velocities, a 1 mm position sigma)."""
    from rwoa.tracking import Observation

    stamp = t - delay
    covariance = 1e-6 * np.eye(3)
    observations = []
    for k, obstacle in enumerate(moving):
        state = obstacle.motion.state(stamp)
        observations.append(
            Observation(
                k,
                stamp,
                state.center,
                orientation=state.rotation,
                linear_velocity=state.linear_velocity,
                angular_velocity=state.angular_velocity,
                covariance=covariance,
            )
        )
    return observations


class TrackedTimes(NamedTuple):
    """Times [us] of the steps of a tracked run, one per timed step."""

    step: np.ndarray  # (steps,) TrackedController.step: the tracker and the controller
    tracker: np.ndarray  # (steps,) the tracker alone: packed(t, observations), as the step
    observations: np.ndarray  # (steps,) building the cycle's observations


def time_tracked_controller(
    robot: RobotModel,
    controller: WholeBodyController,
    q0: np.ndarray,
    moving: Sequence[MovingObstacle],
    steps: int,
    warmup: int,
    dt: float = 0.01,
) -> TrackedTimes:
    """:func:`time_controller` for ``controller`` behind a tracker of the obstacles'
    shapes (:class:`rwoa.tracking.TrackedController`), fed :func:`feed_observations`
    each cycle; and, in a second pass over the same observations, a tracker alone."""
    from rwoa.tracking import TrackedController, Tracker

    shapes = [m.shape for m in moving]
    tracked = TrackedController(controller, Tracker(shapes))
    tracked.reset()
    run = _timed_steps(
        robot, tracked.step, lambda t: feed_observations(moving, t), q0, steps, warmup, dt
    )
    tracker = Tracker(shapes)
    alone = np.empty(steps)
    for k in range(warmup + steps):
        t = k * dt
        # the same observations made again: kept from the first pass, 10^5 of them made
        # the garbage collector's full passes 85 ms long in the steps they fell in
        observations = feed_observations(moving, t)
        start = time.perf_counter_ns()
        tracker.packed(t, observations)  # as the step: fusion, snapshot and watchdog
        elapsed = time.perf_counter_ns() - start
        if k >= warmup:
            alone[k - warmup] = elapsed / 1e3
    return TrackedTimes(run.step, alone, run.inputs)


def latency_benchmark(
    robot_name: str = "panda",
    counts: Sequence[int] = (1, 2, 5, 10, 20, 50, 100),
    *,
    steps: int = 2000,
    warmup: int = 200,
    method: str = "rwoa",
    seed: int = 0,
    tracked: bool = False,
    json_path: str | Path | None = None,
    plot_path: str | Path | None = None,
) -> dict[str, Any]:
    """Median, p99 and max step time [us] per obstacle count; optional JSON and plot.

    ``tracked``: the step of the controller behind a tracker fed one observation per
    obstacle and cycle (module notes); each result then also has the tracker's and the
    observations' times (``tracker_*_us``, ``observation_*_us``).
    """
    from rwoa.robot import load_robot

    if steps < 1 or warmup < 0:
        raise InvalidInput("steps", steps, "steps >= 1 and warmup >= 0")
    counts = [int(c) for c in counts]
    if not counts or min(counts) < 0:
        raise InvalidInput("obstacles", counts, "a list of counts >= 0")
    robot = load_robot(robot_name)
    q0 = _start_configuration(robot)
    target = robot.ee_position(q0) + np.array([0.0, 0.3, -0.1])
    ds = LinearDS(target, 1.0)
    results = []
    for count in counts:
        moving = benchmark_obstacles(robot, q0, count, seed + count)
        controller = make_controller(method, robot, ds)
        extra: dict[str, float] = {}
        if tracked:
            timed = time_tracked_controller(robot, controller, q0, moving, steps, warmup)
            times = timed.step
            for name, values in (("tracker", timed.tracker), ("observation", timed.observations)):
                extra[f"{name}_median_us"] = float(np.median(values))
                extra[f"{name}_p99_us"] = float(np.percentile(values, 99))
        else:
            times = time_controller(robot, controller, q0, moving, steps, warmup)
        near = _near_count(robot, q0, moving, controller)
        results.append(
            {
                "obstacles": count,
                "median_us": float(np.median(times)),
                "p99_us": float(np.percentile(times, 99)),
                "max_us": float(np.max(times)),
                "mean_us": float(np.mean(times)),
                "near_at_start": near,
                **extra,
            }
        )
    report = {
        "results": results,
        "robot": robot_name,
        "method": method,
        "tracked": tracked,
        "steps": steps,
        "warmup": warmup,
        "seed": seed,
        "machine": {
            "python": platform.python_version(),
            "processor": platform.processor() or platform.machine(),
            "system": platform.platform(),
        },
    }
    if json_path is not None:
        path = Path(json_path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(report, indent=2) + "\n")
        plot_path = plot_path or path.with_suffix(".png")
    if plot_path is not None:
        plot_latency(report, plot_path)
    return report


def _start_configuration(robot: RobotModel) -> np.ndarray:
    if robot.dof == 7 and "panda" in robot.name:
        return np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785])
    return 0.5 * (np.asarray(robot.q_lower) + np.asarray(robot.q_upper))


def _near_count(
    robot: RobotModel,
    q0: np.ndarray,
    moving: Sequence[MovingObstacle],
    controller: WholeBodyController,
) -> int:
    obstacles = [m.at(0.0) for m in moving]
    state = robot.evaluate(q0, obstacles, controller.params.influence_distance, pairs=True)
    return len({p.obstacle_index for p in state.pairs or ()})


def plot_latency(report: dict[str, Any], path: str | Path) -> Path:
    """Log-log plot of step time vs obstacle count."""
    from matplotlib.figure import Figure

    rows = [r for r in report["results"] if r["obstacles"] > 0]
    figure = Figure(figsize=(6, 4), layout="constrained")
    ax = figure.subplots()
    n = [r["obstacles"] for r in rows]
    for key, style in (("median_us", "o-"), ("p99_us", "s--"), ("max_us", "^:")):
        ax.plot(n, [r[key] for r in rows], style, label=key.replace("_us", ""))
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("obstacles N")
    ax.set_ylabel("controller step [µs]")
    tracker = " + tracker" if report.get("tracked") else ""
    ax.set_title(f"{report['method']}{tracker} on {report['robot']}: step time vs N")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=100)
    return path


def print_latency(report: dict[str, Any]) -> None:
    tracked = bool(report.get("tracked"))
    step = "tracker + step" if tracked else "step"
    print(f"{report['method']} {step} on {report['robot']} ({report['steps']} steps per N)")
    header = f"{'N':>5} {'median us':>10} {'p99 us':>10} {'max us':>10} {'near':>5}"
    print(header + (f" {'tracker us':>11} {'tracker p99':>11}" if tracked else ""))
    for r in report["results"]:
        line = (
            f"{r['obstacles']:>5} {r['median_us']:>10.1f} {r['p99_us']:>10.1f} "
            f"{r['max_us']:>10.1f} {r['near_at_start']:>5}"
        )
        if tracked:
            line += f" {r['tracker_median_us']:>11.1f} {r['tracker_p99_us']:>11.1f}"
        print(line)
