"""The suite's oracle: the spline basis and the cost's gradient (rwoa.bench.oracle), the
replay verifier and the avoidance summary (rwoa.bench.oracle_verify), one search end to
end (rwoa.bench.oracle_run) and the report section (rwoa.bench.oracle_report)."""

import numpy as np
import pytest

from rwoa.bench.nominal_path import NominalPath
from rwoa.bench.oracle import (
    OracleParams,
    knot_times,
    make_problem,
    sample_trajectory,
    spline_basis,
    trajectory_cost,
)
from rwoa.bench.oracle_report import compare_methods, oracle_markdown
from rwoa.bench.oracle_run import LABELS, solve_setup
from rwoa.bench.oracle_verify import (
    PlaybackController,
    avoidance_summary,
    velocity_schedule,
    verify_trajectory,
)
from rwoa.errors import InvalidInput
from rwoa.obstacles import MovingObstacle, Obstacle, Static
from rwoa.robot import load_robot
from rwoa.sim.episode import EpisodeSetup

DURATION_S = 2.0
PARAMS = OracleParams(arrival_s=1.5, budget_s=20.0, max_starts=3)


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


def _sphere(center, radius: float) -> MovingObstacle:
    shape = Obstacle(center=np.zeros(3), axes=np.full(3, radius))
    return MovingObstacle(shape, Static(np.asarray(center, dtype=float)))


def _setup(panda, obstacles) -> tuple[EpisodeSetup, np.ndarray]:
    q0 = np.array(panda.q_default, dtype=float)
    q_goal = q0 + np.array([0.3, 0.15, 0.0, 0.2, 0.0, -0.1, 0.0])
    goal = panda.ee_pose(q_goal)
    setup = EpisodeSetup(
        q0=q0,
        obstacles=tuple(obstacles),
        duration_s=DURATION_S,
        control_rate_hz=100.0,
        physics_rate_hz=500.0,
        target_position=goal.position,
        target_rotation=goal.rotation,
    )
    return setup, q_goal


def _straight(panda, setup, q_goal) -> np.ndarray:
    """Control-time positions of the spline through the straight joint path."""
    problem = make_problem(panda, setup.q0, q_goal, setup.obstacles, DURATION_S, PARAMS)
    fraction = np.linspace(0.0, 1.0, PARAMS.knots + 2)[1:-1, None]
    interior = setup.q0 + fraction * (q_goal - setup.q0)
    times = np.arange(setup.control_steps + 1) * setup.control_dt
    return sample_trajectory(problem, PARAMS, interior, times)


def test_spline_basis_interpolates_the_knots_and_holds():
    knots, arrival = 4, 2.0
    times = knot_times(knots, arrival)
    basis = spline_basis(np.concatenate([times, [2.5, 3.0]]), knots, arrival)
    np.testing.assert_allclose(basis.position[: knots + 2], np.eye(knots + 2), atol=1e-12)
    np.testing.assert_allclose(basis.position[-2:], np.eye(knots + 2)[[-1, -1]])
    np.testing.assert_allclose(basis.velocity[[0, knots + 1]], 0.0, atol=1e-12)  # clamped
    np.testing.assert_allclose(basis.velocity[-2:], 0.0)
    np.testing.assert_allclose(basis.acceleration[-2:], 0.0)
    # the velocity basis is the derivative of the position basis (central differences)
    t = np.random.default_rng(0).uniform(0.1, 1.9, 5)
    h = 1e-6
    numeric = (
        spline_basis(t + h, knots, arrival).position - spline_basis(t - h, knots, arrival).position
    ) / (2 * h)
    np.testing.assert_allclose(spline_basis(t, knots, arrival).velocity, numeric, atol=1e-6)


def test_a_replan_starts_at_the_arm_moving_at_its_velocity_and_ends_at_rest(panda):
    setup, q_goal = _setup(panda, [])
    dq0 = np.array([0.4, -0.3, 0.2, 0.5, -0.1, 0.3, 0.6])
    params = OracleParams(arrival_s=1.5, knots=3)
    problem = make_problem(panda, setup.q0, q_goal, (), DURATION_S, params, dq0=dq0)
    fraction = np.linspace(0.0, 1.0, params.knots + 2)[1:-1, None]
    interior = setup.q0 + fraction * (q_goal - setup.q0)
    h = 1e-6
    q = sample_trajectory(problem, params, interior, np.array([0.0, h, 1.5 - h, 1.5, 2.0]))
    np.testing.assert_allclose(q[0], setup.q0, atol=1e-12)
    np.testing.assert_allclose((q[1] - q[0]) / h, dq0, rtol=1e-4)  # moving at dq0
    np.testing.assert_allclose(q[3], q_goal, atol=1e-12)
    np.testing.assert_allclose((q[3] - q[2]) / h, 0.0, atol=1e-4)  # at rest at arrival
    np.testing.assert_allclose(q[4], q_goal, atol=1e-12)  # and held
    # the cost's samples carry the same motion: at rest, the first sample's velocity is
    # 0; moving, dq0
    basis_velocity = problem.basis.velocity @ np.vstack([setup.q0, interior, q_goal])
    np.testing.assert_allclose(basis_velocity[0] + problem.start_motion[1][0], dq0, atol=1e-9)
    with pytest.raises(InvalidInput, match="dq0"):
        make_problem(panda, setup.q0, q_goal, (), DURATION_S, params, dq0=np.full(7, np.nan))


