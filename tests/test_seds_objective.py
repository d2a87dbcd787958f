"""The SEDS parameterization and objectives (rwoa.ds.seds_objective)."""

from __future__ import annotations

import numpy as np
import pytest

from rwoa.ds.seds_objective import ParameterLayout, objective_and_gradient, pack, unpack
from rwoa.errors import InvalidInput


def test_any_parameter_vector_gives_a_stable_model():
    rng = np.random.default_rng(3)
    for d in (2, 3):
        layout = ParameterLayout(4, d, True, stability_margin=1e-3, covariance_floor=1e-4)
        for _ in range(20):
            theta = 2.0 * rng.normal(size=layout.size)
            parameters = unpack(theta, layout)
            matrices = parameters.matrices(layout)
            eigenvalues = np.linalg.eigvalsh(matrices + np.swapaxes(matrices, 1, 2))
            assert eigenvalues.max() <= -2e-3 + 1e-12
            np.testing.assert_allclose(pack(parameters, layout), theta, atol=1e-12)


@pytest.mark.parametrize("objective", ["likelihood", "mse"])
@pytest.mark.parametrize("d", [2, 3])
def test_objective_gradient_matches_finite_differences(objective: str, d: int):
    rng = np.random.default_rng(d)
    layout = ParameterLayout(3, d, objective == "likelihood", 1e-3, 1e-4)
    theta = 0.5 * rng.normal(size=layout.size)
    x, v = rng.normal(size=(40, d)), rng.normal(size=(40, d))
    _, gradient = objective_and_gradient(theta, layout, x, v, objective)
    step = 1e-6
    numeric = np.empty_like(theta)
    for i in range(theta.size):
        e = np.zeros_like(theta)
        e[i] = step
        plus = objective_and_gradient(theta + e, layout, x, v, objective)[0]
        minus = objective_and_gradient(theta - e, layout, x, v, objective)[0]
        numeric[i] = (plus - minus) / (2 * step)
    np.testing.assert_allclose(gradient, numeric, rtol=1e-5, atol=1e-7)


def test_objective_rejects_a_layout_for_the_other_objective():
    layout = ParameterLayout(2, 2, False, 1e-3, 1e-4)
    theta = np.zeros(layout.size)
    with pytest.raises(InvalidInput, match="likelihood objective"):
        objective_and_gradient(theta, layout, np.ones((5, 2)), np.ones((5, 2)), "likelihood")
    with pytest.raises(InvalidInput, match="one of"):
        objective_and_gradient(theta, layout, np.ones((5, 2)), np.ones((5, 2)), "elbo")
