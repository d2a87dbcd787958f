"""The diffeomorphic DS (rwoa.ds.diffeo): the compiled field against a brute-force
reference, the stability conditions, the Lyapunov decrease, saving and loading."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from rwoa.ds.demos import rollout
from rwoa.ds.diffeo import GRADIENT_BOUND, DiffeomorphicDS
from rwoa.errors import InvalidInput


def random_model(d: int, layers: int, seed: int, safety: float = 0.9) -> DiffeomorphicDS:
    """Layers with random centers, widths and directions, each at ``safety`` of its bound,
    and a random latent gain (positive definite symmetric part plus a skew part)."""
    rng = np.random.default_rng(seed)
    square, skew = rng.normal(size=(d, d)), rng.normal(size=(d, d))
    gain = square @ square.T + 0.3 * np.eye(d) + (skew - skew.T)
    widths = rng.uniform(0.5, 3.0, layers)  # rho [1/m]
    directions = rng.normal(size=(layers, d))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    displacements = directions * (safety / (widths * GRADIENT_BOUND))[:, None]
    return DiffeomorphicDS(
        attractor=rng.normal(size=d) * 0.1,
        centers=rng.normal(size=(layers, d)),
        displacements=displacements,
        widths=widths,
        knots=np.array([0.0, 0.5, 1.0, 3.0]),
        speeds=np.array([0.2, 0.6, 0.4, 0.5]),
        smoothing=0.05,
        latent_gain=gain,
    )


def reference_transform(model: DiffeomorphicDS, x: np.ndarray) -> np.ndarray:
    """phi(x) (d,) by composing the layers one by one, as written in the module doc."""
    z = np.array(x, dtype=float)
    for center, displacement, rho in zip(
        model.centers, model.displacements, model.widths, strict=True
    ):
        z = z + np.exp(-(rho**2) * np.sum((z - center) ** 2)) * displacement
    return z


def reference_velocity(model: DiffeomorphicDS, x: np.ndarray, step: float = 1e-6) -> np.ndarray:
    """f(x) = J^-1 (-s(r) A y / sqrt(|A y|^2 + r0^2)), y = phi(x) - y*, with J by central
    differences and a dense solve."""
    d = x.size
    jacobian = np.empty((d, d))
    for j in range(d):
        offset = np.zeros(d)
        offset[j] = step
        forward = reference_transform(model, x + offset)
        backward = reference_transform(model, x - offset)
        jacobian[:, j] = (forward - backward) / (2 * step)
    y = reference_transform(model, x) - reference_transform(model, model.attractor)
    r = np.linalg.norm(y)
    pulled = model.latent_gain @ y
    gain = np.interp(r, model.knots, model.speeds) / np.sqrt(pulled @ pulled + model.smoothing**2)
    return np.linalg.solve(jacobian, -gain * pulled)


@pytest.mark.parametrize("d", [2, 3])
def test_field_matches_the_brute_force_reference(d: int):
    model = random_model(d, layers=12, seed=d)
    points = np.random.default_rng(10 + d).normal(size=(20, d)) * 1.5
    expected = np.stack([reference_velocity(model, p) for p in points])
    np.testing.assert_allclose(model(points), expected, rtol=1e-6, atol=1e-8)
    transformed = np.stack([reference_transform(model, p) for p in points])
    np.testing.assert_allclose(model.transform(points), transformed, rtol=1e-12, atol=1e-12)


def test_batched_shapes_and_the_attractor():
    model = random_model(3, layers=8, seed=1)
    grid = np.random.default_rng(0).normal(size=(4, 5, 3))
    out = model(grid)
    assert out.shape == (4, 5, 3)
    np.testing.assert_allclose(out[2, 3], model(grid[2, 3]), rtol=1e-12)
    np.testing.assert_allclose(model(model.attractor), np.zeros(3), atol=1e-12)
    assert model.dimension == 3 and model.n_layers == 8


def test_lyapunov_function_decreases_along_the_field():
    """dV/dt = grad V . f = -g y^T A y < 0 away from x* (checked by finite differences), with
    a latent gain A that is far from symmetric."""
    model = random_model(2, layers=20, seed=3)
    points = np.random.default_rng(4).uniform(-3, 3, size=(200, 2))
    step = 1e-6
    rates = (model.lyapunov(points + step * model(points)) - model.lyapunov(points)) / step
    assert np.all(rates < 0)
    assert np.all(model.lyapunov(points) > 0)


def test_random_starts_far_away_converge():
    model = random_model(3, layers=15, seed=5)
    starts = np.random.default_rng(6).uniform(-30, 30, size=(50, 3))
    final = rollout(model, starts, 0.05, 6000)[:, -1]  # 300 s: the gain spirals slowly
    assert np.linalg.norm(final - model.attractor, axis=1).max() < 1e-3


def test_conditions_are_checked():
    model = random_model(2, layers=3, seed=0)
    fields = {
        "attractor": model.attractor,
        "centers": model.centers,
        "displacements": model.displacements,
        "widths": model.widths,
        "knots": model.knots,
        "speeds": model.speeds,
        "smoothing": model.smoothing,
        "latent_gain": model.latent_gain,
    }
    too_far = model.displacements * (1.0 / 0.9)  # exactly at the invertibility bound
    for name, value in (
        ("displacements", too_far),
        ("widths", -model.widths),
        ("speeds", np.zeros(4)),
        ("knots", np.array([0.1, 0.5, 1.0, 3.0])),
        ("smoothing", 0.0),
        ("centers", np.zeros((3, 3))),
        ("latent_gain", -np.eye(2)),
        ("latent_gain", np.array([[0.0, 1.0], [-1.0, 0.0]])),  # symmetric part 0
        ("latent_gain", np.eye(3)),
    ):
        with pytest.raises(InvalidInput):
            DiffeomorphicDS(**{**fields, name: value})
    with pytest.raises(InvalidInput):
        model(np.array([np.nan, 0.0]))
    with pytest.raises(InvalidInput):
        model(np.zeros(3))


def test_save_and_load_round_trip(tmp_path: Path):
    model = random_model(3, layers=6, seed=2)
    path = model.save(tmp_path / "model")
    assert path.suffix == ".npz"
    loaded = DiffeomorphicDS.load(path)
    points = np.random.default_rng(1).normal(size=(10, 3))
    np.testing.assert_array_equal(loaded(points), model(points))
    np.savez(tmp_path / "other.npz", learner=np.array("seds"))
    with pytest.raises(InvalidInput):
        DiffeomorphicDS.load(tmp_path / "other.npz")
    with pytest.raises(InvalidInput):
        DiffeomorphicDS.load(tmp_path / "missing.npz")


def test_version_1_files_load_with_the_identity_gain(tmp_path: Path):
    model = dataclasses.replace(random_model(2, layers=4, seed=9), latent_gain=None)
    np.testing.assert_array_equal(model.latent_gain, np.eye(2))
    with np.load(model.save(tmp_path / "new.npz")) as archive:
        entries = {name: archive[name] for name in archive.files if name != "latent_gain"}
    np.savez(tmp_path / "old.npz", **{**entries, "format_version": np.array(1)})
    loaded = DiffeomorphicDS.load(tmp_path / "old.npz")
    points = np.random.default_rng(2).normal(size=(10, 2))
    np.testing.assert_array_equal(loaded(points), model(points))


def test_speed_cap_scales_the_field_without_turning_it():
    model = random_model(3, layers=10, seed=7)
    points = np.random.default_rng(8).normal(size=(100, 3)) * 2
    free = model(points)
    cap = float(np.median(np.linalg.norm(free, axis=1)))
    capped = dataclasses.replace(model, max_speed=cap)(points)
    speeds = np.linalg.norm(capped, axis=1)
    assert np.all(speeds <= cap * (1 + 1e-12)) and np.sum(speeds < cap * 0.999) >= 40
    unit = free / np.linalg.norm(free, axis=1, keepdims=True)
    np.testing.assert_allclose(capped, unit * speeds[:, None], rtol=1e-10, atol=1e-12)
