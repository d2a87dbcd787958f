"""The paper's Section VI experiment: three methods on its scenario, and its outcome.

:func:`run_paper` runs ``none``, ``ds`` and ``rwoa`` (:data:`rwoa.methods.PAPER_METHODS`)
on the paper's scenario and checks the outcome table (:func:`paper_outcome`);
:func:`sweep_paper` shifts the obstacles' starts and reports how often the outcome holds.
One method on one scenario is :mod:`rwoa.scenario_run`.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from rwoa.errors import InvalidInput
from rwoa.methods import PAPER_METHODS
from rwoa.obstacles import Motion, MotionState, MovingObstacle
from rwoa.scenario_run import as_scenario, run_scenario, scenario_params

if TYPE_CHECKING:
    from rwoa.faults import Faults
    from rwoa.sim.scenario import Scenario


def paper_outcome(methods: dict[str, dict[str, Any]]) -> dict[str, bool]:
    """The paper's Section VI outcome, checked per method on metrics dictionaries.

    none: the EE and the body collide; ds: EE clear, body collides; rwoa: no collision
    and the EE reaches the target (<= 1 cm, <= 2 degrees).
    """
    checks = {}
    if "none" in methods:
        m = methods["none"]
        checks["none"] = bool(m["ee_collision"] and m["body_collision"])
    if "ds" in methods:
        m = methods["ds"]
        checks["ds"] = bool(not m["ee_collision"] and m["body_collision"])
    if "rwoa" in methods:
        m = methods["rwoa"]
        checks["rwoa"] = bool(not m["collision"] and m["reached"])
    return checks


def method_success(methods: dict[str, dict[str, Any]]) -> dict[str, bool]:
    """For each method beyond the paper's three: collision-free (obstacles, floor,
    itself) and at the target."""
    return {
        name: bool(not m["collision"] and m["reached"])
        for name, m in methods.items()
        if name not in PAPER_METHODS
    }


def run_paper(
    out_dir: str | Path | None = None,
    scenario: Scenario | str | Path = "paper",
    simulator: str | None = None,
    methods: Sequence[str] = PAPER_METHODS,
    *,
    progress: bool | None = None,
    faults: Faults | None = None,
    replay: bool = True,
) -> dict[str, Any]:
    """Section VI: run the three methods, write ``summary.json``, each run's files under
    ``<out>/<method>/``, a side-by-side figure and (``replay``) ``replay.html``, one 3D
    replay page with the methods switchable (:mod:`rwoa.replay`). Returns the summary. ``faults``
    (default: the scenario's): see :func:`rwoa.scenario_run.run_scenario`."""
    loaded = as_scenario(scenario)
    robot = loaded.load_robot()
    results = {}
    for method in methods:
        method_dir = None if out_dir is None else Path(out_dir) / method
        results[method] = run_scenario(
            loaded,
            method,
            simulator,
            robot=robot,
            out_dir=method_dir,
            progress=progress,
            faults=faults,
            replay=False,
        )
    metrics = {name: result.metrics for name, result in results.items()}
    summary = {
        "scenario": loaded.name,
        "simulator": simulator or loaded.simulator,
        "methods": metrics,
        "outcome": paper_outcome(metrics),
        "success": method_success(metrics),
    }
    applied = faults if faults is not None else loaded.faults
    if applied is not None:
        summary["faults"] = applied.to_dict()
    if out_dir is not None:
        from rwoa.viz.plots import plot_comparison

        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        (out / "summary.json").write_text(json.dumps(summary, indent=2, allow_nan=False) + "\n")
        params = scenario_params(loaded)
        plot_comparison(
            {name: result.episode for name, result in results.items()},
            out / "comparison.png",
            d_m=params.critical_distance,
            d_i=params.influence_distance,
        )
        if replay:
            from rwoa.replay.html import write_replay
            from rwoa.replay.outputs import REPLAY_FILE

            write_replay([out / m for m in methods], out / REPLAY_FILE, names=list(methods))
    return summary


def shift_obstacles(scenario: Scenario, offsets: np.ndarray) -> Scenario:
    """A copy of ``scenario`` with obstacle k's whole motion shifted by ``offsets[k]`` [m]."""
    offsets = np.asarray(offsets, dtype=float)
    if offsets.shape != (len(scenario.obstacles), 3):
        raise InvalidInput("offsets", offsets, f"an array ({len(scenario.obstacles)}, 3)")
    shifted = tuple(
        MovingObstacle(moving.shape, _ShiftedMotion(moving.motion, offset))
        for moving, offset in zip(scenario.obstacles, offsets, strict=True)
    )
    return replace(scenario, obstacles=shifted)


class _ShiftedMotion:
    """A motion model translated by a constant offset."""

    def __init__(self, motion: Motion, offset: np.ndarray) -> None:
        self.motion, self.offset = motion, offset

    def state(self, t: float) -> MotionState:
        state = self.motion.state(t)
        return state._replace(center=state.center + self.offset)


def sweep_paper(
    scenario: Scenario | str | Path = "paper",
    simulator: str | None = None,
    *,
    offset_m: float = 0.05,
    samples: int = 3,
    seed: int | None = None,
    progress: bool = False,
    methods: Sequence[str] = PAPER_METHODS,
) -> dict[str, Any]:
    """Shift each obstacle's start by offsets in ``[-offset_m, offset_m]`` per axis
    (a grid of ``samples`` values along each obstacle's x, y, z; or ``samples`` random
    draws when ``seed`` is given) and report how often the paper's outcome holds (its
    methods among ``methods``), and how often each other method of ``methods``
    succeeds (:func:`method_success`: ``succeeded``)."""
    loaded = as_scenario(scenario)
    robot = loaded.load_robot()
    count = len(loaded.obstacles)
    if seed is None:
        values = np.linspace(-offset_m, offset_m, samples)
        cases = []
        for k in range(count):
            for axis in range(3):
                for v in values:
                    offsets = np.zeros((count, 3))
                    offsets[k, axis] = v
                    cases.append(offsets)
    else:
        rng = np.random.default_rng(seed)
        cases = [rng.uniform(-offset_m, offset_m, (count, 3)) for _ in range(samples)]
    rows: list[dict[str, Any]] = []
    held = 0
    succeeded = {m: 0 for m in methods if m not in PAPER_METHODS}
    for offsets in cases:
        shifted = shift_obstacles(loaded, offsets)
        metrics = {
            method: run_scenario(shifted, method, simulator, robot=robot, progress=progress).metrics
            for method in methods
        }
        outcome = paper_outcome(metrics)
        holds = all(outcome.values())
        held += holds
        success = method_success(metrics)
        for name, ok in success.items():
            succeeded[name] += ok
        rows.append(
            {"offsets_m": offsets.tolist(), "outcome": outcome, "holds": holds, "success": success}
        )
    return {
        "cases": len(rows),
        "held": held,
        "fraction": held / len(rows),
        "succeeded": succeeded,
        "rows": rows,
    }


__all__ = ["method_success", "paper_outcome", "run_paper", "shift_obstacles", "sweep_paper"]
