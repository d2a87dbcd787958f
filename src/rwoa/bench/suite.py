"""The randomized benchmark suite: seeded Panda scenarios, several methods, one table.

``run_suite(n, seed, methods, out_dir)`` draws scenarios ``0 .. n-1`` of ``seed``
(:mod:`rwoa.bench.generate`), runs every method on each in closed loop (MuJoCo by
default) on a backend (:mod:`rwoa.bench.backends`; one task per scenario: the worker
draws it and runs every method on it), and writes to ``out_dir``:

- ``results.csv``: one row per scenario x method, sorted by scenario id then method
  order, with every ``metrics.json`` field flattened (``step_time_us.median`` ->
  ``step_time_us_median``), the scenario's ``scenario_id, category, seed`` and a few
  obstacle facts first, and diagnostics after (:data:`DIAGNOSTIC_COLUMNS`);
- ``report.md``: per method the collision-free, reached and both (success) rates,
  median minimum clearance, median time to target and step times; success by
  category; the failure modes; the failures by scenario with what happened;
- ``report.json`` (the returned report without rows and scenarios), ``scenarios.json``
  (every scenario's full record) and ``scenarios/<id>.toml`` (``rwoa run`` replays one);
- ``success_rates.png`` and ``min_clearance.png``.

Timing fields (:data:`TIMING_COLUMNS`) are the only ones that differ between two runs of
the same suite, whatever the backend or the number of workers.
"""

from __future__ import annotations

import csv
import functools
import json
import math
import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from rwoa.bench.backends import Backend, default_workers, make_backend
from rwoa.bench.generate import CATEGORIES, GeneratedScenario, SuiteConfig, generate_scenario
from rwoa.errors import InvalidInput

DEFAULT_METHODS = ("none", "ds", "rwoa", "apf", "neo")

SCENARIO_COLUMNS = (
    "scenario_id",
    "category",
    "seed",
    "method",
    "simulator",
    "obstacles",
    "static_obstacles",
    "max_obstacle_speed_mps",
)
"""Columns that describe the run (``method`` is also a metrics field)."""

DIAGNOSTIC_COLUMNS = (
    "collision_time_s",
    "collision_obstacle",
    "collision_part",
    "collision_link",
    "collision_obstacle_speed_mps",
    "warning_time_s",
    "closing_speed_mps",
    "min_clearance_time_s",
    "min_clearance_obstacle",
    "joint_limit_fraction",
    "joints_at_limit",
    "final_ee_speed_mps",
    "stalled",
    "failure_mode",
    "error",
    "wall_time_s",
)
"""What happened, from the episode's log (see :func:`episode_diagnostics`):

- ``collision_*``: the first sample with clearance < 0: its time [s], the obstacle
  (1-based, as ``obstacle k`` in the scenario), the part (``ee`` / ``body``), the robot
  link, the obstacle's speed [m/s];
- ``warning_time_s``: from the last time that obstacle was farther than the controller's
  influence distance ``d_i`` to the collision [s] (the whole time before it if it never
  was); ``closing_speed_mps``: how fast the clearance fell over the 0.1 s before [m/s];
- ``min_clearance_time_s`` / ``min_clearance_obstacle``: where the minimum clearance was;
- ``joint_limit_fraction``: share of samples with a joint within 0.03 rad of a limit;
  ``joints_at_limit``: the joints (names, ``;``-separated) near a limit for >= 10% of
  the episode;
- ``final_ee_speed_mps``: mean EE speed over the last 0.5 s; ``stalled``: not reached,
  position error > tolerance and that speed < 1 cm/s;
- ``failure_mode``: a one-line class of the failure (None for a success; see
  :func:`failure_mode`); ``error``: the exception of a run that raised;
- ``wall_time_s``: wall time of the run (a timing column).
"""

TIMING_COLUMNS = ("step_time_us_median", "step_time_us_p99", "step_time_us_max", "wall_time_s")
"""Columns that depend on the machine and its load, not on the scenario."""

_JOINT_LIMIT_MARGIN_RAD = 0.03
_SHORT_WARNING_S = 0.3
_FAST_OBSTACLE_MPS = 1.0
_STALL_SPEED_MPS = 0.01


