"""`predictive` variants on Section VI: what limits its margin there.

`predictive` keeps the Panda's datasheet joint acceleration limits (15, 7.5, 10, 12.5,
15, 20, 20 rad/s^2; issue 12 asks for them); the paper's method does not (its command
jumps by up to 58 times joint 2's limit in one control period). By default this script
runs `predictive` with the datasheet limits and with relaxed ones, nothing else changed;
with ``--params``, with the given ``PredictiveParams`` fields instead. Each runs on:

- the paper's scenario, kinematic and MuJoCo, with exact obstacle states and with
  ``noise_m = 0.05`` (issue 13's fault case);
- the +-5 cm sweep of the obstacles' starts (kinematic; the 13 distinct cases of the 18:
  the unshifted case is counted once, not six times).

    python experiments/paper_variants.py [--params JSON ...] [--json FILE]

e.g. ``--params '{"stop_distance": 0.04}' '{"barrier_rate": 10}'``. A diagnosis, not a
figure to tune to: a robot's acceleration limits are not the controller's to change.
~1 min per variant on the 2-core machine.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from rwoa.control.avoidance.predictive import ACCELERATION_LIMITS, Predictive, PredictiveParams
from rwoa.faults import faults_from_pairs
from rwoa.methods import method as get_method
from rwoa.methods import register_method
from rwoa.paper_experiment import shift_obstacles
from rwoa.scenario_run import load, run_scenario

DATASHEET = ACCELERATION_LIMITS["panda"]
LIMITS = {
    "datasheet": DATASHEET,
    "joint 2 doubled": tuple(2 * a if i == 1 else a for i, a in enumerate(DATASHEET)),
    "all doubled": tuple(2 * a for a in DATASHEET),
}


def register(name: str, fields: dict[str, Any]) -> str:
    """Register `predictive` with these ``PredictiveParams`` fields as method ``name``."""
    base = get_method("predictive")
    params = PredictiveParams(**fields)  # checked here, before any run
    register_method(
        name,
        lambda: Predictive(params),
        modulate=base.modulate,
        safety=base.safety,
        measured_reference=base.measured_reference,
        catch_up=base.catch_up,
    )
    return name


def sweep_cases(count: int, offset_m: float = 0.05) -> list[np.ndarray]:
    """The sweep's distinct offsets (the unshifted case once)."""
    cases = [np.zeros((count, 3))]
    for k in range(count):
        for axis in range(3):
            for value in (-offset_m, offset_m):
                offsets = np.zeros((count, 3))
                offsets[k, axis] = value
                cases.append(offsets)
    return cases


def run(fields: dict[str, Any], name: str) -> dict[str, Any]:
    """The paper (both simulators, exact and noisy) and the sweep with ``fields``."""
    method = register(name, fields)
    scenario = load("paper")
    robot = scenario.load_robot()
    paper = {}
    for fault in ("exact", "noise_m=0.05"):
        faults = None if fault == "exact" else faults_from_pairs([fault])
        for sim in ("kinematic", "mujoco"):
            m = run_scenario(scenario, method, sim, robot=robot, progress=False, faults=faults)
            paper[f"{fault} {sim}"] = {
                "collision": bool(m.metrics["collision"]),
                "reached": bool(m.metrics["reached"]),
                "ee_m": m.metrics["min_ee_clearance_m"],
                "body_m": m.metrics["min_clearance_m"],
            }
    cases = sweep_cases(len(scenario.obstacles))
    failed = []
    for offsets in cases:
        shifted = shift_obstacles(scenario, offsets)
        m = run_scenario(shifted, method, "kinematic", robot=robot, progress=False).metrics
        if m["collision"] or not m["reached"]:
            failed.append({"offsets_m": offsets.tolist(), "min_clearance_m": m["min_clearance_m"]})
    return {
        "params": fields,
        "paper": paper,
        "sweep": {"cases": len(cases), "succeeded": len(cases) - len(failed), "failed": failed},
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--params", nargs="+", help="JSON objects of PredictiveParams fields")
    parser.add_argument("--json", type=Path, help="save the results here")
    args = parser.parse_args()
    if args.params:
        variants = {text: json.loads(text) for text in args.params}
    else:
        variants = {label: {"acceleration_limits": limits} for label, limits in LIMITS.items()}
    results = {}
    for index, (label, fields) in enumerate(variants.items()):
        results[label] = run(fields, f"predictive_variant_{index}")
        r = results[label]
        print(f"== {label}: {fields}")
        for case, m in r["paper"].items():
            flag = "collision" if m["collision"] else "clear"
            print(
                f"  paper {case:22s} EE {m['ee_m']:+.4f} body {m['body_m']:+.4f} m"
                f"  {flag}{'' if m['reached'] else ', not reached'}"
            )
        sweep = r["sweep"]
        print(f"  sweep {sweep['succeeded']}/{sweep['cases']} distinct cases succeed", flush=True)
    if args.json is not None:
        args.json.write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
