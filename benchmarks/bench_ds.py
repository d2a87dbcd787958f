"""Latency of one evaluation of a learned DS at a single 3-D point, for every learner.

    python benchmarks/bench_ds.py [--calls 20000] [--json OUT] [--compare BASE]

The demonstrations are the LASA ``--shape`` (default GShape, which makes the largest
diffeomorphic models) lifted to 3-D (z = 0.3 times the in-plane distance to the target
times the progress along the demonstration), in mm. Each learner is fitted once (the
diffeomorphic learner with its defaults and, as the worst case, with 1000 layers all wide
enough to count at every point; SEDS with K = 6), then, after ``--warmup`` untimed calls (which also
compile or load the kernels), ``--calls`` single-point calls ``model(x)`` are timed at
points along the demonstrations: median and p99 [us]. ``calibration_us`` is one tiny
numpy multiply on the same machine, to compare runs across machines and loads.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

from rwoa.ds import fit_ds
from rwoa.ds.demos import load_lasa


def lifted_demonstrations(name: str) -> tuple[list[np.ndarray], float]:
    """The LASA shape's demonstrations (T, 3) [mm] and their mean ``dt`` [s]."""
    shape = load_lasa(name)
    lifted = []
    for trajectory in shape.trajectories:
        progress = np.linspace(0.0, 1.0, len(trajectory))[:, None]
        height = 0.3 * np.linalg.norm(trajectory, axis=1, keepdims=True) * (1.0 - progress)
        lifted.append(np.concatenate([trajectory, height], axis=1))
    return lifted, float(np.mean(shape.dts))


def time_calls(model, points: np.ndarray, calls: int, warmup: int) -> dict[str, float]:
    """Median and p99 [us] of ``model(point)``, cycling through ``points`` (n, 3)."""
    for index in range(warmup):
        model(points[index % len(points)])
    samples = np.empty(calls)
    for index in range(calls):
        point = points[index % len(points)]
        start = time.perf_counter_ns()
        model(point)
        samples[index] = time.perf_counter_ns() - start
    return {
        "median_us": float(np.median(samples) / 1e3),
        "p99_us": float(np.percentile(samples, 99) / 1e3),
    }


def calibration_us(calls: int = 20000) -> float:
    """Median [us] of ``a * b`` on two (3,) arrays: the machine's small-numpy speed."""
    a, b = np.ones(3), np.ones(3)
    samples = np.empty(calls)
    for index in range(calls):
        start = time.perf_counter_ns()
        a * b
        samples[index] = time.perf_counter_ns() - start
    return float(np.median(samples) / 1e3)


def run(shape: str, calls: int, warmup: int) -> dict:
    """Fit every case and time it; returns the JSON-ready results."""
    demos, dt = lifted_demonstrations(shape)
    cases = {
        "diffeomorphic": {"method": "diffeomorphic"},
        # the worst case: 1000 layers (tolerance 0: never stop early), all of them wide
        # enough to be evaluated at every point
        "diffeomorphic_1000_wide_layers": {
            "method": "diffeomorphic",
            "targets": "chord",
            "smallest_widths": (0.3,),
            "cross_gains": (1.0,),
            "max_layers": 1000,
            "tolerance": 1e-9,
        },
        "seds": {"method": "seds", "n_components": 6},
    }
    points = np.concatenate(demos)[::37]
    results = {}
    for name, options in cases.items():
        start = time.perf_counter()
        model = fit_ds(demos, dt, **options)
        fit_seconds = time.perf_counter() - start
        results[name] = {
            **time_calls(model, points, calls, warmup),
            "fit_seconds": fit_seconds,
            "layers": model.metadata.get("layers"),
        }
    return {
        "shape": shape,
        "dimension": 3,
        "calls": calls,
        "calibration_us": calibration_us(),
        "machine": platform.processor() or platform.machine(),
        "python": sys.version.split()[0],
        "results": results,
    }


def print_results(results: dict, base: dict | None = None) -> None:
    """One line per case; with ``base``, the ratio of the medians (this run / base)."""
    print(f"3-D DS, LASA {results['shape']} lifted; calibration {results['calibration_us']:.2f} us")
    for name, row in results["results"].items():
        line = (
            f"{name:26s} median {row['median_us']:7.2f} us  p99 {row['p99_us']:7.2f} us  "
            f"fit {row['fit_seconds']:6.1f} s  layers {row['layers']}"
        )
        if base is not None and name in base["results"]:
            line += f"  x{row['median_us'] / base['results'][name]['median_us']:.2f} vs base"
        print(line)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--shape", default="GShape", help="LASA shape to lift to 3-D")
    parser.add_argument("--calls", type=int, default=20000, help="timed calls per case")
    parser.add_argument("--warmup", type=int, default=1000, help="untimed calls first")
    parser.add_argument("--json", type=Path, help="write the results to this file")
    parser.add_argument("--compare", type=Path, help="a saved --json run to compare with")
    args = parser.parse_args(argv)
    results = run(args.shape, args.calls, args.warmup)
    base = json.loads(args.compare.read_text()) if args.compare else None
    print_results(results, base)
    if args.json:
        args.json.write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