# --- one run ---------------------------------------------------------------------------
def flatten_metrics(metrics: dict[str, Any]) -> dict[str, Any]:
    """``{"step_time_us": {"median": 1.0}}`` -> ``{"step_time_us_median": 1.0}``."""
    flat: dict[str, Any] = {}
    for key, value in metrics.items():
        if isinstance(value, dict):
            for sub, item in value.items():
                flat[f"{key}_{sub}"] = item
        else:
            flat[key] = value
    return flat


def _metric_columns() -> tuple[str, ...]:
    """The flattened metrics.json fields, in METRIC_FIELDS order."""
    from rwoa.sim import METRIC_FIELDS

    nested = {"step_time_us": ("median", "p99", "max")}
    columns: list[str] = []
    for name in METRIC_FIELDS:
        columns += [f"{name}_{sub}" for sub in nested[name]] if name in nested else [name]
    return tuple(columns)


def result_columns() -> tuple[str, ...]:
    """Every column of ``results.csv``, in order."""
    metrics = tuple(c for c in _metric_columns() if c not in SCENARIO_COLUMNS)
    return SCENARIO_COLUMNS + metrics + DIAGNOSTIC_COLUMNS


def _obstacle_speed(moving, t: float) -> float:
    return float(np.linalg.norm(moving.at(t).linear_velocity))


def episode_diagnostics(robot, episode, influence_distance: float) -> dict[str, Any]:
    """The diagnostic columns of one episode (see :data:`DIAGNOSTIC_COLUMNS`)."""
    from rwoa.sim import Tolerances

    physics = episode.physics
    t = np.asarray(physics.t)  # (T,)
    q = np.asarray(physics.q)  # (T, n)
    measured = (c for c in DIAGNOSTIC_COLUMNS if c not in ("failure_mode", "error", "wall_time_s"))
    out: dict[str, Any] = dict.fromkeys(measured)
    clearance = np.asarray(physics.clearance)  # (T, N)
    obstacles = episode.setup.obstacles
    if clearance.size:
        overall = clearance.min(axis=1)  # (T,)
        k_min = int(np.argmin(overall))
        out["min_clearance_time_s"] = float(t[k_min])
        out["min_clearance_obstacle"] = int(np.argmin(clearance[k_min])) + 1
        hits = np.flatnonzero(overall < 0.0)
        if hits.size:
            k = int(hits[0])
            j = int(np.argmin(clearance[k]))
            ee_k, body_k = float(physics.ee_clearance[k, j]), float(physics.body_clearance[k, j])
            part = "ee" if ee_k <= body_k else "body"
            closest = robot.closest_pairs(q[k], [obstacles[j].at(float(t[k]))], 1, portion=part)
            far = np.flatnonzero(clearance[:k, j] > influence_distance)
            k_before = int(np.searchsorted(t, t[k] - 0.1))
            elapsed = float(t[k] - t[k_before])
            out.update(
                collision_time_s=float(t[k]),
                collision_obstacle=j + 1,
                collision_part=part,
                collision_link=closest[0].link if closest else None,
                collision_obstacle_speed_mps=_obstacle_speed(obstacles[j], float(t[k])),
                warning_time_s=float(t[k] - (t[far[-1]] if far.size else 0.0)),
                closing_speed_mps=(
                    float((clearance[k_before, j] - clearance[k, j]) / elapsed)
                    if elapsed > 0
                    else None
                ),
            )
    lower = np.asarray(robot.q_lower, dtype=float)
    upper = np.asarray(robot.q_upper, dtype=float)
    near = (q - lower < _JOINT_LIMIT_MARGIN_RAD) | (upper - q < _JOINT_LIMIT_MARGIN_RAD)  # (T, n)
    out["joint_limit_fraction"] = float(near.any(axis=1).mean())
    joints = np.flatnonzero(near.mean(axis=0) >= 0.1)
    out["joints_at_limit"] = ";".join(robot.joint_names[j] for j in joints) or None
    ee = np.asarray(episode.ee_position)  # (T, 3)
    k_tail = int(np.searchsorted(t, t[-1] - 0.5))
    span = float(t[-1] - t[k_tail])
    tail_length = float(np.sum(np.linalg.norm(np.diff(ee[k_tail:], axis=0), axis=-1)))
    out["final_ee_speed_mps"] = tail_length / span if span > 0 else 0.0
    target = episode.setup.target_position
    error = None if target is None else float(np.linalg.norm(ee[-1] - target))
    out["stalled"] = bool(
        error is not None
        and error > Tolerances().position_m
        and out["final_ee_speed_mps"] < _STALL_SPEED_MPS
    )
    return out


