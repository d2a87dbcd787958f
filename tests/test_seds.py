"""SEDS models fitted to demonstrations (rwoa.ds.seds, rwoa.ds.seds_fit) and the
demonstration tools (rwoa.ds.demos)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.stats import multivariate_normal

from rwoa.ds.base import CallableDS, DynamicalSystem
from rwoa.ds.demos import (
    box_starts,
    convergence,
    dtw_distance,
    estimate_velocities,
    load_demonstrations,
    load_lasa,
    reproduction_errors,
    rollout,
    swept_error_area,
)
from rwoa.ds.seds import SEDS, load_seds
from rwoa.ds.seds_fit import fit_seds
from rwoa.errors import InvalidInput

DT = 0.02  # [s]
TARGET_2D = np.array([0.3, -0.2])
FIT = {"max_samples": 500, "max_iterations": 300}


def curved_field(z: np.ndarray) -> np.ndarray:
    """A stable nonlinear DS with curved paths: z1' = -z1, z2' = -2 z2 + 1.5 z1^2."""
    return np.stack([-z[..., 0], -2.0 * z[..., 1] + 1.5 * z[..., 0] ** 2], axis=-1)


def twisted_field(z: np.ndarray) -> np.ndarray:
    """A 3-D stable nonlinear DS (triangular, so stable by construction)."""
    return np.stack(
        [-z[..., 0], -2.0 * z[..., 1] + z[..., 0] ** 2, -1.5 * z[..., 2] + z[..., 0] * z[..., 1]],
        axis=-1,
    )


@pytest.fixture(scope="module")
def demos_2d() -> tuple[list[np.ndarray], list[np.ndarray]]:
    true_ds = CallableDS(lambda x: curved_field(x - TARGET_2D), TARGET_2D)
    starts = np.array([[2.0, 0.5], [1.8, -0.8], [2.2, 1.2], [1.5, 1.6]]) + TARGET_2D
    trajectories = list(rollout(true_ds, starts, DT, 400))  # 8 s: ends within 1e-3 of x*
    return trajectories, [true_ds(t) for t in trajectories]


@pytest.fixture(scope="module")
def demos_3d() -> tuple[list[np.ndarray], list[np.ndarray]]:
    true_ds = CallableDS(twisted_field, np.zeros(3))
    starts = np.array([[2.0, 0.5, 1.0], [1.5, -1.0, 0.5], [2.0, 1.0, -1.0]])
    trajectories = list(rollout(true_ds, starts, DT, 250))
    return trajectories, [true_ds(t) for t in trajectories]


@pytest.fixture(scope="module")
def models_2d(demos_2d: tuple[list[np.ndarray], list[np.ndarray]]) -> dict[str, SEDS]:
    trajectories, _ = demos_2d
    return {
        objective: fit_seds(trajectories, DT, 3, objective, **FIT)
        for objective in ("likelihood", "mse")
    }


@pytest.fixture(scope="module")
def model_3d(demos_3d: tuple[list[np.ndarray], list[np.ndarray]]) -> SEDS:
    trajectories, _ = demos_3d
    return fit_seds(trajectories, DT, 3, "mse", **FIT)


def assert_stable(model: SEDS) -> None:
    symmetric = model.matrices + np.swapaxes(model.matrices, 1, 2)
    assert np.linalg.eigvalsh(symmetric).max() < 0.0
    assert model.contraction_rate > 0.0


# --- reproduction, stability, convergence --------------------------------------------

# Measured (seeded, K = 3, estimated velocities): likelihood SEA 0.197 / DTW 0.052,
# mse SEA 0.037 / DTW 0.0082; the bounds leave a margin of about 2x.
BOUNDS_2D = {"likelihood": (0.35, 0.10), "mse": (0.08, 0.02)}


@pytest.mark.parametrize("objective", ["likelihood", "mse"])
def test_reproduces_curved_demonstrations(
    objective: str, models_2d: dict[str, SEDS], demos_2d: tuple[list[np.ndarray], list[np.ndarray]]
):
    trajectories, velocities = demos_2d
    model = models_2d[objective]
    errors = reproduction_errors(model, trajectories, velocities, [DT] * len(trajectories))
    area_bound, dtw_bound = BOUNDS_2D[objective]
    assert errors.swept_error_area < area_bound
    assert errors.dtw_distance < dtw_bound
    assert model.objective == objective
    assert model.metadata["final_loss"] <= model.metadata["initial_loss"]


def test_reproduces_3d_demonstrations(
    model_3d: SEDS, demos_3d: tuple[list[np.ndarray], list[np.ndarray]]
):
    trajectories, velocities = demos_3d
    errors = reproduction_errors(model_3d, trajectories, velocities, [DT] * len(trajectories))
    assert errors.dtw_distance < 0.02  # measured 0.0082
    assert errors.velocity_rmse < 0.08  # measured 0.034
    assert_stable(model_3d)


@pytest.mark.parametrize("objective", ["likelihood", "mse"])
def test_every_component_satisfies_the_stability_conditions(
    objective: str, models_2d: dict[str, SEDS]
):
    model = models_2d[objective]
    assert_stable(model)
    # b_k = -A_k x*: the joint means satisfy mu_dot_k = A_k (mu_k - x*)
    d = model.dimension
    means, covariances = model.means, model.covariances
    b = means[:, d:] - np.einsum("kij,kj->ki", model.matrices, means[:, :d])
    np.testing.assert_allclose(b, -model.matrices @ model.attractor, atol=1e-12)
    # GMR's regression matrix Sigma_dot_x Sigma^-1 is A_k
    regression = covariances[:, d:, :d] @ np.linalg.inv(covariances[:, :d, :d])
    np.testing.assert_allclose(regression, model.matrices, atol=1e-9)
    assert np.all(np.linalg.eigvalsh(covariances) > 0)


@pytest.mark.parametrize("objective", ["likelihood", "mse"])
def test_random_starts_converge_to_the_target(
    objective: str, models_2d: dict[str, SEDS], demos_2d: tuple[list[np.ndarray], list[np.ndarray]]
):
    trajectories, _ = demos_2d
    model = models_2d[objective]
    starts = box_starts(trajectories, 100, margin=0.2, seed=1)
    result = convergence(model, starts, dt=DT, duration=40.0, tolerance=1e-3)
    assert result.converged.all(), result.final_distances.max()
    np.testing.assert_allclose(model.attractor, TARGET_2D, atol=2e-3)
    np.testing.assert_allclose(model(model.attractor), 0.0, atol=1e-12)


# --- the regression itself -----------------------------------------------------------


def test_call_matches_gmr_formula_by_hand(models_2d: dict[str, SEDS]):
    model = models_2d["likelihood"]
    rng = np.random.default_rng(5)
    for x in rng.normal(size=(5, 2)) + TARGET_2D:
        weights = np.array(
            [
                prior * multivariate_normal(mean, covariance).pdf(x)
                for prior, mean, covariance in zip(
                    model.priors, model.position_means, model.position_covariances, strict=True
                )
            ]
        )
        h = weights / weights.sum()
        z = x - model.attractor
        expected = sum(h_k * a_k @ z for h_k, a_k in zip(h, model.matrices, strict=True))
        np.testing.assert_allclose(model.responsibilities(x), h, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(model(x), expected, rtol=1e-9, atol=1e-12)


def test_batched_call_equals_pointwise_call(models_2d: dict[str, SEDS], model_3d: SEDS):
    rng = np.random.default_rng(6)
    for model in (models_2d["mse"], model_3d):
        x = rng.normal(size=(4, 5, model.dimension))
        batched = model(x)
        pointwise = np.array([[model(p) for p in row] for row in x])
        assert batched.shape == x.shape
        np.testing.assert_allclose(batched, pointwise, rtol=1e-12, atol=1e-14)
        assert isinstance(model, DynamicalSystem)


def test_far_points_give_finite_stable_velocities(models_2d: dict[str, SEDS]):
    model = models_2d["likelihood"]
    for scale in (1e3, 1e8, 1e150, 1e200):
        x = model.attractor + scale * np.array([[1.0, 0.3], [-0.4, 1.0]])
        velocity = model(x)
        assert np.all(np.isfinite(velocity))
        h = model.responsibilities(x)
        np.testing.assert_allclose(h.sum(axis=-1), 1.0)
        # the Lyapunov function |x - x*|^2 decreases: (x - x*) . f(x) < 0
        assert np.all(np.sum((x - model.attractor) / scale * velocity / scale, axis=-1) < 0)


def test_save_load_round_trip_gives_identical_outputs(
    models_2d: dict[str, SEDS], model_3d: SEDS, tmp_path: Path
):
    rng = np.random.default_rng(7)
    for model in (models_2d["likelihood"], model_3d):
        path = model.save(tmp_path / f"model_{model.dimension}")
        assert path.suffix == ".npz"
        loaded = load_seds(path)
        assert isinstance(SEDS.load(path), SEDS)
        x = rng.normal(size=(50, model.dimension))
        np.testing.assert_array_equal(loaded(x), model(x))
        for name in ("attractor", "priors", "position_means", "matrices", "covariances"):
            np.testing.assert_array_equal(getattr(loaded, name), getattr(model, name))
        assert loaded.objective == model.objective
        assert dict(loaded.metadata) == dict(model.metadata)
        with np.load(path) as archive:
            assert int(archive["d"]) == model.dimension
            assert archive["means"].shape == (model.n_components, 2 * model.dimension)


def test_load_rejects_a_file_that_is_not_a_model(tmp_path: Path):
    path = tmp_path / "other.npz"
    np.savez(path, something=np.zeros(3))
    with pytest.raises(InvalidInput, match="missing"):
        SEDS.load(path)


def test_unstable_matrices_are_rejected(models_2d: dict[str, SEDS]):
    model = models_2d["mse"]
    matrices = model.matrices.copy()
    matrices[0] = np.eye(2)
    with pytest.raises(InvalidInput, match="negative definite"):
        SEDS(
            model.attractor,
            model.priors,
            model.position_means,
            model.position_covariances,
            matrices,
            model.velocity_covariances,
        )


def test_call_rejects_bad_points(models_2d: dict[str, SEDS]):
    model = models_2d["mse"]
    with pytest.raises(InvalidInput, match=r"\(\.\.\., 2\)"):
        model(np.zeros(3))
    with pytest.raises(InvalidInput, match="finite"):
        model(np.array([np.nan, 0.0]))


# --- bad input to fit_seds -----------------------------------------------------------


# --- demonstrations: files, differentiation, metrics ---------------------------------


def test_estimate_velocities_of_a_smooth_curve():
    t = np.arange(0.0, 2.0, 0.01)
    trajectory = np.stack([np.sin(t), t**2], axis=1)
    expected = np.stack([np.cos(t), 2 * t], axis=1)
    np.testing.assert_allclose(estimate_velocities(trajectory, 0.01), expected, atol=2e-3)
    np.testing.assert_allclose(estimate_velocities(trajectory[:3], 0.01)[1], expected[1], atol=1e-3)


def test_load_csv_with_header_and_times(
    tmp_path: Path, demos_2d: tuple[list[np.ndarray], list[np.ndarray]]
):
    trajectories, _ = demos_2d
    lines = ["demo,t,x,y"]
    for i, trajectory in enumerate(trajectories[:2]):
        for j, point in reversed(list(enumerate(trajectory))):  # rows in any order
            lines.append(f"d{i},{j * DT:.6f},{float(point[0])!r},{float(point[1])!r}")
    path = tmp_path / "demos.csv"
    path.write_text("\n".join(lines) + "\n")
    loaded, dt = load_demonstrations(path)
    assert dt == pytest.approx(DT)
    assert len(loaded) == 2
    for got, expected in zip(loaded, trajectories[:2], strict=True):
        np.testing.assert_array_equal(got, expected)


def test_load_csv_without_header_3d_and_with_index_column(
    tmp_path: Path, demos_3d: tuple[list[np.ndarray], list[np.ndarray]]
):
    trajectories, _ = demos_3d
    rows = [
        f"{i},{j}," + ",".join(repr(float(c)) for c in p)
        for i, t in enumerate(trajectories)
        for j, p in enumerate(t)
    ]
    plain = tmp_path / "plain.csv"
    plain.write_text("\n".join(rows))
    loaded, dt = load_demonstrations(plain)
    assert dt == 1.0  # a second column without header is a time [s]
    np.testing.assert_array_equal(loaded[2], trajectories[2])
    indexed = tmp_path / "indexed.csv"
    indexed.write_text("id,index,x,y,z\n" + "\n".join(rows))
    loaded, dt = load_demonstrations(indexed)
    assert dt is None
    assert [t.shape for t in loaded] == [t.shape for t in trajectories]


def test_load_csv_rejects_irregular_times(tmp_path: Path):
    path = tmp_path / "bad.csv"
    path.write_text("id,t,x,y\n0,0.0,1,1\n0,0.1,0.5,0.5\n0,0.5,0,0\n")
    with pytest.raises(InvalidInput, match="uniform sampling"):
        load_demonstrations(path)
    path.write_text("id,t,x,y\n0,0.0,1,1\n0,0.0,0.5,0.5\n")
    with pytest.raises(InvalidInput, match="increasing"):
        load_demonstrations(path)
    with pytest.raises(InvalidInput, match=".csv or .npz"):
        load_demonstrations(tmp_path / "missing.txt")


def test_load_npz_numbered_object_and_stacked(
    tmp_path: Path, demos_2d: tuple[list[np.ndarray], list[np.ndarray]]
):
    trajectories, _ = demos_2d
    numbered = tmp_path / "numbered.npz"
    np.savez(numbered, dt=DT, **{f"traj_{i}": t for i, t in enumerate(trajectories)})
    loaded, dt = load_demonstrations(numbered)
    assert dt == DT
    assert len(loaded) == len(trajectories)
    np.testing.assert_array_equal(loaded[3], trajectories[3])

    ragged = np.empty(2, dtype=object)
    ragged[0], ragged[1] = trajectories[0], trajectories[1][:100]
    objects = tmp_path / "objects.npz"
    np.savez(objects, trajectories=ragged)
    loaded, dt = load_demonstrations(objects)
    assert dt is None
    assert [t.shape for t in loaded] == [(401, 2), (100, 2)]

    stacked = tmp_path / "stacked.npz"
    np.savez(stacked, demos=np.stack(trajectories))
    loaded, _ = load_demonstrations(stacked)
    np.testing.assert_array_equal(np.stack(loaded), np.stack(trajectories))


def test_swept_error_area_and_dtw_by_hand():
    s = np.linspace(0.0, 2.0, 21)
    line = np.stack([s, np.zeros_like(s)], axis=1)
    shifted = line + np.array([0.0, 0.5])
    assert swept_error_area(line, shifted) == pytest.approx(2.0 * 0.5)
    assert swept_error_area(line, line) == 0.0
    assert dtw_distance(line, line) == 0.0
    assert dtw_distance(line, shifted) == pytest.approx(0.5)
    # DTW forgives a time shift that the swept area does not
    slow = np.concatenate([line[:1].repeat(5, axis=0), line])
    assert dtw_distance(line, slow) == pytest.approx(0.0)


def test_rollout_of_a_linear_system_matches_the_exponential():
    ds = CallableDS(lambda x: -2.0 * x, np.zeros(2))
    path = rollout(ds, np.array([[1.0, -1.0], [2.0, 0.0]]), np.array([0.01, 0.02]), 50)
    assert path.shape == (2, 51, 2)
    np.testing.assert_allclose(path[0, -1], np.exp(-2.0 * 0.5) * np.array([1.0, -1.0]), rtol=1e-8)
    np.testing.assert_allclose(path[1, -1], np.exp(-2.0 * 1.0) * np.array([2.0, 0.0]), rtol=1e-7)


# --- LASA, CLI handler, plots --------------------------------------------------------


@pytest.mark.slow
def test_learns_a_lasa_shape():
    shape = load_lasa("Worm")
    assert len(shape.trajectories) == 7
    model = fit_seds(
        shape.trajectories,
        float(np.mean(shape.dts)),
        4,
        velocities=shape.velocities,
        max_samples=700,
        max_iterations=300,
    )
    assert_stable(model)
    errors = reproduction_errors(model, shape.trajectories, shape.velocities, shape.dts)
    assert errors.swept_error_area < 100.0  # [mm^2], measured 55
    assert errors.dtw_distance < 2.0  # [mm], measured 1.02
    starts = np.concatenate(
        [np.stack([t[0] for t in shape.trajectories]), box_starts(shape.trajectories, 50, 0.1, 0)]
    )
    result = convergence(model, starts, dt=0.02, duration=30.0, tolerance=0.5)
    assert result.converged.all(), result.final_distances.max()
