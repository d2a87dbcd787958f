"""Streamline plots of a DS with its demonstrations (rwoa.viz.streamlines)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rwoa.ds.base import CallableDS, LinearDS
from rwoa.ds.demos import rollout
from rwoa.errors import InvalidInput
from rwoa.viz.streamlines import plot_streamlines

DT = 0.02  # [s]


def twisted_field(z: np.ndarray) -> np.ndarray:
    """A 3-D stable nonlinear DS (triangular, so stable by construction)."""
    return np.stack(
        [-z[..., 0], -2.0 * z[..., 1] + z[..., 0] ** 2, -1.5 * z[..., 2] + z[..., 0] * z[..., 1]],
        axis=-1,
    )


def test_projection_plot_for_3d(tmp_path: Path):
    model = CallableDS(twisted_field, np.zeros(3))
    starts = np.array([[2.0, 0.5, 1.0], [1.5, -1.0, 0.5], [2.0, 1.0, -1.0]])
    trajectories = list(rollout(model, starts, DT, 250))
    path = plot_streamlines(
        model, trajectories, tmp_path / "projections.png", resolution=20, density=0.4, dt=DT
    )
    assert path.stat().st_size > 10_000
    with pytest.raises(InvalidInput):
        plot_streamlines(model, [np.zeros((5, 2))], tmp_path / "bad.png")


def test_plane_plot_for_2d(tmp_path: Path):
    model = LinearDS(attractor=np.array([0.3, -0.2]), gain=1.0)
    trajectories = list(rollout(model, np.array([[1.0, 0.5], [0.8, -0.9]]), DT, 200))
    path = plot_streamlines(
        model, trajectories, tmp_path / "plane.png", resolution=20, density=0.4, title="linear"
    )
    assert path.stat().st_size > 10_000
