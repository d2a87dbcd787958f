"""rwoa.ds.learn: one fit entry for every learner, and model files that name their learner."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rwoa.ds import DEFAULT_METHOD, METHODS, SEDS, DiffeomorphicDS, fit_ds, load_ds
from rwoa.ds.learn import learner_of
from rwoa.errors import InvalidInput


def arcs(count: int = 3, dt: float = 0.01) -> list[np.ndarray]:
    """Quarter circles of radius 1-1.2 ending at (0, 0), sampled at rest-to-rest pace."""
    s = np.linspace(0.0, 1.0, 201)
    phase = s**2 * (3 - 2 * s)
    paths = []
    for index in range(count):
        radius = 1.0 + 0.1 * index
        angle = 0.5 * np.pi * phase
        paths.append(radius * np.stack([np.cos(angle) - 1.0, np.sin(angle)], axis=1)[::-1])
    return [path - path[-1] for path in paths]


def test_default_is_the_diffeomorphic_learner_and_seds_is_selectable():
    assert DEFAULT_METHOD == "diffeomorphic" and set(METHODS) == {"diffeomorphic", "seds"}
    demos = arcs()
    model = fit_ds(demos, 0.01, max_layers=100, stages=2, targets="chord")
    assert isinstance(model, DiffeomorphicDS)
    seds = fit_ds(demos, 0.01, method="seds", n_components=2, max_iterations=20)
    assert isinstance(seds, SEDS) and seds.n_components == 2
    assert isinstance(fit_ds(demos, 0.01, method="seds", max_iterations=5), SEDS)


def test_bad_method_and_options_raise():
    with pytest.raises(InvalidInput, match="method"):
        fit_ds(arcs(), 0.01, method="gmr")
    with pytest.raises(InvalidInput, match="n_components"):
        fit_ds(arcs(), 0.01, n_components=3)  # a SEDS option given to the default learner
    with pytest.raises(InvalidInput, match="targets"):
        fit_ds(arcs(), 0.01, targets="curve")


def test_model_files_carry_their_learner(tmp_path: Path):
    demos = arcs()
    diffeo = fit_ds(demos, 0.01, max_layers=50, stages=1, targets="arc")
    seds = fit_ds(demos, 0.01, method="seds", n_components=1, max_iterations=5)
    points = np.random.default_rng(0).normal(size=(5, 2))
    for model, name in ((diffeo, "diffeomorphic"), (seds, "seds")):
        path = model.save(tmp_path / f"{name}.npz")
        assert learner_of(path) == name
        loaded = load_ds(path)
        assert type(loaded) is type(model)
        np.testing.assert_allclose(loaded(points), model(points), rtol=1e-12)
    # a SEDS file written before files named their learner
    with np.load(tmp_path / "seds.npz") as archive:
        legacy = {name: archive[name] for name in archive.files if name != "learner"}
    np.savez(tmp_path / "legacy.npz", **legacy)
    assert isinstance(load_ds(tmp_path / "legacy.npz"), SEDS)
    np.savez(tmp_path / "unknown.npz", learner=np.array("lpv"))
    with pytest.raises(InvalidInput, match="learner"):
        load_ds(tmp_path / "unknown.npz")
    with pytest.raises(InvalidInput, match="path"):
        load_ds(tmp_path / "absent.npz")


def test_learn_ds_command_picks_the_learner(tmp_path: Path):
    from rwoa.cli import learn_ds_command

    demos = tmp_path / "demos.npz"
    np.savez(demos, **{f"traj_{i}": t for i, t in enumerate(arcs())})
    summary = learn_ds_command(str(demos), None, str(tmp_path / "default.npz"), dt=0.01)
    assert summary["method"] == "diffeomorphic" and summary["layers"] >= 1
    assert isinstance(load_ds(tmp_path / "default.npz"), DiffeomorphicDS)
    summary = learn_ds_command(str(demos), 1, str(tmp_path / "seds.npz"), "mse", 0.01)
    assert summary["method"] == "seds" and summary["components"] == 1
    assert isinstance(load_ds(tmp_path / "seds.npz"), SEDS)
    with pytest.raises(InvalidInput, match="SEDS only"):
        learn_ds_command(str(demos), 2, str(tmp_path / "x.npz"), dt=0.01, method="diffeomorphic")
