"""The suite's oracle, part 4: its files and its section of the suite's ``report.md``.

- ``oracle.csv``: one row per scenario, :data:`ORACLE_COLUMNS` (None as an empty cell);
- ``oracle.json``: the run (``n_scenarios, seed, feasible, params, config, backend,
  workers, wall_time_s``) and the same rows;
- :func:`compare_methods`: per method, success on the oracle-feasible subset and, for each
  failure, whether the oracle solved the scenario and how; :func:`oracle_markdown` renders
  it (``rwoa bench suite --oracle`` puts it in ``report.md``).

This module imports neither the suite nor its report (they call it).
"""

from __future__ import annotations

import csv
import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from rwoa.bench.oracle_verify import HOW_FIELDS

ORACLE_COLUMNS = (
    "scenario_id",
    "category",
    "label",
    "found_time_s",
    "wall_time_s",
    "budget_s",
    "starts_tried",
    "evaluations",
    "candidates",
    "start",
    "min_clearance_m",
    "time_to_target_s",
    "max_velocity_ratio",
    "max_acceleration_ratio",
    *HOW_FIELDS,
    "refusals",
)
"""The columns of ``oracle.csv``, in order."""

_FLAGS = (("off_path", "EE off path"), ("retreat", "retreat"), ("wait", "wait"))


def _cell(value: Any) -> str:
    return "" if value is None else repr(value) if isinstance(value, float) else str(value)


def write_oracle(out_dir: str | Path, report: dict[str, Any]) -> dict[str, str]:
    """Write ``oracle.csv`` and ``oracle.json`` into ``out_dir``; their paths by name."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    csv_path = out / "oracle.csv"
    with csv_path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(ORACLE_COLUMNS)
        for row in report["rows"]:
            writer.writerow([_cell(row.get(c)) for c in ORACLE_COLUMNS])
    json_path = out / "oracle.json"
    files = {"oracle_csv": str(csv_path), "oracle_json": str(json_path)}
    json_path.write_text(json.dumps(dict(report, files=files), indent=2) + "\n")
    return files


def how_text(row: dict[str, Any]) -> str:
    """How the oracle's solution avoided, in words (from its how-fields)."""
    if row.get("label") != "feasible":
        return "-"
    parts = [name for key, name in _FLAGS if row.get(key)]
    if row.get("elbow_swing"):
        parts.append(f"elbow swing {row['elbow_displacement_m']:.2f} m")
    deviation = f"EE {row['ee_path_deviation_m']:.2f} m off the straight path"
    return ", ".join(parts + [deviation])


def compare_methods(
    oracle_rows: Sequence[dict[str, Any]],
    suite_rows: Sequence[dict[str, Any]],
    methods: Sequence[str],
    is_success: Callable[[dict[str, Any]], bool],
) -> dict[str, Any]:
    """Per method: runs and successes on the oracle-feasible scenarios, and each failure
    with the oracle's label and how it solved the scenario (``is_success``: the suite's
    success test of a results row)."""
    by_id = {row["scenario_id"]: row for row in oracle_rows}
    feasible = {sid for sid, row in by_id.items() if row["label"] == "feasible"}
    methods_out: dict[str, Any] = {}
    for method in methods:
        mine = [row for row in suite_rows if row["method"] == method]
        on_feasible = [row for row in mine if row["scenario_id"] in feasible]
        failures = []
        for row in mine:
            if is_success(row):
                continue
            oracle = by_id.get(row["scenario_id"], {})
            failures.append(
                {
                    "scenario_id": row["scenario_id"],
                    "oracle": oracle.get("label", "not run"),
                    "how": how_text(oracle),
                }
            )
        successes = sum(is_success(row) for row in on_feasible)
        methods_out[method] = {
            "feasible_runs": len(on_feasible),
            "feasible_successes": successes,
            "feasible_success_pct": 100.0 * successes / len(on_feasible) if on_feasible else None,
            "failures": failures,
        }
    return {
        "n_scenarios": len(by_id),
        "feasible": len(feasible),
        "methods": methods_out,
    }


def oracle_markdown(oracle: dict[str, Any]) -> list[str]:
    """The ``report.md`` lines of the oracle section (``oracle``: the suite report's
    ``oracle`` entry, :func:`rwoa.bench.oracle_run.run_oracle`'s report with
    ``comparison`` from :func:`compare_methods`)."""
    comparison = oracle["comparison"]
    params = oracle["params"]
    lines = [
        "",
        "## Oracle",
        "",
        f"Offline search with full knowledge of the obstacles' motion (docs/oracle.md): "
        f"{comparison['feasible']} of {comparison['n_scenarios']} scenarios proved feasible "
        f"by a trajectory replayed at physics rate (collision-free with >= "
        f"{params['verify_margin_m']:g} m, reached, within position, velocity and "
        f"acceleration limits); the others are unknown (not found within "
        f"{params['budget_s']:g} s, which proves nothing). Oracle wall time "
        f"{oracle['wall_time_s']:.1f} s.",
        "",
        "| method | oracle-feasible runs | success on them | success % |",
        "|---|---|---|---|",
        f"| oracle | {comparison['feasible']} | {comparison['feasible']} | "
        f"{100.0 if comparison['feasible'] else 0.0:.1f} |",
    ]
    for method, entry in comparison["methods"].items():
        percent = entry["feasible_success_pct"]
        lines.append(
            f"| {method} | {entry['feasible_runs']} | {entry['feasible_successes']} | "
            f"{'-' if percent is None else f'{percent:.1f}'} |"
        )
    lines += ["", "### Each failure: did the oracle solve it, and how", ""]
    for method, entry in comparison["methods"].items():
        if not entry["failures"]:
            lines.append(f"- {method}: no failures")
            continue
        lines.append(f"- {method}:")
        for failure in entry["failures"]:
            lines.append(
                f"  - {failure['scenario_id']}: oracle {failure['oracle']}; {failure['how']}"
            )
    return lines


def print_oracle(report: dict[str, Any]) -> None:
    """One line per scenario and the total (:func:`rwoa.bench.oracle_run.run_oracle`)."""
    for row in report["rows"]:
        clearance = row["min_clearance_m"]
        print(
            f"{row['scenario_id']} {row['category']:<4} {row['label']:<8} "
            f"{row['wall_time_s']:6.1f} s  starts {row['starts_tried']:>2}  "
            f"clearance {'-' if clearance is None else f'{clearance:.3f} m'}  {how_text(row)}"
        )
    print(
        f"oracle: {report['feasible']}/{report['n_scenarios']} feasible, budget "
        f"{report['params']['budget_s']:g} s per scenario, wall time {report['wall_time_s']:.1f} s "
        f"({report['backend']} backend, {report['workers']} workers)"
    )
    files = report.get("files") or {}
    if files:
        print(f"wrote {files['oracle_csv']} and {files['oracle_json']}")


__all__ = [
    "ORACLE_COLUMNS",
    "compare_methods",
    "how_text",
    "oracle_markdown",
    "print_oracle",
    "write_oracle",
]