def failure_mode(row: dict[str, Any]) -> str:
    """A one-line class of what went wrong in a row ("" for a success)."""
    from rwoa.sim import Tolerances

    if row.get("error"):
        return "error"
    if row.get("collision"):
        who = "EE" if row.get("collision_part") == "ee" else "body"
        speed = row.get("collision_obstacle_speed_mps") or 0.0
        if speed == 0.0:
            what = "a static obstacle"
        else:
            what = "a fast (>= 1 m/s)" if speed >= _FAST_OBSTACLE_MPS else "a slow (< 1 m/s)"
            what += " obstacle"
        warning = row.get("warning_time_s")
        short = warning is not None and warning < _SHORT_WARNING_S
        return f"{who} hit by {what}" + (f" with < {_SHORT_WARNING_S} s warning" if short else "")
    if row.get("reached"):
        return ""
    tolerance = Tolerances().position_m
    position_error = row.get("final_position_error_m")
    if position_error is not None and position_error <= tolerance:
        return "orientation not reached"
    limits = (row.get("joint_limit_fraction") or 0.0) >= 0.5
    if row.get("stalled"):
        return "EE stalls at joint limits" if limits else "EE stalls (local minimum)"
    return "EE still moving at the end (too slow)"


@dataclass(frozen=True)
class SuiteTask:
    """One scenario of the suite: draw it, run every method on it."""

    seed: int
    index: int
    config: SuiteConfig
    methods: tuple[str, ...]
    simulator: str


class ScenarioResult(NamedTuple):
    """What a worker sends back for one scenario."""

    scenario: GeneratedScenario
    rows: list[dict[str, Any]]  # one per method, in method order


def _scenario_columns(scenario: GeneratedScenario, method: str, simulator: str) -> dict:
    return {
        "scenario_id": scenario.scenario_id,
        "category": scenario.category,
        "seed": scenario.seed,
        "method": method,
        "simulator": simulator,
        "obstacles": scenario.obstacle_count,
        "static_obstacles": scenario.static_count,
        "max_obstacle_speed_mps": scenario.max_speed_mps,
    }


def run_method(robot, scenario: GeneratedScenario, method: str, simulator: str) -> dict:
    """One row of ``results.csv``: ``method`` on ``scenario``. An exception inside the
    run is recorded in the ``error`` column (the suite goes on)."""
    from rwoa.experiments import run_scenario, scenario_params

    row = dict.fromkeys(result_columns())
    row.update(_scenario_columns(scenario, method, simulator))
    start = time.perf_counter()
    try:
        parsed = scenario.to_scenario(simulator)
        result = run_scenario(parsed, method, simulator, robot=robot, progress=False, plots=False)
        row.update(flatten_metrics(result.metrics))
        distance = scenario_params(parsed).influence_distance
        row.update(episode_diagnostics(robot, result.episode, distance))
    except Exception as exc:  # recorded, not hidden: the row carries the error
        row["error"] = f"{type(exc).__name__}: {exc}"
    row["method"] = method
    row["failure_mode"] = failure_mode(row) or None
    row["wall_time_s"] = time.perf_counter() - start
    return row


def run_suite_task(robot, task: SuiteTask) -> ScenarioResult:
    """Worker body: draw scenario ``task.index`` and run every method on it."""
    scenario = generate_scenario(robot, task.seed, task.index, task.config)
    rows = [run_method(robot, scenario, method, task.simulator) for method in task.methods]
    return ScenarioResult(scenario, rows)


def _load_robot(name: str):
    from rwoa.robot import load_robot

    return load_robot(name)


