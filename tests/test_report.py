"""The suite's report from its rows (rwoa.bench.report), without running a suite."""

from __future__ import annotations

from typing import Any

import pytest

from rwoa.bench.generate import CATEGORIES
from rwoa.bench.report import is_success, summarize


def _row(scenario: str, method: str, **values: Any) -> dict[str, Any]:
    row = {
        "scenario_id": scenario,
        "category": "ee",
        "method": method,
        "error": None,
        "collision": False,
        "ee_collision": False,
        "body_collision": False,
        "reached": True,
        "min_clearance_m": 0.1,
        "time_to_target_s": 2.0,
        "step_time_us_median": 100.0,
        "step_time_us_p99": 200.0,
        "failure_mode": None,
    }
    row.update(values)
    return row


def test_summary_rates_failure_modes_and_solved_by_others():
    hit = {
        "collision": True,
        "body_collision": True,
        "min_clearance_m": -0.02,
        "failure_mode": "body hit by a slow (< 1 m/s) obstacle",
        "collision_time_s": 1.0,
        "collision_link": "panda_link4",
        "collision_obstacle": 1,
        "collision_obstacle_speed_mps": 0.5,
        "warning_time_s": 0.6,
    }
    rows = [
        _row("s0000", "none", **hit),
        _row("s0000", "rwoa"),
        _row("s0001", "none", **hit, category="body"),
        _row("s0001", "rwoa", error="ValueError: x", failure_mode="error", category="body"),
    ]
    assert [is_success(r) for r in rows] == [False, True, False, False]
    report = summarize(rows, ["none", "rwoa"])
    none, rwoa = report["summary"]["none"], report["summary"]["rwoa"]
    assert none["runs"] == 2 and none["collision_free_pct"] == 0.0 and none["success_pct"] == 0.0
    assert none["body_collision_pct"] == 100.0
    assert none["median_min_clearance_m"] == pytest.approx(-0.02)
    # an error counts as a failure, but not in the rates over the runs that ran
    assert rwoa["errors"] == 1 and rwoa["success_pct"] == 50.0 and rwoa["reached_pct"] == 100.0
    assert set(report["by_category"]["rwoa"]) == set(CATEGORIES)
    assert report["by_category"]["rwoa"]["ee"] == {"runs": 1, "success_pct": 100.0}
    assert report["failure_modes"]["none"] == [
        {"mode": hit["failure_mode"], "count": 2, "scenarios": ["s0000", "s0001"]}
    ]
    assert report["solved_by_others"] == {"none": ["s0000"], "rwoa": []}
    assert [f["scenario_id"] for f in report["failures"]["rwoa"]] == ["s0001"]
    assert report["failures"]["rwoa"][0]["what"] == "error: ValueError: x"
    assert report["failures"]["none"][0]["what"].startswith("body collision; first at t=1.00 s")
