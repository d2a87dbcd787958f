"""Randomized benchmark suite: drawing scenarios (rwoa.bench.generate), backends, running
the suite (rwoa.bench.suite) and its report (rwoa.bench.report)."""

import functools
import json
import math
import operator
import sys
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from rwoa.bench.backends import LocalBackend, RayBackend, import_ray, make_backend
from rwoa.bench.generate import (
    CATEGORIES,
    SuiteConfig,
    generate_scenario,
    generate_scenarios,
    scenario_id,
    scenario_rng,
)
from rwoa.bench.panda_geometry import BODY_POINTS
from rwoa.bench.results import comparable, read_results_csv, result_columns
from rwoa.bench.suite import DEFAULT_METHODS, run_suite
from rwoa.errors import InvalidInput, RwoaError
from rwoa.methods import method_names
from rwoa.robot import RobotModel, load_robot


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


@pytest.fixture(scope="module")
def quick_suite(tmp_path_factory: pytest.TempPathFactory):
    """The CI suite: 10 quick scenarios, all five methods, 2 local worker processes."""
    out = tmp_path_factory.mktemp("suite")
    report = run_suite(
        10, 0, DEFAULT_METHODS, out, backend="local", workers=2, progress=False, quick=True
    )
    return out, report


# --- configuration and seeding -----------------------------------------------------------
def test_scenario_rng_is_per_scenario():
    assert scenario_id(7) == "s0007"
    a = scenario_rng(0, 5).random(4)
    np.testing.assert_array_equal(a, scenario_rng(0, 5).random(4))
    assert not np.allclose(a, scenario_rng(0, 6).random(4))
    assert not np.allclose(a, scenario_rng(1, 5).random(4))
    # the same stream as spawning the seed's SeedSequence
    spawned = np.random.SeedSequence(0).spawn(6)[5]
    np.testing.assert_array_equal(a, np.random.default_rng(spawned).random(4))


@pytest.mark.slow
def test_same_seed_same_scenarios_in_any_order(panda: RobotModel):
    first = [s.to_dict() for s in generate_scenarios(4, 3, robot=panda)]
    again = [s.to_dict() for s in generate_scenarios(4, 3, robot=panda)]
    assert json.dumps(first) == json.dumps(again)
    alone = generate_scenario(panda, 3, 2).to_dict()  # without drawing 0 and 1 first
    assert json.dumps(alone) == json.dumps(first[2])
    other_seed = generate_scenario(panda, 4, 2).to_dict()
    assert other_seed["table"] != first[2]["table"]


def test_toml_round_trip(panda: RobotModel, tmp_path: Path):
    scenario = generate_scenario(panda, 0, 1)
    text = scenario.to_toml()
    assert tomllib.loads(text) == scenario.table  # floats written exactly
    path = tmp_path / "s.toml"
    path.write_text(text)
    from rwoa.sim.scenario import load_scenario

    loaded = load_scenario(path, panda)
    direct = scenario.to_scenario()
    setup_file, setup_direct = loaded.episode_setup(panda), direct.episode_setup(panda)
    np.testing.assert_array_equal(setup_file.q0, setup_direct.q0)
    np.testing.assert_array_equal(setup_file.target_position, setup_direct.target_position)
    for a, b in zip(setup_file.obstacles, setup_direct.obstacles, strict=True):
        np.testing.assert_array_equal(a.at(1.3).center, b.at(1.3).center)
        np.testing.assert_array_equal(a.shape.margin, b.shape.margin)