# --- the suite ----------------------------------------------------------------------------
def _check_methods(methods: Sequence[str]) -> tuple[str, ...]:
    from rwoa.control import ALL_METHODS

    if isinstance(methods, str):
        methods = [m.strip() for m in methods.split(",") if m.strip()]
    methods = tuple(methods)
    if not methods or len(set(methods)) != len(methods):
        raise InvalidInput("methods", methods, f"distinct names among {list(ALL_METHODS)}")
    for method in methods:
        if method not in ALL_METHODS:
            raise InvalidInput("methods", method, f"one of {list(ALL_METHODS)}")
    return methods


def run_suite(
    n_scenarios: int,
    seed: int = 0,
    methods: Sequence[str] = DEFAULT_METHODS,
    out_dir: str | Path | None = None,
    *,
    backend: str | Backend = "local",
    workers: int | None = None,
    simulator: str = "mujoco",
    progress: bool = True,
    config: SuiteConfig | None = None,
    quick: bool = False,
) -> dict[str, Any]:
    """Run the randomized suite (see the module notes) and return its report.

    Args:
        n_scenarios: Number of scenarios (ids ``s0000 ..``).
        seed: Suite seed: the same seed gives the same scenarios everywhere.
        methods: Controller names (``make_controller``), in report order.
        out_dir: Where to write the files (None: write nothing).
        backend: ``"local"`` (processes), ``"ray"``, or a :class:`Backend`.
        workers: Parallel workers (None: every CPU; Ray: the cluster's CPUs).
        simulator: ``"mujoco"`` or ``"kinematic"``.
        progress: Show a progress bar (one step per scenario).
        config: How scenarios are drawn and run (default :class:`SuiteConfig`).
        quick: Use ``SuiteConfig.quick()`` (3 s episodes, for CI); not with ``config``.

    Returns:
        The report: ``summary`` (per method), ``by_category``, ``failure_modes``,
        ``failures``, ``scenario_stats``, run facts (``wall_time_s``, ...), ``files``,
        ``rows`` (the results.csv rows) and ``scenarios`` (their full records).
    """
    if isinstance(n_scenarios, bool) or int(n_scenarios) != n_scenarios or n_scenarios < 1:
        raise InvalidInput("n_scenarios", n_scenarios, "an integer >= 1")
    if isinstance(seed, bool) or int(seed) != seed or seed < 0:
        raise InvalidInput("seed", seed, "an integer >= 0")
    if simulator not in ("mujoco", "kinematic"):
        raise InvalidInput("simulator", simulator, "'mujoco' or 'kinematic'")
    if config is not None and quick:
        raise InvalidInput("quick", quick, "False when a config is given")
    config = config if config is not None else (SuiteConfig.quick() if quick else SuiteConfig())
    methods = _check_methods(methods)
    runner = make_backend(backend, workers) if isinstance(backend, str) else backend
    tasks = [SuiteTask(int(seed), i, config, methods, simulator) for i in range(int(n_scenarios))]
    start = time.perf_counter()
    results = runner.map(
        functools.partial(_load_robot, config.robot),
        run_suite_task,
        tasks,
        progress=progress,
        description=f"suite ({len(tasks)} scenarios x {len(methods)} methods)",
    )
    wall_time = time.perf_counter() - start
    rows = sort_rows([row for result in results for row in result.rows], methods)
    scenarios = [result.scenario for result in results]
    report = summarize(rows, methods)
    report.update(
        n_scenarios=int(n_scenarios),
        seed=int(seed),
        methods=list(methods),
        simulator=simulator,
        backend=runner.name,
        workers=getattr(runner, "workers", None) or default_workers(),
        wall_time_s=wall_time,
        episode_time_s=float(sum(row["wall_time_s"] for row in rows)),
        config=config.to_dict(),
        scenario_stats=scenario_stats(scenarios),
        files={},
    )
    if out_dir is not None:
        report["files"] = write_suite(out_dir, report, rows, scenarios)
    report["rows"] = rows
    report["scenarios"] = [s.to_dict() for s in scenarios]
    return report