@pytest.mark.parametrize("dq0", [None, (0.2, -0.1, 0.1, 0.3, 0.0, 0.1, 0.2)])
def test_cost_gradient_matches_finite_differences(panda, dq0):
    setup, q_goal = _setup(panda, [])
    x_mid = panda.ee_position(0.5 * (setup.q0 + q_goal))
    setup, q_goal = _setup(panda, [_sphere(x_mid, 0.06)])
    params = OracleParams(arrival_s=1.5, knots=3, sample_rate_hz=10.0)
    dq0 = None if dq0 is None else np.array(dq0)  # at rest, or a re-plan from a moving arm
    problem = make_problem(panda, setup.q0, q_goal, setup.obstacles, DURATION_S, params, dq0=dq0)
    rng = np.random.default_rng(3)
    fraction = np.linspace(0.0, 1.0, params.knots + 2)[1:-1, None]
    x = (setup.q0 + fraction * (q_goal - setup.q0)).ravel() + rng.normal(scale=0.01, size=21)
    terms, grad = trajectory_cost(problem, x)
    assert terms.collision > 0.0  # the collision term is exercised
    # steps of 1e-4 rad: below ~1e-5 the distance queries' own tolerance shows
    for i in rng.choice(x.size, 6, replace=False):
        step = np.zeros_like(x)
        step[i] = 1e-4
        plus, _ = trajectory_cost(problem, x + step)
        minus, _ = trajectory_cost(problem, x - step)
        numeric = (plus.total - minus.total) / 2e-4
        assert grad[i] == pytest.approx(numeric, rel=1e-2, abs=1e-3)


def test_playback_controller_plays_the_schedule_then_stops():
    positions = np.array([[0.0, 0.0], [0.1, 0.0], [0.3, -0.1]])
    velocities = velocity_schedule(positions, 0.1)
    np.testing.assert_allclose(velocities, [[1.0, 0.0], [2.0, -1.0]])
    controller = PlaybackController(velocities, 0.1)
    np.testing.assert_allclose(controller.step(np.zeros(2), 0.1, [], 0.1), [2.0, -1.0])
    np.testing.assert_allclose(controller.step(np.zeros(2), 0.2, [], 0.1), [0.0, 0.0])


def test_free_scenario_is_feasible_and_verifies(panda):
    setup, q_goal = _setup(panda, [_sphere([1.5, 1.5, 1.5], 0.1)])
    outcome = solve_setup(panda, setup, q_goal, PARAMS, np.random.default_rng(0))
    assert outcome.label == "feasible"
    assert outcome.verification.verified and not outcome.verification.reasons
    metrics = outcome.verification.metrics
    assert metrics["reached"] and not metrics["collision"]
    assert metrics["min_clearance_m"] >= PARAMS.verify_margin_m
    assert outcome.verification.max_acceleration_ratio <= 1.0
    # an independent replay of the accepted positions verifies again
    again = verify_trajectory(panda, setup, outcome.positions, PARAMS.acceleration_limits)
    assert again.verified
    # the summary against a nominal path equal to the replay: no elbow displacement
    episode = outcome.verification.episode
    same = NominalPath(episode.physics.t, episode.physics.q, episode.ee_position, True)
    how = avoidance_summary(panda, episode, same)
    assert how["elbow_displacement_m"] == pytest.approx(0.0, abs=1e-9)
    assert not how["elbow_swing"]
    assert how["ee_path_deviation_m"] >= 0.0 and how["retreat_m"] >= 0.0


def test_colliding_trajectory_is_rejected(panda):
    setup, q_goal = _setup(panda, [])
    x_mid = panda.ee_position(0.5 * (setup.q0 + q_goal))
    setup, q_goal = _setup(panda, [_sphere(x_mid, 0.05)])
    positions = _straight(panda, setup, q_goal)
    verification = verify_trajectory(panda, setup, positions, PARAMS.acceleration_limits)
    assert not verification.verified
    assert verification.metrics["collision"]
    assert any(reason.startswith("collision") for reason in verification.reasons)


