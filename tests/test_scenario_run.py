"""One method on one scenario (rwoa.scenario_run)."""

import json
from pathlib import Path

import pytest

from rwoa.ds import SEDS
from rwoa.scenario_run import as_scenario, load, run_scenario, scenario_params


@pytest.mark.slow
def test_scenario_with_a_learned_seds_ds():
    scenario = load("seds_reach")
    assert isinstance(scenario.make_ds(), SEDS)
    metrics = run_scenario(scenario, "rwoa", "kinematic", progress=False).metrics
    assert not metrics["collision"] and metrics["reached"]


def test_scenario_params_and_loading(tmp_path: Path):
    scenario = load("paper", check=False)
    params = scenario_params(scenario)
    assert params.influence_distance == 0.35  # the paper.toml [controller] table
    assert as_scenario(scenario) is scenario
    assert as_scenario("paper").name == scenario.name


@pytest.mark.slow
def test_run_scenario_writes_its_files(tmp_path: Path):
    result = run_scenario("paper", "rwoa", "kinematic", out_dir=tmp_path, progress=False)
    written = json.loads((tmp_path / "metrics.json").read_text())
    assert written["method"] == "rwoa" and written == json.loads(json.dumps(result.metrics))
    assert (tmp_path / "trajectory.npz").is_file() and (tmp_path / "episode.png").is_file()