def sort_rows(rows: list[dict[str, Any]], methods: Sequence[str]) -> list[dict[str, Any]]:
    """Rows sorted by scenario id, then by the order of ``methods``."""
    order = {method: k for k, method in enumerate(methods)}
    return sorted(rows, key=lambda row: (row["scenario_id"], order.get(row["method"], 0)))


def comparable(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Rows without the timing columns (what two runs of one suite agree on)."""
    return [{k: v for k, v in row.items() if k not in TIMING_COLUMNS} for row in rows]


# --- summary ----------------------------------------------------------------------------------
def _median(values) -> float | None:
    values = [v for v in values if v is not None]
    return float(np.median(values)) if values else None


def _percent(flags) -> float | None:
    flags = list(flags)
    return 100.0 * sum(bool(f) for f in flags) / len(flags) if flags else None


def is_success(row: dict[str, Any]) -> bool:
    """Collision-free and reached, without an error."""
    return not row.get("error") and not row.get("collision") and bool(row.get("reached"))


def summarize(rows: list[dict[str, Any]], methods: Sequence[str]) -> dict[str, Any]:
    """Per-method rates and medians, success by category, failure modes and failures."""
    summary, by_category, modes, failures = {}, {}, {}, {}
    for method in methods:
        mine = [row for row in rows if row["method"] == method]
        ran = [row for row in mine if not row.get("error")]
        summary[method] = {
            "runs": len(mine),
            "errors": len(mine) - len(ran),
            "collision_free_pct": _percent(not r.get("collision") for r in ran),
            "reached_pct": _percent(r.get("reached") for r in ran),
            "success_pct": _percent(is_success(r) for r in mine),
            "ee_collision_pct": _percent(r.get("ee_collision") for r in ran),
            "body_collision_pct": _percent(r.get("body_collision") for r in ran),
            "median_min_clearance_m": _median(r.get("min_clearance_m") for r in ran),
            "median_time_to_target_s": _median(r.get("time_to_target_s") for r in ran),
            "median_step_time_us": _median(r.get("step_time_us_median") for r in ran),
            "p99_step_time_us": _median(r.get("step_time_us_p99") for r in ran),
            "max_p99_step_time_us": max(
                (r["step_time_us_p99"] for r in ran if r.get("step_time_us_p99") is not None),
                default=None,
            ),
        }
        by_category[method] = {
            category: {
                "runs": sum(r["category"] == category for r in mine),
                "success_pct": _percent(is_success(r) for r in mine if r["category"] == category),
            }
            for category in CATEGORIES
        }
        counted = Counter(r["failure_mode"] for r in mine if r["failure_mode"])
        modes[method] = [
            {
                "mode": mode,
                "count": count,
                "scenarios": [r["scenario_id"] for r in mine if r["failure_mode"] == mode],
            }
            for mode, count in sorted(counted.items(), key=lambda item: (-item[1], item[0]))
        ]
        failures[method] = [_failure_record(r) for r in mine if not is_success(r)]
    solved = {}
    for method in methods:
        won = {r["scenario_id"] for r in rows if r["method"] != method and is_success(r)}
        solved[method] = sorted(
            f["scenario_id"] for f in failures[method] if f["scenario_id"] in won
        )
    return {
        "summary": summary,
        "by_category": by_category,
        "failure_modes": modes,
        "failures": failures,
        "solved_by_others": solved,
    }


_FAILURE_FIELDS = (
    "scenario_id",
    "category",
    "failure_mode",
    "ee_collision",
    "body_collision",
    "min_clearance_m",
    "reached",
    "final_position_error_m",
    "collision_time_s",
    "collision_obstacle",
    "collision_part",
    "collision_link",
    "collision_obstacle_speed_mps",
    "warning_time_s",
    "joint_limit_fraction",
    "joints_at_limit",
    "error",
)


def _failure_record(row: dict[str, Any]) -> dict[str, Any]:
    record = {key: row.get(key) for key in _FAILURE_FIELDS}
    record["what"] = describe_failure(row)
    return record


def describe_failure(row: dict[str, Any]) -> str:
    """What happened in a failed run, in words."""
    if row.get("error"):
        return f"error: {row['error']}"
    words = []
    if row.get("collision"):
        parts = [p for p, flag in (("EE", "ee_collision"), ("body", "body_collision")) if row[flag]]
        speed = row.get("collision_obstacle_speed_mps")
        moving = "static" if not speed else f"{speed:.2f} m/s"
        words.append(
            f"{' and '.join(parts)} collision; first at t={row['collision_time_s']:.2f} s "
            f"({row['collision_link']}) with obstacle {row['collision_obstacle']} ({moving}), "
            f"warning {row['warning_time_s']:.2f} s"
        )
    else:
        words.append("no collision")
    if row.get("reached"):
        words.append("reached")
    else:
        error = row.get("final_position_error_m")
        words.append(
            "not reached"
            + (f" (final error {error:.3f} m)" if error is not None else "")
            + (", stalled" if row.get("stalled") else "")
        )
    if row.get("joints_at_limit"):
        words.append(f"{row['joints_at_limit'].replace(';', ', ')} at a limit")
    return "; ".join(words)


def scenario_stats(scenarios: Sequence[GeneratedScenario]) -> dict[str, Any]:
    """Counts over the scenarios: categories, obstacles, static ones, parts, speeds."""
    crossings = [c for s in scenarios for c in s.crossings]
    speeds = [c.speed_mps for c in crossings if not c.static]
    rejected: Counter = Counter()
    for s in scenarios:
        rejected.update(s.rejected)
    return {
        "scenarios": len(scenarios),
        "categories": {c: sum(s.category == c for s in scenarios) for c in CATEGORIES},
        "obstacles": len(crossings),
        "static_obstacles": sum(c.static for c in crossings),
        "aimed_at": dict(sorted(Counter(c.part for c in crossings).items())),
        "speed_mps": {
            "min": min(speeds, default=None),
            "median": _median(speeds),
            "max": max(speeds, default=None),
        },
        "rejected_draws": dict(sorted(rejected.items())),
    }


# --- files ------------------------------------------------------------------------------------
def _csv_value(value) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ""
    return str(value)


def write_results_csv(path: str | Path, rows: list[dict[str, Any]]) -> Path:
    """Write rows with :func:`result_columns` (None as an empty cell; floats exact)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    columns = result_columns()
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(columns)
        for row in rows:
            writer.writerow([_csv_value(row.get(c)) for c in columns])
    return path


def _parse_cell(text: str):
    if text == "":
        return None
    if text in ("True", "False"):
        return text == "True"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def read_results_csv(path: str | Path) -> list[dict[str, Any]]:
    """Rows of a ``results.csv`` with values typed back (bool, int, float, str, None)."""
    with Path(path).open(newline="") as handle:
        return [
            {key: _parse_cell(value) for key, value in row.items()}
            for row in csv.DictReader(handle)
        ]


def _fmt(value, digits: int = 1) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return str(value)


def report_markdown(report: dict[str, Any]) -> str:
    """The text of ``report.md``."""
    config = report["config"]
    stats = report["scenario_stats"]
    lines = [
        "# rwoa bench suite",
        "",
        f"{report['n_scenarios']} scenarios (seed {report['seed']}), methods "
        f"{', '.join(report['methods'])}; simulator {report['simulator']}, "
        f"{config['duration_s']:g} s episodes, control {config['control_rate_hz']:g} Hz, "
        f"physics {config['physics_rate_hz']:g} Hz, linear DS gain {config['ds_gain']:g} 1/s.",
        f"Backend {report['backend']} with {report['workers']} workers: wall time "
        f"{report['wall_time_s']:.1f} s ({report['episode_time_s']:.1f} s of episodes).",
        "",
        f"Scenarios: {stats['categories']} by category; {stats['obstacles']} obstacles "
        f"({stats['static_obstacles']} static), aimed at {stats['aimed_at']}; moving speeds "
        f"{_fmt(stats['speed_mps']['min'], 2)}-{_fmt(stats['speed_mps']['max'], 2)} m/s "
        f"(median {_fmt(stats['speed_mps']['median'], 2)}).",
        "",
        "## Results per method",
        "",
        "| method | runs | collision-free % | reached % | both % | EE collision % | "
        "body collision % | median min clearance [m] | median time to target [s] | "
        "median step [us] | p99 step [us] |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for method, s in report["summary"].items():
        lines.append(
            f"| {method} | {s['runs']} | {_fmt(s['collision_free_pct'])} | "
            f"{_fmt(s['reached_pct'])} | {_fmt(s['success_pct'])} | "
            f"{_fmt(s['ee_collision_pct'])} | {_fmt(s['body_collision_pct'])} | "
            f"{_fmt(s['median_min_clearance_m'], 3)} | {_fmt(s['median_time_to_target_s'], 2)} | "
            f"{_fmt(s['median_step_time_us'], 0)} | {_fmt(s['p99_step_time_us'], 0)} |"
        )
    lines += [
        "",
        "Clearance: signed distance robot-obstacle (true shapes, no margin), minimum over the "
        "episode. Time to target: over the runs that reached it (1 cm, 2 degrees). p99 step: "
        "median over runs of each run's 99th percentile of the controller step time "
        "(the largest is in report.json). Errors count as failures.",
        "",
        "## Success (collision-free and reached) by category",
        "",
        "| method | " + " | ".join(CATEGORIES) + " |",
        "|---|" + "---|" * len(CATEGORIES),
    ]
    for method, categories in report["by_category"].items():
        cells = [
            f"{_fmt(categories[c]['success_pct'])} % (n={categories[c]['runs']})"
            for c in CATEGORIES
        ]
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "## Failure modes",
        "",
        "| method | mode | count | scenarios |",
        "|---|---|---|---|",
    ]
    for method, modes in report["failure_modes"].items():
        for entry in modes:
            ids = ", ".join(entry["scenarios"][:12]) + (", ..." if entry["count"] > 12 else "")
            lines.append(f"| {method} | {entry['mode']} | {entry['count']} | {ids} |")
    lines += [
        "",
        "## Failures another method avoided",
        "",
        "Scenarios a method failed that at least one other method completed "
        "(collision-free and reached): evidence the scenario can be solved.",
        "",
    ]
    for method, ids in report["solved_by_others"].items():
        lines.append(f"- {method}: {', '.join(ids) if ids else 'none'}")
    lines += ["", "## Failures by method"]
    for method, failures in report["failures"].items():
        lines += [
            "",
            f"### {method}: {len(failures)} of {report['summary'][method]['runs']} runs",
            "",
        ]
        if not failures:
            lines.append("None.")
            continue
        lines += [
            "| scenario | category | what happened | min clearance [m] |",
            "|---|---|---|---|",
        ]
        for f in failures:
            lines.append(
                f"| {f['scenario_id']} | {f['category']} | {f['what']} | "
                f"{_fmt(f['min_clearance_m'], 3)} |"
            )
    lines += [
        "",
        "Replay one: `rwoa run scenarios/<id>.toml --method <method> --out DIR` "
        f"(add `--sim {report['simulator']}`).",
    ]
    return "\n".join(lines) + "\n"


def plot_suite(report: dict[str, Any], rows: list[dict[str, Any]], out_dir: Path) -> list[Path]:
    """``success_rates.png`` (grouped bars) and ``min_clearance.png`` (box per method)."""
    from matplotlib.figure import Figure

    methods = list(report["summary"])
    paths = []
    figure = Figure(figsize=(7, 4), layout="constrained")
    ax = figure.subplots()
    keys = (
        ("collision_free_pct", "collision-free"),
        ("reached_pct", "reached"),
        ("success_pct", "both"),
    )
    width = 0.8 / len(keys)
    x = np.arange(len(methods))
    for k, (key, label) in enumerate(keys):
        values = [report["summary"][m][key] or 0.0 for m in methods]
        ax.bar(x + (k - (len(keys) - 1) / 2) * width, values, width, label=label)
    ax.set_xticks(x, methods)
    ax.set_ylim(0, 100)
    ax.set_ylabel("% of scenarios")
    ax.set_title(f"{report['n_scenarios']} random scenarios (seed {report['seed']})")
    ax.legend()
    ax.grid(True, axis="y", alpha=0.3)
    paths.append(out_dir / "success_rates.png")
    figure.savefig(paths[-1], dpi=100)

    figure = Figure(figsize=(7, 4), layout="constrained")
    ax = figure.subplots()
    data = [
        [
            r["min_clearance_m"]
            for r in rows
            if r["method"] == m and r["min_clearance_m"] is not None
        ]
        for m in methods
    ]
    ax.boxplot([d if d else [np.nan] for d in data], tick_labels=methods)
    ax.axhline(0.0, color="red", linewidth=1, label="contact")
    ax.set_ylabel("minimum clearance [m]")
    ax.set_title("minimum robot-obstacle clearance per run")
    ax.legend()
    ax.grid(True, axis="y", alpha=0.3)
    paths.append(out_dir / "min_clearance.png")
    figure.savefig(paths[-1], dpi=100)
    return paths


def write_suite(
    out_dir: str | Path,
    report: dict[str, Any],
    rows: list[dict[str, Any]],
    scenarios: Sequence[GeneratedScenario],
) -> dict[str, Any]:
    """Write every file of the suite into ``out_dir``; return their paths by name."""
    out = Path(out_dir)
    (out / "scenarios").mkdir(parents=True, exist_ok=True)
    files: dict[str, Any] = {"results_csv": str(write_results_csv(out / "results.csv", rows))}
    for scenario in scenarios:
        (out / "scenarios" / f"{scenario.scenario_id}.toml").write_text(scenario.to_toml())
    files["scenario_tomls"] = str(out / "scenarios")
    path = out / "scenarios.json"
    path.write_text(json.dumps([s.to_dict() for s in scenarios], indent=1) + "\n")
    files["scenarios_json"] = str(path)
    plots = plot_suite(report, rows, out)
    files["plots"] = [str(p) for p in plots]
    files["report_md"] = str(out / "report.md")
    files["report_json"] = str(out / "report.json")
    report_with_files = dict(report, files=files)
    (out / "report.md").write_text(report_markdown(report_with_files))
    (out / "report.json").write_text(json.dumps(report_with_files, indent=2) + "\n")
    return files


def print_report(report: dict[str, Any]) -> None:
    """The per-method table, the top failure modes and where the files are."""
    print(
        f"{report['n_scenarios']} scenarios x {len(report['methods'])} methods "
        f"({report['simulator']}, {report['backend']} backend, {report['workers']} workers) "
        f"in {report['wall_time_s']:.1f} s"
    )
    header = (
        f"{'method':<7} {'coll.-free %':>12} {'reached %':>10} {'both %':>7} "
        f"{'min clear. m':>12} {'t target s':>10} {'p99 step us':>11}"
    )
    print(header)
    for method, s in report["summary"].items():
        print(
            f"{method:<7} {_fmt(s['collision_free_pct']):>12} {_fmt(s['reached_pct']):>10} "
            f"{_fmt(s['success_pct']):>7} {_fmt(s['median_min_clearance_m'], 3):>12} "
            f"{_fmt(s['median_time_to_target_s'], 2):>10} {_fmt(s['p99_step_time_us'], 0):>11}"
        )
    for method, modes in report["failure_modes"].items():
        if modes:
            top = "; ".join(f"{m['mode']} ({m['count']})" for m in modes[:3])
            print(f"{method} failures: {top}")
    files = report.get("files") or {}
    if files:
        print(f"wrote {files['results_csv']}, {files['report_md']} and plots")


__all__ = [
    "DEFAULT_METHODS",
    "DIAGNOSTIC_COLUMNS",
    "SCENARIO_COLUMNS",
    "TIMING_COLUMNS",
    "ScenarioResult",
    "SuiteTask",
    "comparable",
    "describe_failure",
    "episode_diagnostics",
    "failure_mode",
    "flatten_metrics",
    "is_success",
    "print_report",
    "read_results_csv",
    "report_markdown",
    "result_columns",
    "run_method",
    "run_suite",
    "run_suite_task",
    "scenario_stats",
    "sort_rows",
    "summarize",
    "write_results_csv",
    "write_suite",
]
