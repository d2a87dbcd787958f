"""Plots of a benchmark-suite report (matplotlib, headless)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np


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


__all__ = ["plot_suite"]
