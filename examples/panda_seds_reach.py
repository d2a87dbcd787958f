"""Learn the Panda reaching DS of the ``seds_reach`` scenario, then run the scenario with it.

Demonstrations: five curved reaches (over an arc in z) from starts around the paper
scenario's start to its target, 2 s each at 100 Hz. The learner is ``--method`` (default
:data:`rwoa.ds.DEFAULT_METHOD`, the diffeomorphic learner; ``seds`` for SEDS). The model
is written to ``--out`` as ``panda_reach_seds.npz`` (the scenario's model file name) and
the scenario runs with it; ``--write`` overwrites the shipped model instead (the shipped
one is SEDS: ``--method seds --write`` regenerates it).

    python examples/panda_seds_reach.py --headless --out /tmp/seds_reach
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import numpy as np

from rwoa.ds import DEFAULT_METHOD, METHODS, fit_ds
from rwoa.scenario_run import load, run_scenario

TARGET = np.array([0.399, 0.6, 0.295])
START = np.array([0.399, 0.0, 0.345])
SHIPPED = Path(__file__).resolve().parents[1] / "src/rwoa/scenarios/models/panda_reach_seds.npz"


def demonstrations(count: int = 5, seed: int = 0, dt: float = 0.01) -> list[np.ndarray]:
    """Curved reaches: straight in x-y, an arc of 10-16 cm in z, smooth timing."""
    rng = np.random.default_rng(seed)
    s = np.linspace(0.0, 1.0, int(round(2.0 / dt)) + 1)
    phase = s**2 * (3 - 2 * s)  # smoothstep: starts and ends at rest
    paths = []
    for _ in range(count):
        start = START + rng.uniform(-0.04, 0.04, 3)
        lift = rng.uniform(0.10, 0.16)
        path = start + (TARGET - start) * phase[:, None]
        path[:, 2] += lift * np.sin(np.pi * phase)
        paths.append(path)
    return paths


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--headless", action="store_true", help="no windows (always true)")
    parser.add_argument("--out", default="seds_reach_out", help="output directory")
    parser.add_argument("--write", action="store_true", help="overwrite the shipped model")
    parser.add_argument("--method", choices=METHODS, default=DEFAULT_METHOD, help="learner")
    parser.add_argument("--components", type=int, default=3, help="SEDS: Gaussians K")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    options = {"n_components": args.components, "seed": 0} if args.method == "seds" else {}
    model = fit_ds(demonstrations(), 0.01, args.method, **options)
    path = model.save(SHIPPED if args.write else out / "panda_reach_seds.npz")
    scenario = dataclasses.replace(load("seds_reach"), ds_model=path)
    result = run_scenario(scenario, "rwoa", "kinematic", out_dir=out, progress=False)
    summary = {k: result.metrics[k] for k in ("collision", "reached", "min_clearance_m")}
    summary["model"] = str(path)
    summary["method"] = args.method
    print(json.dumps(summary, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
