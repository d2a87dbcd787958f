"""Input checks of the SEDS fit (rwoa.ds.seds_fit); its results are in test_seds.py."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from rwoa.ds.seds_fit import fit_seds, training_data
from rwoa.errors import InvalidInput


def _line(end: np.ndarray, n: int = 30) -> np.ndarray:
    return np.linspace(end + np.array([1.0, 1.0]), end, n)


@pytest.mark.parametrize(
    ("kwargs", "field", "message"),
    [
        ({"trajectories": [np.zeros((1, 2))]}, "trajectories[0]", "at least 2 samples"),
        ({"trajectories": []}, "trajectories", "at least one"),
        ({"trajectories": [np.full((5, 2), np.nan)]}, "trajectories[0]", "finite"),
        (
            {"trajectories": [_line(np.zeros(2)), np.zeros((30, 3))]},
            "trajectories[1]",
            "dimension 2",
        ),
        (
            {"trajectories": [_line(np.zeros(2)), _line(np.array([0.5, 0.0]))]},
            "trajectories",
            "common target",
        ),
        ({"n_components": 0}, "n_components", ">= 1"),
        ({"n_components": 2.5}, "n_components", "integer"),
        ({"n_components": 50}, "n_components", "at most"),
        ({"dt": 0.0}, "dt", "> 0"),
        ({"dt": -1.0}, "dt", "> 0"),
        ({"objective": "elbo"}, "objective", "likelihood"),
        ({"velocities": [np.zeros((29, 2))] * 2}, "velocities[0]", "shape"),
        ({"velocities": [np.zeros((30, 2))]}, "velocities", "one per trajectory"),
    ],
)
def test_fit_rejects_bad_input(kwargs: dict[str, Any], field: str, message: str):
    arguments = {
        "trajectories": [_line(np.zeros(2)), np.linspace([1.0, -0.5], [0.0, 0.0], 30)],
        "dt": 0.01,
        "n_components": 1,
        "objective": "mse",
    }
    arguments.update(kwargs)
    with pytest.raises(InvalidInput) as raised:
        fit_seds(**arguments)
    assert raised.value.field == field
    assert message in str(raised.value)


def test_training_data_stacks_the_demonstrations():
    trajectories = [_line(np.zeros(2)), np.linspace([1.0, -0.5], [0.0, 0.0], 30)]
    velocities = [np.ones((30, 2)), 2.0 * np.ones((30, 2))]
    data = training_data(trajectories, 0.01, velocities)
    np.testing.assert_allclose(data.attractor, 0.0, atol=1e-12)
    assert data.positions.shape == (60, 2) and data.velocities.shape == (60, 2)
    np.testing.assert_array_equal(data.velocities[30:], 2.0)