@pytest.mark.slow
def test_generated_scenarios_meet_the_contract(panda: RobotModel):
    """200 scenarios: ranges, categories, and nothing inside the robot at t = 0."""
    config = SuiteConfig()
    scenarios = generate_scenarios(200, 0, config, backend=LocalBackend(workers=2))
    assert [s.scenario_id for s in scenarios] == [scenario_id(i) for i in range(200)]
    categories = {c: 0 for c in CATEGORIES}
    lower, upper = np.asarray(panda.q_lower), np.asarray(panda.q_upper)
    for scenario in scenarios:
        categories[scenario.category] += 1
        parsed = scenario.to_scenario()
        setup = parsed.episode_setup(panda)
        assert np.all(setup.q0 > lower) and np.all(setup.q0 < upper)
        start = panda.ee_pose(setup.q0)
        np.testing.assert_allclose(setup.target_rotation, start.rotation)
        distance = np.linalg.norm(setup.target_position - start.position)
        assert 0.2 <= distance <= 0.6
        count = len(setup.obstacles)
        assert 1 <= count <= 5 and (count >= 2 or scenario.category != "both")
        assert scenario.static_count <= 1
        parts = {c.part for c in scenario.crossings}
        if scenario.category == "ee":
            assert parts == {"ee"}
        elif scenario.category == "body":
            assert parts <= set(BODY_POINTS)
        else:
            assert "ee" in parts and parts & set(BODY_POINTS)
        for moving, crossing in zip(setup.obstacles, scenario.crossings, strict=True):
            axes = moving.shape.axes
            assert np.all(axes >= 0.05 - 1e-12) and np.all(axes <= 0.25 + 1e-12)
            speed = np.linalg.norm(moving.at(0.0).linear_velocity)
            if crossing.static:
                assert speed == 0.0
            else:
                assert 0.1 <= speed <= 2.0
                # the center passes the aimed-at point at the crossing time
                np.testing.assert_allclose(moving.at(crossing.time_s).center, crossing.point)
            reach = 0.0 if crossing.static else np.max((moving.shape.margin - 1) * axes)
            clearance = panda.clearance(setup.q0, [moving.at(0.0)]).minimum
            assert clearance > reach + config.spawn_clearance_m  # nothing spawns inside
    assert all(n >= 40 for n in categories.values())
    assert sum(s.static_count for s in scenarios) >= 5
    # independent check with MuJoCo's geometry on some of them
    from rwoa.sim import KinematicSimulator, SimOptions

    for scenario in scenarios[:8]:
        setup = scenario.to_scenario().episode_setup(panda)
        simulator = KinematicSimulator(panda, setup.obstacles, SimOptions(physics_rate_hz=500.0))
        simulator.reset(setup.q0)
        measured = simulator.clearance()
        assert np.min(np.minimum(measured.ee, measured.body)) > config.spawn_clearance_m


def test_obstacles_never_touch_the_base(panda: RobotModel):
    """Links 0-1 cannot dodge: no obstacle comes near link 1 during the episode (link 0
    is not in the distance model; the capsule test above covers its shape)."""
    for scenario in generate_scenarios(6, 2, robot=panda):
        setup = scenario.to_scenario().episode_setup(panda)
        for t in np.arange(0.0, setup.duration_s, 0.02):
            pairs = panda.pair_distances(setup.q0, [m.at(float(t)) for m in setup.obstacles])
            base = [p.distance for p in pairs if p.link in ("panda_link0", "panda_link1")]
            assert min(base, default=math.inf) > 0.0


# --- backends -----------------------------------------------------------------------------
def test_local_backend_keeps_task_order_and_raises():
    tasks = list(range(7))
    setup = functools.partial(int, 3)  # context: 3
    assert LocalBackend(workers=2).map(setup, operator.mul, tasks) == [3 * t for t in tasks]
    assert LocalBackend(workers=1).map(setup, operator.mul, tasks) == [3 * t for t in tasks]
    with pytest.raises(ZeroDivisionError):
        LocalBackend(workers=2).map(setup, operator.truediv, [1, 0, 2])
    with pytest.raises(InvalidInput):
        LocalBackend(workers=0)
    with pytest.raises(InvalidInput):
        LocalBackend(start_method="fork")
    with pytest.raises(InvalidInput):
        make_backend("dask")
    assert isinstance(make_backend("ray", 2), RayBackend)


