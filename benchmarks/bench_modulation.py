"""Latency of the DS modulation (paper Eq 3-11), the hot path of every control step.

    python benchmarks/bench_modulation.py [--calls 5000] [--json OUT] [--compare BASE]

Reports, after a warm-up (which also compiles or loads the kernels), the median and p99
[us] of one ``modulated_velocity`` call for N = 1, 10, 100 obstacles:

* ``snapshots``: the control-loop case, a list of fresh ``rwoa.Obstacle`` snapshots
  (``obstacles_at(moving, t)`` at another time for every call), packed by the call;
* ``packed``: the same obstacles packed once by ``pack_obstacles`` (their rows);
* ``inside``: a point inside the first obstacle's margin, on snapshots;

each for moving, rotating obstacles and for static ones (query points outside every
margin). Then the cost of building the snapshots (``obstacles_at``) and of
``pack_obstacles``, and the throughput of ``modulated_velocity_batch`` [points/s].
``calibration_us`` is the cost of one tiny numpy multiply on the same machine, to compare
runs across machines and loads.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numba
import numpy as np

from rwoa.modulation import modulated_velocity, modulated_velocity_batch, pack_obstacles
from rwoa.obstacles import (
    ConstantVelocity,
    Motion,
    MovingObstacle,
    Obstacle,
    Static,
    obstacles_at,
)

OBSTACLE_COUNTS = (1, 10, 100)
SNAPSHOT_TIMES = 64  # distinct snapshot lists per case
DT = 0.001  # [s] between snapshot lists


def make_moving_obstacles(
    rng: np.random.Generator, count: int, moving: bool
) -> list[MovingObstacle]:
    """``count`` rotated superquadrics (p = 1 or 2 per axis) in a 4 m cube; moving ones
    translate and spin at random constant twists."""
    obstacles = []
    for _ in range(count):
        shape = Obstacle(
            center=np.zeros(3),
            axes=rng.uniform(0.05, 0.15, 3),
            powers=rng.integers(1, 3, 3),
            margin=1.2,
        )
        start, orientation = rng.uniform(-2.0, 2.0, 3), rng.normal(size=4)
        motion: Motion
        if moving:
            motion = ConstantVelocity(
                start=start,
                velocity=rng.normal(size=3),
                angular_velocity=rng.normal(size=3),
                orientation=orientation,
            )
        else:
            motion = Static(center=start, orientation=orientation)
        obstacles.append(MovingObstacle(shape=shape, motion=motion))
    return obstacles


def outside_point(rng: np.random.Generator, obstacles: list[Obstacle]) -> np.ndarray:
    """A random point in the cube outside every margin."""
    while True:
        x = rng.uniform(-2.5, 2.5, 3)
        if min(o.gamma(x) for o in obstacles) > 1.0:
            return x


def time_calls(
    function: Callable[..., object], arguments: list[tuple], calls: int, warmup: int
) -> np.ndarray:
    """Per-call wall times [ns] of ``function(*arguments[i % len])``."""
    for i in range(warmup):
        function(*arguments[i % len(arguments)])
    times = np.empty(calls, dtype=np.int64)
    clock = time.perf_counter_ns
    for i in range(calls):
        args = arguments[i % len(arguments)]
        start = clock()
        function(*args)
        times[i] = clock() - start
    return times


def summary(times_ns: np.ndarray) -> dict[str, float]:
    return {
        "median_us": float(np.median(times_ns) / 1e3),
        "p99_us": float(np.percentile(times_ns, 99) / 1e3),
        "calls": int(times_ns.size),
    }


def calibration_us(calls: int = 20000) -> float:
    """Median cost [us] of one multiply of two 10-element arrays."""
    a = np.ones(10)
    times = time_calls(np.multiply, [(a, a)], calls, calls // 10)
    return float(np.median(times) / 1e3)


def run(calls: int, warmup: int, points: int, batch_obstacles: int, seed: int) -> dict:
    rng = np.random.default_rng(seed)
    attractor = np.zeros(3)
    results: dict = {
        "machine": {
            "python": platform.python_version(),
            "numpy": np.__version__,
            "numba": numba.__version__,
            "processor": platform.processor() or platform.machine(),
            "calibration_us": calibration_us(),
        },
        "single": [],
        "snapshot": [],
        "pack": [],
    }
    few = max(calls // 5, 100)
    for count in OBSTACLE_COUNTS:
        for motion in ("moving", "static"):
            moving = make_moving_obstacles(rng, count, moving=motion == "moving")
            snapshots = [obstacles_at(moving, k * DT) for k in range(SNAPSHOT_TIMES)]
            queries = [outside_point(rng, obstacles) for obstacles in snapshots]
            on_snapshots = [
                (x, attractor - x, obstacles)
                for x, obstacles in zip(queries, snapshots, strict=True)
            ]
            packed = pack_obstacles(snapshots[0])
            prepacked = [(x, attractor - x, packed) for x in queries]
            first = snapshots[0][0]
            inside = [(first.center + 0.01 * first.scaled_axes(), -first.center, snapshots[0])]
            for case, arguments, n_calls in (
                ("snapshots", on_snapshots, calls),
                ("packed", prepacked, calls),
                ("inside", inside, few),
            ):
                times = time_calls(modulated_velocity, arguments, n_calls, warmup)
                results["single"].append(
                    {"n_obstacles": count, "case": f"{case} {motion}", **summary(times)}
                )
            times = time_calls(obstacles_at, [(moving, 0.5)], few, warmup // 5)
            results["snapshot"].append({"n_obstacles": count, "case": motion, **summary(times)})
            if motion == "moving":
                times = time_calls(pack_obstacles, [(snapshots[0],)], few, warmup // 5)
                results["pack"].append({"n_obstacles": count, **summary(times)})
    packed = pack_obstacles(obstacles_at(make_moving_obstacles(rng, batch_obstacles, True), 0.0))
    x = rng.uniform(-2.5, 2.5, (points, 3))
    f = attractor - x
    modulated_velocity_batch(x, f, packed)  # warm-up
    seconds = []
    for _ in range(5):
        start = time.perf_counter()
        modulated_velocity_batch(x, f, packed)
        seconds.append(time.perf_counter() - start)
    best = float(np.median(seconds))
    results["batch"] = {
        "n_obstacles": batch_obstacles,
        "points": points,
        "median_s": best,
        "points_per_s": points / best,
    }
    return results


def print_results(results: dict, base: dict | None = None) -> None:
    machine = results["machine"]
    print(
        f"python {machine['python']}, numpy {machine['numpy']}, "
        f"numba {machine.get('numba', '-')}, "
        f"calibration (10-element multiply) {machine['calibration_us']:.2f} us"
    )
    previous = {}
    if base is not None:
        previous = {(r["n_obstacles"], r["case"]): r for r in base.get("single", [])}
    print(f"{'modulated_velocity':<24}{'N':>5}{'median us':>12}{'p99 us':>10}")
    for row in results["single"]:
        line = (
            f"{row['case']:<24}{row['n_obstacles']:>5}"
            f"{row['median_us']:>12.1f}{row['p99_us']:>10.1f}"
        )
        old = previous.get((row["n_obstacles"], row["case"]))
        if old is not None:
            line += f"   x{row['median_us'] / old['median_us']:.2f} vs base"
        print(line)
    for row in results.get("snapshot", []):
        name = f"obstacles_at {row['case']}"
        print(f"{name:<24}{row['n_obstacles']:>5}{row['median_us']:>12.1f}{row['p99_us']:>10.1f}")
    for row in results["pack"]:
        name = "pack_obstacles"
        print(f"{name:<24}{row['n_obstacles']:>5}{row['median_us']:>12.1f}{row['p99_us']:>10.1f}")
    batch = results["batch"]
    print(
        f"modulated_velocity_batch: {batch['points']} points, N = {batch['n_obstacles']}: "
        f"{batch['median_s'] * 1e3:.1f} ms, {batch['points_per_s']:.3g} points/s"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=5000, help="timed calls per case")
    parser.add_argument("--warmup", type=int, default=1000, help="untimed calls first")
    parser.add_argument("--points", type=int, default=10000, help="points of the batch run")
    parser.add_argument("--batch-obstacles", type=int, default=10, help="N of the batch run")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", type=Path, help="write the results to this file")
    parser.add_argument("--compare", type=Path, help="a saved --json run to compare with")
    args = parser.parse_args(argv)
    results = run(args.calls, args.warmup, args.points, args.batch_obstacles, args.seed)
    base = json.loads(args.compare.read_text()) if args.compare else None
    print_results(results, base)
    if args.json:
        args.json.write_text(json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
