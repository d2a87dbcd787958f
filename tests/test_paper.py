"""Section VI of the paper: the outcome table in both simulators (design.md §3)."""

import json

import pytest

from rwoa.experiments import paper_outcome, run_paper

EXPECTED = {"none": True, "ds": True, "rwoa": True}


@pytest.mark.parametrize("simulator", ["kinematic", "mujoco"])
def test_paper_outcome_panda(simulator, tmp_path):
    summary = run_paper(tmp_path, "paper", simulator, progress=False)
    methods = summary["methods"]
    # none: EE and body collide; ds: EE clear, body collides; rwoa: clear and reached.
    assert methods["none"]["ee_collision"] and methods["none"]["body_collision"]
    assert not methods["ds"]["ee_collision"] and methods["ds"]["body_collision"]
    assert not methods["rwoa"]["collision"] and methods["rwoa"]["reached"]
    assert methods["rwoa"]["final_position_error_m"] <= 0.01
    assert methods["rwoa"]["final_orientation_error_rad"] <= 0.035
    assert summary["outcome"] == EXPECTED
    written = json.loads((tmp_path / "summary.json").read_text())
    assert set(written["methods"]) == {"none", "ds", "rwoa"}
    for method in ("none", "ds", "rwoa"):
        assert (tmp_path / method / "metrics.json").is_file()
        assert (tmp_path / method / "trajectory.npz").is_file()
    assert (tmp_path / "comparison.png").stat().st_size > 20_000


def test_paper_outcome_talos_arm_with_torso():
    summary = run_paper(None, "paper_talos", "kinematic", progress=False)
    assert summary["outcome"] == EXPECTED


def test_paper_outcome_checker():
    clear = {"ee_collision": False, "body_collision": False, "collision": False, "reached": True}
    hit = {"ee_collision": True, "body_collision": True, "collision": True, "reached": True}
    assert paper_outcome({"none": hit, "ds": hit, "rwoa": clear}) == {
        "none": True,
        "ds": False,
        "rwoa": True,
    }
    assert paper_outcome({"rwoa": {**clear, "reached": False}}) == {"rwoa": False}


def test_scenario_with_a_learned_seds_ds():
    from rwoa.ds import SEDS
    from rwoa.experiments import load, run_scenario

    scenario = load("seds_reach")
    assert isinstance(scenario.make_ds(), SEDS)
    metrics = run_scenario(scenario, "rwoa", "kinematic", progress=False).metrics
    assert not metrics["collision"] and metrics["reached"]
