"""Latency of the full controller step versus the number of obstacles.

For each obstacle count N: N ellipsoids oscillate (sinusoidal motion, 0.1-0.5 m/s)
around seeded positions; ``min(N, 3)`` of them are placed near the arm's links so that
several are within the influence distance, the others farther out. The arm follows the
controller's command by kinematic integration at 100 Hz, so configurations change as in
a real run. Only ``controller.step`` is timed (perf_counter_ns), after a warm-up.
"""

from __future__ import annotations

import json
import platform
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from rwoa.control import make_controller
from rwoa.ds import LinearDS
from rwoa.errors import InvalidInput
from rwoa.obstacles import MovingObstacle, Obstacle, Sinusoid

if TYPE_CHECKING:
    from rwoa.control import WholeBodyController
    from rwoa.robot.model import RobotModel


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
    q = q0.copy()
    controller.reset()
    times = np.empty(steps)
    for k in range(warmup + steps):
        t = k * dt
        obstacles = [m.at(t) for m in moving]
        start = time.perf_counter_ns()
        dq = controller.step(q, t, obstacles, dt)
        elapsed = time.perf_counter_ns() - start
        if k >= warmup:
            times[k - warmup] = elapsed / 1e3
        q = np.clip(q + dq * dt, robot.q_lower, robot.q_upper)
    return times


def latency_benchmark(
    robot_name: str = "panda",
    counts: Sequence[int] = (1, 2, 5, 10, 20, 50, 100),
    *,
    steps: int = 2000,
    warmup: int = 200,
    method: str = "rwoa",
    seed: int = 0,
    json_path: str | Path | None = None,
    plot_path: str | Path | None = None,
) -> dict[str, Any]:
    """Median, p99 and max step time [us] per obstacle count; optional JSON and plot."""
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
            }
        )
    report = {
        "results": results,
        "robot": robot_name,
        "method": method,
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
    ax.set_title(f"{report['method']} on {report['robot']}: step time vs N")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=100)
    return path


def print_latency(report: dict[str, Any]) -> None:
    print(f"{report['method']} step on {report['robot']} ({report['steps']} steps per N)")
    print(f"{'N':>5} {'median us':>10} {'p99 us':>10} {'max us':>10} {'near':>5}")
    for r in report["results"]:
        print(
            f"{r['obstacles']:>5} {r['median_us']:>10.1f} {r['p99_us']:>10.1f} "
            f"{r['max_us']:>10.1f} {r['near_at_start']:>5}"
        )
