"""Streamline plots of a learned DS with its demonstrations (matplotlib, Agg backend)."""

from __future__ import annotations

from collections.abc import Sequence
from itertools import combinations
from pathlib import Path

import numpy as np

from rwoa.ds.base import DynamicalSystem
from rwoa.ds.demos import rollout
from rwoa.errors import InvalidInput


def plot_streamlines(
    model: DynamicalSystem,
    trajectories: Sequence[np.ndarray],
    path: str | Path,
    *,
    resolution: int = 60,
    density: float = 1.2,
    margin: float = 0.15,
    dt: float | None = None,
    title: str | None = None,
) -> Path:
    """Save a streamline plot of ``model`` with the demonstrations and their reproductions.

    One panel per pair of coordinates (one for d = 2, three for d = 3): the streamlines
    are those of the in-plane velocity on the plane through the attractor; demonstrations
    (grey) and reproductions from their starts (red, integrated in d dimensions) are
    projected onto it. ``resolution`` is the velocity grid size per axis, ``density``
    matplotlib's streamline density (lower is faster), ``dt`` [s] the reproduction step
    (default: the model's ``metadata["dt"]``, else 0.01). Draws on an Agg canvas (no
    pyplot state). Returns the path written.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    attractor = np.asarray(model.attractor, dtype=float)
    d = attractor.size
    arrays = [np.asarray(t, dtype=float) for t in trajectories]
    if d < 2 or not arrays or any(a.ndim != 2 or a.shape[1] != d for a in arrays):
        raise InvalidInput("trajectories", len(arrays), f"(T_i, {d}) arrays with d >= 2")
    stacked = np.concatenate(arrays)
    low, high = stacked.min(axis=0), stacked.max(axis=0)
    pad = margin * np.maximum(high - low, 1e-9)
    low, high = low - pad, high + pad
    longest = max(a.shape[0] for a in arrays)
    if dt is None:
        dt = float(getattr(model, "metadata", {}).get("dt", 0.01))
    reproductions = rollout(model, np.stack([a[0] for a in arrays]), dt, longest - 1)

    pairs = list(combinations(range(d), 2))
    figure = Figure(figsize=(5.0 * len(pairs), 4.6))
    FigureCanvasAgg(figure)
    axes = figure.subplots(1, len(pairs), squeeze=False)
    for axis, (i, j) in zip(axes[0], pairs, strict=True):
        u = np.linspace(low[i], high[i], resolution)
        v = np.linspace(low[j], high[j], resolution)
        grid_u, grid_v = np.meshgrid(u, v)  # (R, R)
        grid = np.broadcast_to(attractor, grid_u.shape + (d,)).copy()  # (R, R, d)
        grid[..., i], grid[..., j] = grid_u, grid_v
        velocity = model(grid)  # (R, R, d)
        axis.streamplot(
            u,
            v,
            velocity[..., i],
            velocity[..., j],
            color="tab:blue",
            linewidth=0.7,
            arrowsize=0.8,
            density=density,
        )
        for demonstration in arrays:
            axis.plot(demonstration[:, i], demonstration[:, j], color="0.35", lw=2.0)
        for reproduction in reproductions:
            axis.plot(reproduction[:, i], reproduction[:, j], color="tab:red", lw=1.2)
        axis.plot(attractor[i], attractor[j], marker="*", color="k", markersize=12)
        axis.set_xlim(low[i], high[i])
        axis.set_ylim(low[j], high[j])
        axis.set_xlabel(f"x{i + 1}")
        axis.set_ylabel(f"x{j + 1}")
        axis.set_aspect("equal", adjustable="box")
    axes[0][0].plot([], [], color="0.35", lw=2.0, label="demonstrations")
    axes[0][0].plot([], [], color="tab:red", lw=1.2, label="reproductions")
    axes[0][0].legend(loc="best", fontsize=8)
    if title is not None:
        figure.suptitle(title)
    figure.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=110)
    return path
