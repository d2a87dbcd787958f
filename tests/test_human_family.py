"""The suite's human family (rwoa.bench.human): person- and hand-sized ellipsoids at the
ISO/TS 15066 approach speeds, that pass, stop, turn or linger; drawn with the default
family's checks; the default family unchanged; `rwoa bench suite --family human`."""

import numpy as np
import pytest

from rwoa.bench.families import draw_scenario
from rwoa.bench.generate import generate_scenario
from rwoa.bench.human import (
    BODY_SPEED_MPS,
    HAND_AXES_M,
    HAND_SPEED_MPS,
    HUMAN_CATEGORIES,
    SIZE_SCALE,
    TORSO_AXES_M,
)
from rwoa.bench.suite import run_suite
from rwoa.bench.suite_config import SuiteConfig
from rwoa.errors import InvalidInput
from rwoa.obstacles import ConstantVelocity, Waypoints
from rwoa.robot import load_robot

HUMAN = SuiteConfig(family="human")
COUNT = 8


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


@pytest.fixture(scope="module")
def scenarios(panda):
    return [draw_scenario(panda, 0, i, HUMAN) for i in range(COUNT)]


def _moving(scenario):
    return scenario.to_scenario("kinematic").obstacles


def _segment_speeds(motion):
    """Speeds [m/s] of every stretch of a motion (constant velocity: one)."""
    if isinstance(motion, ConstantVelocity):
        return [float(np.linalg.norm(motion.velocity))]
    assert isinstance(motion, Waypoints)
    steps = np.linalg.norm(np.diff(motion.positions, axis=0), axis=1)
    return list(steps / np.diff(motion.times))


def test_human_scenarios_are_deterministic_per_seed(panda, scenarios):
    assert draw_scenario(panda, 0, 3, HUMAN).to_dict() == scenarios[3].to_dict()
    assert draw_scenario(panda, 1, 3, HUMAN).to_dict() != scenarios[3].to_dict()
    assert {s.category for s in scenarios} <= set(HUMAN_CATEGORIES)
    assert len({s.category for s in scenarios}) >= 3
    assert all(s.description.startswith(f"human {s.category}") for s in scenarios)


def test_speeds_are_the_iso_values_and_sizes_a_torso_or_a_hand(scenarios):
    shapes = set()
    for scenario in scenarios:
        for moving, table in zip(_moving(scenario), scenario.table["obstacles"], strict=True):
            torso = "torso" in table["name"]
            shapes.add("torso" if torso else "hand")
            iso = BODY_SPEED_MPS if torso else HAND_SPEED_MPS
            speeds = _segment_speeds(moving.motion)
            assert any(v > 0 for v in speeds)
            for speed in speeds:  # every moving stretch at the ISO speed, or standing
                assert speed == pytest.approx(iso, rel=1e-9) or speed == 0.0
            ratio = np.asarray(moving.shape.axes) / np.array(TORSO_AXES_M if torso else HAND_AXES_M)
            assert np.allclose(ratio, ratio[0]) and SIZE_SCALE[0] <= ratio[0] <= SIZE_SCALE[1]
            if torso:  # a person walks: horizontal motion, upright
                for t in np.linspace(0.0, 6.0, 13):
                    assert moving.motion.state(float(t)).linear_velocity[2] == pytest.approx(0)
                assert moving.at(0.0).rotation[2, 2] == pytest.approx(1.0)
    assert shapes == {"torso", "hand"}


def test_stop_turn_and_linger_do_what_they_say(scenarios):
    seen = set()
    for scenario in scenarios:
        for moving, table in zip(_moving(scenario), scenario.table["obstacles"], strict=True):
            kind = table["name"].split("(")[1].rstrip(")")
            motion, seen = moving.motion, seen | {kind}
            if kind == "pass":
                assert isinstance(motion, ConstantVelocity)
                continue
            assert isinstance(motion, Waypoints)
            if kind == "stop":  # comes, then stands there to the end
                assert len(motion.times) == 2
                assert np.all(motion.state(motion.times[-1] + 1.0).linear_velocity == 0)
            elif kind == "turn":  # comes, then leaves in another direction
                first, second = np.diff(motion.positions, axis=0)
                cosine = first @ second / np.linalg.norm(first) / np.linalg.norm(second)
                assert np.cos(np.radians(150)) - 1e-9 <= cosine <= np.cos(np.radians(60)) + 1e-9
            else:  # linger: comes, stays, goes back where it came from
                assert kind == "linger" and len(motion.times) == 4
                np.testing.assert_allclose(motion.positions[1], motion.positions[2])
                np.testing.assert_allclose(motion.positions[3], motion.positions[0])
                assert 0.5 <= motion.times[2] - motion.times[1] <= 1.5
    assert seen == set(HUMAN_CATEGORIES)


def test_drawn_human_scenarios_keep_the_generator_safety_checks(panda, scenarios):
    bound = HUMAN.margin_envelope_m + HUMAN.spawn_clearance_m
    for scenario in scenarios:
        parsed = scenario.to_scenario("kinematic")
        q0 = np.asarray(scenario.table["q0"])
        start = [m.at(0.0) for m in parsed.obstacles]
        assert panda.clearance(q0, start).minimum > bound  # nothing starts near the arm
        target = np.asarray(scenario.table["target"]["position"])
        assert target[2] >= HUMAN.min_target_height_m


def test_the_default_family_draws_what_it_drew_before(panda):
    before = generate_scenario(panda, 0, 0)
    assert generate_scenario(panda, 0, 0, SuiteConfig(family="default")).to_dict() == (
        before.to_dict()
    )
    # seed 0, scenario 0, as drawn before families existed
    assert before.category == "both" and before.obstacle_count == 5
    np.testing.assert_allclose(before.table["q0"][:2], [0.7002584241955003, -0.6857577524382606])
    np.testing.assert_allclose(
        before.table["obstacles"][0]["axes"],
        [0.1629930772687801, 0.23609012501505144, 0.2296266492353478],
    )
    with pytest.raises(InvalidInput):
        SuiteConfig(family="people")
    with pytest.raises(InvalidInput):  # the default generator draws the default family only
        generate_scenario(panda, 0, 0, HUMAN)


def test_the_suite_runs_the_human_family(tmp_path):
    report = run_suite(
        1,
        0,
        ["none"],
        tmp_path,
        workers=1,
        simulator="kinematic",
        progress=False,
        quick=True,
        family="human",
    )
    assert report["config"]["family"] == "human"
    (row,) = report["rows"]
    assert row["category"] in HUMAN_CATEGORIES and row["error"] is None
    assert set(report["by_category"]["none"]) == {row["category"]}
    assert "floor collision %" in (tmp_path / "report.md").read_text()
    assert isinstance(row["floor_collision"], bool) and isinstance(row["self_collision"], bool)
