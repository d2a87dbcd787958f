"""Latency of the per-control-step robot evaluation (``RobotModel.evaluate``).

Scene: the Panda near its ready pose and 10 obstacles (ellipsoids, about one in five a
p = 2 superquadric), 3 of them within 0.3 m of the arm and the others farther than
0.35 m. One call = FK + EE pose and Jacobian + broad phase + exact distances + both
critical points with their Jacobians. The configuration moves along a small joint-space
loop (+-0.05 rad) so that no call repeats the previous one. Cases: the 10-obstacle scene,
its 2 nearest obstacles (the paper's setting), no obstacles (kinematics only), the
10-obstacle scene on the brute-force Pinocchio + coal path (``evaluate_exact``: one coal
query for every shape-obstacle pair, the compiled path's reference, not a hot path), and
with every near pair and its Jacobian (for APF/QP controllers).

    python benchmarks/bench_robot.py --calls 5000 --json bench_robot.json
    python benchmarks/bench_robot.py --compare old.json new.json
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import sys
import time
from collections.abc import Callable

import numpy as np

from rwoa.obstacles import Obstacle
from rwoa.robot import RobotModel, load_robot


def make_scene(
    robot: RobotModel, seed: int = 0, near: int = 3, far: int = 7, influence: float = 0.3
):
    """Obstacles with exactly ``near`` within ``influence`` of the arm at q_default."""
    rng = np.random.default_rng(seed)
    q = robot.q_default
    near_list: list[Obstacle] = []
    far_list: list[Obstacle] = []
    while len(near_list) < near or len(far_list) < far:
        powers = 2 if rng.random() < 0.2 else 1
        obstacle = Obstacle(
            center=rng.uniform([-0.6, -0.8, 0.0], [0.9, 0.8, 1.2]),
            axes=rng.uniform(0.05, 0.15, 3),
            powers=powers,
            orientation=rng.normal(size=4),
        )
        clearance = robot.clearance(q, [obstacle]).minimum
        if 0.02 < clearance < influence and len(near_list) < near:
            near_list.append(obstacle)
        elif clearance > influence + 0.05 and len(far_list) < far:
            far_list.append(obstacle)
    obstacles = near_list + far_list
    order = rng.permutation(len(obstacles))
    return [obstacles[i] for i in order]


def configurations(
    robot: RobotModel, count: int = 100, amplitude: float = 0.05
) -> list[np.ndarray]:
    phase = np.linspace(0.0, 2.0 * math.pi, count, endpoint=False)
    offsets = np.arange(1, robot.dof + 1)
    return [robot.q_default + amplitude * np.sin(p * offsets) for p in phase]


def _time(
    call: Callable[[np.ndarray], object], qs: list[np.ndarray], calls: int, warmup: int
) -> tuple[np.ndarray, np.ndarray]:
    """Per-call wall-clock and thread CPU times [us]. On a shared machine the wall-clock
    tail includes preemptions (one scheduler tick is about 4 ms); CPU time does not."""
    for i in range(warmup):
        call(qs[i % len(qs)])
    wall = np.empty(calls)
    cpu = np.empty(calls)
    clock, thread_clock = time.perf_counter_ns, time.thread_time_ns
    for i in range(calls):
        q = qs[i % len(qs)]
        start, start_cpu = clock(), thread_clock()
        call(q)
        cpu[i] = thread_clock() - start_cpu
        wall[i] = clock() - start
    return wall / 1000.0, cpu / 1000.0


def _summary(samples: tuple[np.ndarray, np.ndarray]) -> dict:
    wall, cpu = samples
    return {
        "median_us": float(np.median(wall)),
        "p99_us": float(np.percentile(wall, 99)),
        "mean_us": float(wall.mean()),
        "min_us": float(wall.min()),
        "cpu_median_us": float(np.median(cpu)),
        "cpu_p99_us": float(np.percentile(cpu, 99)),
    }


def run(calls: int, warmup: int, influence: float, seed: int) -> dict:
    robot = load_robot("panda")
    obstacles = make_scene(robot, seed=seed, influence=influence)
    qs = configurations(robot)
    nearest_two = sorted(obstacles, key=lambda o: robot.clearance(qs[0], [o]).minimum)[:2]
    results = {
        "evaluate": _summary(
            _time(lambda q: robot.evaluate(q, obstacles, influence), qs, calls, warmup)
        ),
        "evaluate_2_obstacles": _summary(
            _time(lambda q: robot.evaluate(q, nearest_two, influence), qs, calls, warmup)
        ),
        "evaluate_no_obstacles": _summary(
            _time(lambda q: robot.evaluate(q, [], influence), qs, calls, warmup)
        ),
        "evaluate_exact": _summary(  # the Pinocchio + coal path (the reference)
            _time(lambda q: robot.evaluate_exact(q, obstacles, influence), qs, calls, warmup)
        ),
        "evaluate_with_pairs": _summary(
            _time(lambda q: robot.evaluate(q, obstacles, influence, pairs=True), qs, calls, warmup)
        ),
    }
    state = robot.evaluate(qs[0], obstacles, influence, pairs=True)
    return {
        "benchmark": "robot.evaluate",
        "robot": robot.name,
        "obstacles": len(obstacles),
        "near_pairs": len(state.pairs),
        "influence_distance_m": influence,
        "calls": calls,
        "warmup": warmup,
        "python": sys.version.split()[0],
        "machine": platform.machine(),
        "processor": platform.processor(),
        "results": results,
    }


def compare(old_path: str, new_path: str) -> None:
    with open(old_path) as f:
        old = json.load(f)
    with open(new_path) as f:
        new = json.load(f)
    print(f"{'case':28s} {'old median':>11s} {'new median':>11s} {'old p99':>9s} {'new p99':>9s}")
    for case, values in new["results"].items():
        before = old["results"].get(case)
        if before is None:
            continue
        print(
            f"{case:28s} {before['median_us']:11.1f} {values['median_us']:11.1f} "
            f"{before['p99_us']:9.1f} {values['p99_us']:9.1f}"
        )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=5000, help="timed calls per case")
    parser.add_argument("--warmup", type=int, default=500, help="untimed calls first")
    parser.add_argument("--influence", type=float, default=0.3, help="influence distance [m]")
    parser.add_argument("--seed", type=int, default=0, help="scene seed")
    parser.add_argument("--json", metavar="OUT", help="write the results as JSON")
    parser.add_argument("--compare", nargs=2, metavar=("OLD", "NEW"), help="compare two runs")
    args = parser.parse_args(argv)
    if args.compare:
        compare(*args.compare)
        return 0
    report = run(args.calls, args.warmup, args.influence, args.seed)
    print(
        f"{report['robot']}: {report['obstacles']} obstacles, "
        f"{report['near_pairs']} shape pairs within {report['influence_distance_m']} m"
    )
    for case, values in report["results"].items():
        print(
            f"  {case:24s} median {values['median_us']:7.1f} us   p99 {values['p99_us']:7.1f} us"
            f"   (CPU time: median {values['cpu_median_us']:7.1f}  p99 {values['cpu_p99_us']:7.1f})"
        )
    if args.json:
        with open(args.json, "w") as f:
            json.dump(report, f, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