def test_missing_ray_says_how_to_install(monkeypatch: pytest.MonkeyPatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    with pytest.raises(RwoaError, match="pip install"):
        import_ray()


# --- the suite ----------------------------------------------------------------------------
@pytest.mark.slow
def test_quick_suite_writes_results_and_report(quick_suite: tuple[Path, dict[str, Any]]):
    out, report = quick_suite
    rows = read_results_csv(out / "results.csv")
    assert len(rows) == 10 * len(DEFAULT_METHODS)
    header = (out / "results.csv").read_text().splitlines()[0].split(",")
    assert tuple(header) == result_columns()
    keys = [(r["scenario_id"], DEFAULT_METHODS.index(r["method"])) for r in rows]
    assert keys == sorted(keys)  # sorted by scenario id, then method order
    assert {r["seed"] for r in rows} == {0}
    assert all(r["error"] is None for r in rows), [r["error"] for r in rows if r["error"]]
    assert comparable(rows) == comparable(report["rows"])  # the file holds the report's rows
    for r in rows:
        assert r["collision"] == (r["ee_collision"] or r["body_collision"])
        assert r["collision"] == (r["min_clearance_m"] < 0)
        assert r["duration_s"] == 3.0 and r["control_rate_hz"] == 100.0
        assert (r["failure_mode"] is None) == (not r["collision"] and r["reached"])
    # every scenario aims its obstacles at the robot: without avoidance most collide
    none = report["summary"]["none"]
    assert none["runs"] == 10 and none["collision_free_pct"] <= 50.0
    for method in DEFAULT_METHODS:
        s = report["summary"][method]
        assert 0.0 <= s["success_pct"] <= min(s["collision_free_pct"], s["reached_pct"])
        failed = {f["scenario_id"] for f in report["failures"][method]}
        assert len(failed) == round((100.0 - s["success_pct"]) / 10.0)
    text = (out / "report.md").read_text()
    for section in (
        "## Results per method",
        "## Success (collision-free and reached) by category",
        "## Failure modes",
        "## Failures another method avoided",
        "## Failures by method",
    ):
        assert section in text
    for method in DEFAULT_METHODS:
        assert f"| {method} |" in text and f"### {method}:" in text
    for name in ("success_rates.png", "min_clearance.png", "report.json", "scenarios.json"):
        assert (out / name).stat().st_size > 0
    assert len(list((out / "scenarios").glob("s*.toml"))) == 10
    saved = json.loads((out / "report.json").read_text())
    assert saved["summary"] == report["summary"] and "rows" not in saved


@pytest.mark.slow
def test_ray_backend_gives_the_local_results(
    quick_suite: tuple[Path, dict[str, Any]], tmp_path: Path
):
    ray = pytest.importorskip("ray")
    _, local = quick_suite
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        report = run_suite(
            3, 0, DEFAULT_METHODS, tmp_path, backend="ray", workers=2, progress=False, quick=True
        )
    finally:
        ray.shutdown()
    assert report["backend"] == "ray"
    # the first 3 scenarios of the 10-scenario local run: same scenarios, same results
    expected = [r for r in local["rows"] if r["scenario_id"] in ("s0000", "s0001", "s0002")]
    assert comparable(report["rows"]) == comparable(expected)
    assert report["scenarios"] == local["scenarios"][:3]


def test_suite_rejects_bad_arguments():
    assert DEFAULT_METHODS == method_names()  # the one registry
    with pytest.raises(InvalidInput):
        run_suite(0)
    with pytest.raises(InvalidInput):
        run_suite(1, methods=["rwoa", "nope"])
    with pytest.raises(InvalidInput):
        run_suite(1, simulator="bullet")
    with pytest.raises(InvalidInput):
        run_suite(1, config=SuiteConfig(), quick=True)


@pytest.mark.slow
def test_cli_bench_suite(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    from rwoa.cli import main

    out = tmp_path / "cli"
    argv = ["bench", "suite", "--scenarios", "1", "--methods", "none,rwoa", "--workers", "1"]
    argv += ["--sim", "kinematic", "--out", str(out), "--no-progress"]
    assert main(argv) == 0
    assert "coll.-free %" in capsys.readouterr().out
    rows = read_results_csv(out / "results.csv")
    assert [(r["method"], r["simulator"]) for r in rows] == [
        ("none", "kinematic"),
        ("rwoa", "kinematic"),
    ]
    assert main(["bench", "suite", "--methods", "rwoa,bogus", "--out", str(out)]) == 2
