"""Section VI of the paper (rwoa.paper_experiment): the outcome table in both simulators
(design.md §3)."""

import json
from pathlib import Path

import numpy as np
import pytest

from rwoa.errors import InvalidInput
from rwoa.methods import PAPER_METHODS
from rwoa.paper_experiment import paper_outcome, run_paper, shift_obstacles
from rwoa.scenario_run import load

EXPECTED = {"none": True, "ds": True, "rwoa": True}


@pytest.mark.slow
@pytest.mark.parametrize("simulator", ["kinematic", "mujoco"])
def test_paper_outcome_panda(simulator: str, tmp_path: Path):
    summary = run_paper(tmp_path, "paper", simulator, progress=False)
    methods = summary["methods"]
    # none: EE and body collide; ds: EE clear, body collides; rwoa: clear and reached.
    assert methods["none"]["ee_collision"] and methods["none"]["body_collision"]
    assert not methods["ds"]["ee_collision"] and methods["ds"]["body_collision"]
    assert not methods["rwoa"]["collision"] and methods["rwoa"]["reached"]
    assert methods["rwoa"]["final_position_error_m"] <= 0.01
    assert methods["rwoa"]["final_orientation_error_rad"] <= 0.035
    assert summary["outcome"] == EXPECTED
    assert tuple(methods) == PAPER_METHODS  # the registry's three, in order
    written = json.loads((tmp_path / "summary.json").read_text())
    assert set(written["methods"]) == {"none", "ds", "rwoa"}
    for method in ("none", "ds", "rwoa"):
        assert (tmp_path / method / "metrics.json").is_file()
        assert (tmp_path / method / "trajectory.npz").is_file()
    assert (tmp_path / "comparison.png").stat().st_size > 20_000


@pytest.mark.slow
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


def test_shift_obstacles_moves_each_whole_motion():
    scenario = load("paper", check=False)
    offsets = np.arange(3.0 * len(scenario.obstacles)).reshape(-1, 3) / 100.0  # [m]
    shifted = shift_obstacles(scenario, offsets)
    for k, (before, after) in enumerate(zip(scenario.obstacles, shifted.obstacles, strict=True)):
        for t in (0.0, 1.7):
            np.testing.assert_allclose(after.at(t).center, before.at(t).center + offsets[k])
            np.testing.assert_array_equal(after.at(t).axes, before.at(t).axes)
    with pytest.raises(InvalidInput, match="offsets"):
        shift_obstacles(scenario, np.zeros((len(scenario.obstacles) + 1, 3)))
