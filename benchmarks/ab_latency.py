"""A/B of the controller step of two source trees of rwoa, interleaved in one process.

On a shared machine the step time of one `rwoa bench latency` run swings by +-50 % from
one run to the next, so two runs made minutes apart compare the machine, not the code.
This script loads both trees in one process (each copied to a temporary folder under its
own package name), builds the latency benchmark's scene with each, and alternates blocks
of steps between them (which goes first alternates too), so that both see the same
machine. Only the step is timed, as in `rwoa bench latency` (the obstacles' snapshots are
taken before it, every step). Run it with the same tree twice to see its own noise.

    python benchmarks/ab_latency.py BASE_SRC NEW_SRC [--method rwoa] [--obstacles 1,10,100]

BASE_SRC and NEW_SRC are folders that contain the ``rwoa`` package (e.g. ``src`` of two
checkouts: ``git worktree add /tmp/base <commit>``). Prints the median and p99 of each and
their ratio; ``--json FILE`` saves them.
"""

from __future__ import annotations

import argparse
import importlib
import json
import re
import shutil
import sys
import tempfile
import time
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np


def renamed_copy(source: Path, name: str, folder: Path) -> None:
    """Copy the package ``source/rwoa`` to ``folder/name`` with its imports renamed."""
    target = folder / name
    shutil.copytree(source / "rwoa", target, ignore=shutil.ignore_patterns("__pycache__"))
    patterns = (
        (re.compile(r"\brwoa\.([a-z_])"), name + r".\1"),
        (re.compile(r"from rwoa import"), f"from {name} import"),
        (re.compile(r"import rwoa\b"), f"import {name}"),
        (re.compile(r'files\("rwoa"\)'), f'files("{name}")'),
    )
    for path in target.rglob("*.py"):
        text = path.read_text()
        for pattern, replacement in patterns:
            text = pattern.sub(replacement, text)
        path.write_text(text)


def scene(package: str, method: str, count: int) -> Any:
    """A function that runs ``n`` benchmark steps of ``package`` into a list of times [us]."""
    latency: Any = importlib.import_module(f"{package}.bench.latency")
    robots: Any = importlib.import_module(f"{package}.robot")
    control: Any = importlib.import_module(f"{package}.control")
    root: ModuleType = importlib.import_module(package)
    robot = robots.load_robot("panda")
    q0 = latency._start_configuration(robot)
    ds = root.LinearDS(robot.ee_position(q0) + np.array([0.0, 0.3, -0.1]), 1.0)  # type: ignore[attr-defined]
    moving = latency.benchmark_obstacles(robot, q0, count, count)
    controller = control.make_controller(method, robot, ds)
    state = {"q": q0.copy(), "k": 0}

    def run(n: int, times: list[float]) -> None:
        for _ in range(n):
            t = state["k"] * 0.01
            state["k"] += 1
            obstacles = [m.at(t) for m in moving]
            start = time.perf_counter_ns()
            dq = controller.step(state["q"], t, obstacles, 0.01)
            times.append((time.perf_counter_ns() - start) / 1e3)
            state["q"] = np.clip(state["q"] + dq * 0.01, robot.q_lower, robot.q_upper)

    return run


def main(argv: list[str] | None = None) -> list[dict[str, float]]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("base", type=Path, help="folder holding the base rwoa package")
    parser.add_argument("new", type=Path, help="folder holding the new rwoa package")
    parser.add_argument("--method", default="rwoa", help="method name (default rwoa)")
    parser.add_argument("--obstacles", default="1,10,100", help="comma-separated counts")
    parser.add_argument("--blocks", type=int, default=20, help="timed blocks per tree")
    parser.add_argument("--block-steps", type=int, default=100, help="steps per block")
    parser.add_argument("--json", type=Path, help="write the results here")
    args = parser.parse_args(argv)
    for folder in (args.base, args.new):
        if not (folder / "rwoa" / "__init__.py").is_file():
            parser.error(f"{folder} holds no rwoa package (expected {folder}/rwoa/__init__.py)")
    counts = [int(c) for c in args.obstacles.split(",")]
    results = []
    with tempfile.TemporaryDirectory() as temporary:
        folder = Path(temporary)
        renamed_copy(args.base, "rwoa_ab_base", folder)
        renamed_copy(args.new, "rwoa_ab_new", folder)
        sys.path.insert(0, str(folder))
        for count in counts:
            base = scene("rwoa_ab_base", args.method, count)
            new = scene("rwoa_ab_new", args.method, count)
            base(200, [])  # warm-up (and the first call's compile or cache load)
            new(200, [])
            base_times: list[float] = []
            new_times: list[float] = []
            for block in range(args.blocks):  # the order alternates: the second of a
                # pair was measured up to 7 % slower, with the same tree on both sides
                pair = ((base, base_times), (new, new_times))
                for run, times in pair if block % 2 == 0 else pair[::-1]:
                    run(args.block_steps, times)
            row = {
                "obstacles": count,
                "base_median_us": float(np.median(base_times)),
                "new_median_us": float(np.median(new_times)),
                "base_p99_us": float(np.percentile(base_times, 99)),
                "new_p99_us": float(np.percentile(new_times, 99)),
            }
            row["median_ratio"] = row["new_median_us"] / row["base_median_us"]
            results.append(row)
            print(
                f"{args.method} N={count:3d}  median: base {row['base_median_us']:6.1f} "
                f"new {row['new_median_us']:6.1f} us ({(row['median_ratio'] - 1) * 100:+5.1f} %)"
                f"   p99: base {row['base_p99_us']:6.1f} new {row['new_p99_us']:6.1f} us",
                flush=True,
            )
    if args.json is not None:
        args.json.write_text(json.dumps({"method": args.method, "results": results}, indent=2))
    return results


if __name__ == "__main__":
    main()