def test_limit_violations_are_rejected(panda):
    setup, q_goal = _setup(panda, [_sphere([1.5, 1.5, 1.5], 0.1)])
    positions = _straight(panda, setup, q_goal)
    jump = positions.copy()
    jump[1:] += np.array([0.05, 0, 0, 0, 0, 0, 0])  # 5 rad/s in one control period
    reasons = verify_trajectory(panda, setup, jump, PARAMS.acceleration_limits).reasons
    assert any("velocity limit" in r for r in reasons)
    assert any("acceleration limit" in r for r in reasons)


def test_blocked_target_is_unknown_never_infeasible(panda):
    setup, q_goal = _setup(panda, [])
    target = panda.ee_position(q_goal)
    setup, q_goal = _setup(panda, [_sphere(target, 0.12)])  # the target is inside it
    params = OracleParams(arrival_s=1.5, budget_s=3.0, max_starts=2, max_iterations=20)
    outcome = solve_setup(panda, setup, q_goal, params, np.random.default_rng(0))
    assert outcome.label == "unknown"
    assert outcome.positions is None
    assert set(LABELS) == {"feasible", "unknown"}


def test_params_are_validated(panda):
    with pytest.raises(InvalidInput, match="limit_scale"):
        OracleParams(limit_scale=1.5)
    with pytest.raises(InvalidInput, match="budget_s"):
        OracleParams(budget_s=0.0)
    setup, q_goal = _setup(panda, [])
    with pytest.raises(InvalidInput, match="arrival_s"):
        make_problem(panda, setup.q0, q_goal, (), 1.0, OracleParams(arrival_s=1.5))
    with pytest.raises(InvalidInput, match="acceleration_limits"):
        make_problem(panda, setup.q0, q_goal, (), 2.0, OracleParams(acceleration_limits=(1.0,)))


def test_comparison_and_markdown():
    feasible = {
        "label": "feasible",
        "off_path": True,
        "retreat": False,
        "wait": True,
        "elbow_swing": True,
        "elbow_displacement_m": 0.4,
        "ee_path_deviation_m": 0.3,
    }
    oracle_rows = [
        dict(feasible, scenario_id="s0000"),
        dict(feasible, scenario_id="s0001"),
        {"scenario_id": "s0002", "label": "unknown"},
    ]
    suite_rows = [
        {"scenario_id": "s0000", "method": "rwoa", "ok": True},
        {"scenario_id": "s0001", "method": "rwoa", "ok": False},
        {"scenario_id": "s0002", "method": "rwoa", "ok": False},
    ]
    comparison = compare_methods(oracle_rows, suite_rows, ["rwoa"], lambda row: row["ok"])
    entry = comparison["methods"]["rwoa"]
    assert comparison["feasible"] == 2
    assert (entry["feasible_runs"], entry["feasible_successes"]) == (2, 1)
    assert entry["feasible_success_pct"] == 50.0
    assert [f["oracle"] for f in entry["failures"]] == ["feasible", "unknown"]
    assert entry["failures"][0]["how"] == (
        "EE off path, wait, elbow swing 0.40 m, EE 0.30 m off the straight path"
    )
    report = {
        "comparison": comparison,
        "params": {"verify_margin_m": 0.01, "budget_s": 60.0},
        "wall_time_s": 1.0,
    }
    text = "\n".join(oracle_markdown(report))
    assert "| rwoa | 2 | 1 | 50.0 |" in text
    assert "s0002: oracle unknown" in text


def test_suite_with_oracle_writes_its_files_and_section(tmp_path):
    from rwoa.bench.oracle_report import ORACLE_COLUMNS
    from rwoa.bench.suite import run_suite

    params = OracleParams(arrival_s=2.0, budget_s=3.0, max_starts=1, max_iterations=10)
    report = run_suite(
        1,
        0,
        ["none"],
        tmp_path,
        workers=1,
        simulator="kinematic",
        progress=False,
        quick=True,
        oracle=params,
    )
    rows = report["oracle"]["rows"]
    assert [row["label"] in LABELS for row in rows] == [True]
    assert rows[0]["budget_s"] == 3.0 and rows[0]["wall_time_s"] < 30.0
    header = (tmp_path / "oracle.csv").read_text().splitlines()[0]
    assert header.split(",") == list(ORACLE_COLUMNS)
    text = (tmp_path / "report.md").read_text()
    section = text.split("## Oracle", 1)[1]
    assert "| oracle | " in section and "| none | " in section
    failures = report["oracle"]["comparison"]["methods"]["none"]["failures"]
    assert all(f["oracle"] in LABELS for f in failures)
