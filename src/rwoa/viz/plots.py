"""Plots of episodes: clearances, EE position, joint velocities, and method comparisons.

Figures are built with ``matplotlib.figure.Figure`` (no pyplot, no global state) and
saved with the Agg renderer, so they work headless. The functions that draw on an
``Axes`` take plain arrays; :func:`plot_episode` and :func:`plot_comparison` take
:class:`~rwoa.sim.episode.Episode` records.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

if TYPE_CHECKING:
    from rwoa.sim.episode import Episode


def _mark_distances(ax: Axes, d_m: float | None, d_i: float | None) -> None:
    ax.axhline(0.0, color="k", lw=0.8)
    if d_m is not None:
        ax.axhline(d_m, color="tab:red", ls="--", lw=0.8, label=f"d_m = {d_m:g} m")
    if d_i is not None:
        ax.axhline(d_i, color="tab:orange", ls=":", lw=0.8, label=f"d_i = {d_i:g} m")


def plot_clearance(
    ax: Axes,
    t: np.ndarray,
    clearance: np.ndarray,
    *,
    d_m: float | None = None,
    d_i: float | None = None,
    labels: Sequence[str] | None = None,
) -> Axes:
    """Clearance (T, N) [m] of each obstacle against time t (T,) [s], with the critical
    distances ``d_m`` (Eq 22) and ``d_i`` (Eq 24) marked when given."""
    clearance = np.asarray(clearance, dtype=float).reshape(len(t), -1)
    for j in range(clearance.shape[1]):
        label = labels[j] if labels is not None else f"obstacle {j + 1}"
        ax.plot(t, np.where(np.isfinite(clearance[:, j]), clearance[:, j], np.nan), label=label)
    _mark_distances(ax, d_m, d_i)
    # Far-away clearances would flatten the interesting part: show up to ~2 d_i.
    finite = clearance[np.isfinite(clearance)]
    if finite.size:
        top = max(2.0 * (d_i or 0.25), 0.3)
        bottom = min(float(finite.min()), 0.0)
        ax.set_ylim(bottom - 0.1 * (top - bottom), top)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("clearance [m]")
    ax.legend(loc="best", fontsize="small")
    return ax


def plot_ee_position(
    ax: Axes, t: np.ndarray, ee_position: np.ndarray, *, target: np.ndarray | None = None
) -> Axes:
    """EE position (T, 3) [m] against time, with the target's coordinates dashed."""
    colors = ("tab:red", "tab:green", "tab:blue")
    for axis, (name, color) in enumerate(zip("xyz", colors, strict=True)):
        ax.plot(t, ee_position[:, axis], color=color, label=name)
        if target is not None:
            ax.axhline(target[axis], color=color, ls="--", lw=0.8)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("EE position [m]")
    ax.legend(loc="best", fontsize="small")
    return ax


def plot_joint_velocities(
    ax: Axes,
    t: np.ndarray,
    dq: np.ndarray,
    dq_max: np.ndarray | None = None,
    *,
    dq_cmd: np.ndarray | None = None,
    joint_names: Sequence[str] | None = None,
) -> Axes:
    """Joint velocities (T, n) against time, normalized by their limits when ``dq_max``
    (n,) is given (then the limits are the lines at +-1); commands dotted."""
    scale = np.ones(dq.shape[1]) if dq_max is None else np.asarray(dq_max, dtype=float)
    colors = [f"C{i % 10}" for i in range(dq.shape[1])]
    for i in range(dq.shape[1]):
        label = joint_names[i] if joint_names is not None else f"joint {i + 1}"
        ax.plot(t, dq[:, i] / scale[i], color=colors[i], label=label)
        if dq_cmd is not None:
            ax.plot(t, dq_cmd[:, i] / scale[i], color=colors[i], ls=":", lw=0.8)
    if dq_max is not None:
        for sign in (-1.0, 1.0):
            ax.axhline(sign, color="k", ls="--", lw=0.8)
        ax.set_ylabel("dq / dq_max")
    else:
        ax.set_ylabel("dq [rad/s]")
    ax.set_xlabel("t [s]")
    ax.legend(loc="best", fontsize="x-small", ncol=2)
    return ax


def _obstacle_labels(episode: Episode) -> list[str]:
    return [f"obstacle {j + 1}" for j in range(episode.obstacle_axes.shape[0])]


def plot_episode(
    episode: Episode, path: str | Path, *, d_m: float | None = None, d_i: float | None = None
) -> Path:
    """One figure: clearance per obstacle, EE position, joint velocities vs limits."""
    physics = episode.physics
    figure = Figure(figsize=(8, 10), layout="constrained")
    axes = figure.subplots(3, 1, sharex=True)
    plot_clearance(
        axes[0], physics.t, physics.clearance, d_m=d_m, d_i=d_i, labels=_obstacle_labels(episode)
    )
    axes[0].set_title(f"{episode.method or 'episode'} — {episode.scenario_name}")
    plot_ee_position(axes[1], physics.t, episode.ee_position, target=episode.setup.target_position)
    dq_max = episode.meta.get("dq_max")
    plot_joint_velocities(
        axes[2],
        physics.t,
        physics.dq,
        None if dq_max is None else np.asarray(dq_max),
        dq_cmd=physics.dq_cmd,
        joint_names=episode.meta.get("joint_names"),
    )
    return _save(figure, path)


def plot_comparison(
    episodes: Mapping[str, Any],
    path: str | Path,
    *,
    d_m: float | None = None,
    d_i: float | None = None,
) -> Path:
    """Side by side, one column per method: clearance vs time (top), the EE path and the
    obstacles' paths in the x–y (middle) and x–z (bottom) projections."""
    names = list(episodes)
    figure = Figure(figsize=(4.5 * len(names), 11), layout="constrained")
    axes = figure.subplots(3, len(names), squeeze=False)
    for column, name in enumerate(names):
        episode = episodes[name]
        physics = episode.physics
        ax = plot_clearance(
            axes[0, column],
            physics.t,
            physics.clearance,
            d_m=d_m,
            d_i=d_i,
            labels=_obstacle_labels(episode),
        )
        ax.set_title(name)
        for row, (i, j) in ((1, (0, 1)), (2, (0, 2))):
            ax = axes[row, column]
            ax.plot(episode.ee_position[:, i], episode.ee_position[:, j], "g-", label="EE")
            ax.plot(*episode.ee_position[0, [i, j]], "go", ms=4)
            target = episode.setup.target_position
            if target is not None:
                ax.plot(target[i], target[j], "k*", ms=8, label="target")
            for k in range(physics.obstacle_center.shape[1]):
                ax.plot(
                    physics.obstacle_center[:, k, i],
                    physics.obstacle_center[:, k, j],
                    "--",
                    lw=0.8,
                    label=f"obstacle {k + 1}",
                )
            ax.set_xlabel(f"{'xyz'[i]} [m]")
            ax.set_ylabel(f"{'xyz'[j]} [m]")
            # The workspace around the EE path; obstacles far outside it are clipped.
            lo = episode.ee_position[:, [i, j]].min(axis=0) - 0.6
            hi = episode.ee_position[:, [i, j]].max(axis=0) + 0.6
            ax.set_xlim(lo[0], hi[0])
            ax.set_ylim(lo[1], hi[1])
            ax.set_aspect("equal", adjustable="box")
            ax.legend(loc="best", fontsize="x-small")
    return _save(figure, path)


def _save(figure: Figure, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=100)
    return path


__all__ = [
    "plot_clearance",
    "plot_comparison",
    "plot_ee_position",
    "plot_episode",
    "plot_joint_velocities",
]
