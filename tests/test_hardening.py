"""Issue 13, item 4 (hardening): inputs that the constructors accepted made one step NaN
and left NaN in the controller. Every reproducer now raises the library's error naming
the field, or returns finite values; a good step after a failed one gives exactly what a
controller that never saw the bad call gives."""

import math

import numpy as np
import pytest

from rwoa import (
    InvalidInput,
    LinearDS,
    MovingObstacle,
    NonFiniteResult,
    Obstacle,
    RwoaError,
    Static,
    _layout,
)
from rwoa.control import WholeBodyController, make_controller
from rwoa.methods import method_names
from rwoa.robot import RobotModel, load_robot

Q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785])
DT = 0.01


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


@pytest.fixture(scope="module")
def ds(panda: RobotModel):
    return LinearDS(panda.ee_position(Q0) + np.array([0.05, 0.25, -0.1]), 1.5)


def near_ee(panda: RobotModel, offset: float = 0.1) -> np.ndarray:
    return panda.ee_position(Q0) + np.array([0.0, 0.0, offset])


def assert_same_state(controller: WholeBodyController, other: WholeBodyController):
    np.testing.assert_array_equal(controller.reference, other.reference)
    np.testing.assert_array_equal(controller.goal_rotation, other.goal_rotation)
    for mine, theirs in zip(controller.last, other.last, strict=True):
        if isinstance(mine, np.ndarray):
            np.testing.assert_array_equal(mine, theirs)
        else:
            assert mine == theirs


def test_the_constructors_reject_the_reproducers_values(panda: RobotModel):
    center = near_ee(panda)
    far = panda.ee_position(Q0) + [5.0, 0.0, 0.0]
    with pytest.raises(InvalidInput, match="axes"):
        Obstacle(center=far, axes=[1e-310] * 3)
    with pytest.raises(InvalidInput, match="axes"):
        Obstacle(center=center, axes=[1e300] * 3)
    with pytest.raises(InvalidInput, match="margin"):
        Obstacle(center=center, axes=[1e8] * 3, margin=100.0)
    with pytest.raises(InvalidInput, match="angular_velocity"):
        Obstacle(center=center, axes=[0.05] * 3, angular_velocity=[1e308, 0.0, 0.0])
    with pytest.raises(InvalidInput, match="linear_velocity"):
        Obstacle(center=center, axes=[0.05] * 3, linear_velocity=[0.0, 0.0, -1e308])
    moving = MovingObstacle(Obstacle(center=center, axes=[0.05] * 3), Static(center))
    for t in (float("nan"), float("inf"), "0.5", 1j):
        with pytest.raises(InvalidInput, match="t"):
            moving.at(t)
    np.testing.assert_array_equal(moving.at(np.float64(0.5)).center, center)
    # the ends of the allowed ranges still build
    Obstacle(center=center, axes=[1e-9, 1.0, 1e9], linear_velocity=[1e9, 0, 0])


def unchecked_obstacles(panda: RobotModel) -> dict[str, Obstacle]:
    """Snapshots that no constructor checks (with_pose and motion models are trusted) and
    that made the step non-finite: the reproducers' values, put in after construction."""
    shape = Obstacle(center=near_ee(panda), axes=[0.05] * 3)
    pose = (shape.center, shape.rotation, np.zeros(3), np.zeros(3))
    tiny = Obstacle(center=panda.ee_position(Q0) + [5.0, 0, 0], axes=[1e-9] * 3)
    huge = Obstacle(center=near_ee(panda), axes=[1e9] * 3)
    # what a motion's c(t) at t = 1e308 gave before MovingObstacle.at bounded t (MAX_TIME_S)
    inf_center = shape.with_pose(np.array([0.0, 0.0, np.inf]), *pose[1:])
    cases = {
        "nan center": shape.with_pose(np.full(3, np.nan), *pose[1:]),
        "inf center": inf_center,
        "linear velocity 1e308": shape.with_pose(pose[0], pose[1], [0, 0, -1e308], pose[3]),
        "angular velocity 1e308": shape.with_pose(pose[0], pose[1], pose[2], [1e308, 0, 0]),
    }
    for name, obstacle in (("axes 1e-310", tiny), ("axes 1e300", huge)):  # shape columns
        row = obstacle.kernel_row.copy()
        value = 1e-310 if name == "axes 1e-310" else 1e300
        row[_layout.SCALED_AXES : _layout.SCALED_AXES + 3] = value
        row[_layout.TRUE_AXES : _layout.TRUE_AXES + 3] = value
        fake = obstacle.with_pose(obstacle.center, obstacle.rotation, np.zeros(3), np.zeros(3))
        fake.__dict__["kernel_row"] = row
        cases[name] = fake
    return cases


@pytest.mark.parametrize("name", method_names())
def test_a_failed_step_keeps_the_controller_state(panda: RobotModel, ds: LinearDS, name: str):
    seen = {"raised": 0, "finite": 0}
    for label, obstacle in unchecked_obstacles(panda).items():
        for first in (True, False):  # the bad call first after reset, or after a good step
            controller, fresh = make_controller(name, panda, ds), make_controller(name, panda, ds)
            q = Q0 + 0.01
            if not first:
                controller.step(Q0, 0.0, [], DT)
                fresh.step(Q0, 0.0, [], DT)
            try:
                dq = controller.step(q, DT, [obstacle], DT)
            except RwoaError as error:
                assert isinstance(error, (InvalidInput, NonFiniteResult)), label
                assert error.field.startswith(("obstacles[0]", "dq", "reference")), error
                seen["raised"] += 1
                if first:
                    assert controller.last is None and controller.reference is None
                else:
                    assert_same_state(controller, fresh)
                expected = fresh.step(q, 2 * DT, [], DT)
                np.testing.assert_array_equal(controller.step(q, 2 * DT, [], DT), expected)
                assert_same_state(controller, fresh)
            else:
                assert np.isfinite(dq).all() and math.isfinite(sum(controller.reference)), label
                seen["finite"] += 1
    if name in ("ds", "rwoa", "apf", "neo"):  # the methods that read obstacles
        assert seen["raised"] >= 2, seen


def test_t_must_be_a_finite_real_number(panda: RobotModel, ds: LinearDS):
    controller = make_controller("rwoa", panda, ds)
    for t in (float("nan"), float("inf"), -float("inf"), "0.0", "abc", 1j, None):
        with pytest.raises(InvalidInput, match="^t: "):
            controller.step(Q0, t, [], DT)
        assert controller.last is None
    expected = make_controller("rwoa", panda, ds).step(Q0, 0.0, [], DT)
    for t in (0, np.float64(0.0), np.array(3.0)):  # any real number
        controller.reset()
        np.testing.assert_array_equal(controller.step(Q0, t, [], DT), expected)


def test_t_may_go_backward(panda: RobotModel, ds: LinearDS):
    # t stamps the snapshots; the reference is integrated over dt, so a restarted clock
    # gives the same commands as a continuing one
    forward, restarted = make_controller("rwoa", panda, ds), make_controller("rwoa", panda, ds)
    obstacle = [Obstacle(center=near_ee(panda, 0.15), axes=[0.05] * 3)]
    q = Q0.copy()
    for k, t in enumerate((0.0, 0.01, 0.02, 0.0, 0.01, -5.0)):
        dq = forward.step(q, k * DT, obstacle, DT)
        np.testing.assert_array_equal(restarted.step(q, t, obstacle, DT), dq)
        q = q + dq * DT


# --- issue 13, item 4: bounds, packed rows, raw errors, the CLI --------------------------
def test_powers_are_bounded() -> None:
    from rwoa.obstacles import MAX_POWER

    Obstacle(center=[0.0, 0.0, 0.0], axes=[0.1] * 3, powers=MAX_POWER)
    for powers in (MAX_POWER + 1, 10**8, [1, 2, 0], 1.5):
        with pytest.raises(InvalidInput, match="^powers: "):
            Obstacle(center=[0.0, 0.0, 0.0], axes=[0.1] * 3, powers=powers)


def test_mismatched_rows_in_evaluate_are_rejected(panda: RobotModel) -> None:
    """A row too few made evaluate ignore an obstacle 5 cm away; a narrower row was read
    past its end."""
    from rwoa.modulation import obstacle_rows

    close = Obstacle(center=near_ee(panda, 0.05), axes=[0.02] * 3)
    far = Obstacle(center=near_ee(panda, 3.0), axes=[0.02] * 3)
    rows = obstacle_rows([far, close])
    state = panda.evaluate(Q0, [far, close], 0.3, rows=rows)
    assert state.ee is not None
    for bad in (rows[:1], rows[:, :20], np.zeros((2, 30)), rows.tolist(), np.zeros((0, 29))):
        with pytest.raises(InvalidInput, match="^rows: "):
            panda.evaluate(Q0, [far, close], 0.3, rows=bad)


def test_packed_rows_of_the_wrong_width_are_rejected() -> None:
    from rwoa import modulated_velocity
    from rwoa.modulation import PackedObstacles

    for rows in (np.zeros((1, 20)), np.zeros(29), "rows", np.zeros((1, 29), dtype=int)):
        with pytest.raises(InvalidInput, match="^obstacles.rows: "):
            modulated_velocity(np.zeros(3), np.ones(3), PackedObstacles(rows))


@pytest.mark.parametrize(
    ("build", "field"),
    [
        (lambda: Obstacle(center=[0, 0, 0], axes=[0.1] * 3, orientation="abcd"), "orientation"),
        (
            lambda: Obstacle(center=[0, 0, 0], axes=[0.1] * 3, orientation=[1j, 0, 0, 0]),
            "orientation",
        ),
        (lambda: Obstacle(center="abc", axes=[0.1] * 3), "center"),
        (lambda: Obstacle(center=[0, 0, 0], axes=[0.1] * 3, reactivity=1j), "reactivity"),
        (
            lambda: __import__("rwoa").ConstantVelocity([0, 0, 0], [0, 0, 0], [0, 0, 1e177]),
            "angular_velocity",
        ),
        (lambda: __import__("rwoa").ConstantVelocity([0, 0, 0], [1e300, 0, 0]), "velocity"),
        (
            lambda: __import__("rwoa").ConstantAngularVelocity([0, 0, 0], [0, 1e12, 0]),
            "angular_velocity",
        ),
        (lambda: __import__("rwoa").Sinusoid([0, 0, 0], [1.0, 0, 0], 1e300), "frequency"),
        (lambda: __import__("rwoa").Sinusoid([0, 0, 0], [1e9, 0, 0], 10.0), "amplitude"),
        (lambda: __import__("rwoa").Waypoints([0.0, 1e-300], [[0, 0, 0], [1, 0, 0]]), "positions"),
        (lambda: __import__("rwoa").modulated_velocity("", None, []), "x"),
        (lambda: __import__("rwoa").modulated_velocity([0, 0, 0], [1j, 0, 0], []), "f_x"),
    ],
)
def test_raw_errors_become_invalid_input(build, field: str) -> None:  # noqa: ANN001
    with pytest.raises(InvalidInput) as error:
        build()
    assert error.value.field == field


def test_times_beyond_the_bound_are_rejected() -> None:
    from rwoa import ConstantAngularVelocity
    from rwoa.obstacles import MAX_TIME_S

    spinning = MovingObstacle(
        Obstacle(center=[0, 0, 0], axes=[0.1] * 3), ConstantAngularVelocity([0, 0, 0], [0, 0, 2.0])
    )
    assert np.isfinite(spinning.at(-MAX_TIME_S).kernel_row).all()
    with pytest.raises(InvalidInput, match="^t: "):
        spinning.at(-1e308)  # sin(2e308) was a math domain error


def _paper_variant(tmp_path, old: str, new: str):
    from rwoa.sim.scenario import scenario_path

    text = scenario_path("paper").read_text()
    assert old in text
    path = tmp_path / "variant.toml"
    path.write_text(text.replace(old, new, 1))
    return path


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ('name = "panda"', 'name = "pandax"', "robot.name: got 'pandax'"),
        ("duration_s = ", "duration_s = 1e12 #", "duration_s: got 1000000000000.0"),
        ("\nmax_ee_speed = 0.35", "\nmax_ee_speed = true", "controller.max_ee_speed: got True"),
        ("\nmax_ee_speed = 0.35", '\nmax_ee_speed = "fast"', "controller.max_ee_speed: got 'fast'"),
        ("[controller]", "[faults]\ndelay_s = -1\n\n[controller]", "faults.delay_s: got -1"),
    ],
)
def test_cli_scenario_errors_name_the_key(tmp_path, capsys, old: str, new: str, message: str):
    from rwoa.cli import main

    path = _paper_variant(tmp_path, old, new)
    assert main(["run", str(path), "--out", str(tmp_path / "out"), "--no-progress"]) == 2
    assert f"rwoa: error: {message}" in capsys.readouterr().err


def test_cli_checks_the_output_before_simulating(tmp_path, capsys) -> None:
    from rwoa.cli import main

    afile = tmp_path / "afile"
    afile.write_text("")
    for out, why in ((afile, "it is a file"), (afile / "sub", "lies under the file")):
        for command in (["run", "paper"], ["paper"], ["bench", "suite", "--scenarios", "1"]):
            assert main([*command, "--out", str(out), "--no-progress"]) == 2
            assert why in capsys.readouterr().err
    assert main(["bench", "latency", "--json", str(afile / "x.json")]) == 2
    assert "--json" in capsys.readouterr().err
    for counts in ("0", "1,0", "a", ""):
        assert (
            main(["bench", "latency", "--obstacles", counts, "--json", str(tmp_path / "l.json")])
            == 2
        )
        assert "--obstacles" in capsys.readouterr().err


def test_complex_and_string_arrays_are_not_read_as_reals(panda: RobotModel) -> None:
    """numpy drops an imaginary part (with a warning) and reads "1.5" as 1.5."""
    with pytest.raises(InvalidInput, match="^q: "):
        panda.evaluate(Q0.astype(complex), [], 0.3)
    with pytest.raises(InvalidInput, match="^influence_distance: "):
        panda.evaluate(Q0, [], "0.3")
    with pytest.raises(InvalidInput, match="^center: "):
        Obstacle(center=["0.1", "0.2", "0.3"], axes=[0.1] * 3)
    with pytest.raises(InvalidInput, match="^axes: "):
        Obstacle(center=[0.0] * 3, axes=np.array([0.1, 0.1, 0.1 + 1j]))


@pytest.mark.parametrize(
    "changes",
    [{"max_ee_speed": "a"}, {"max_ee_speed": True}, {"joint_velocity_limits": 1.0}],
)
def test_params_reject_values_of_the_wrong_kind(changes):
    """A string or a bool where a number goes (and a number where a flag goes) is an
    InvalidInput naming the field, not a TypeError later or a silent 1.0."""
    from rwoa.control import ControllerParams

    (field,) = changes
    with pytest.raises(InvalidInput, match=field):
        ControllerParams(**changes)


@pytest.mark.parametrize("dt", ["0.01", None, 1j])
def test_step_rejects_a_period_that_is_not_a_real_number(dt):
    import rwoa
    from rwoa.control import make_controller
    from rwoa.robot import load_robot

    robot = load_robot("panda")
    q = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785])
    controller = make_controller("rwoa", robot, rwoa.LinearDS(robot.ee_position(q), 1.0))
    with pytest.raises(InvalidInput, match="dt"):
        controller.step(q, 0.0, [], dt)


def test_linear_ds_rejects_a_gain_that_overflows():
    import rwoa

    with pytest.raises(InvalidInput, match="gain"):
        rwoa.LinearDS([0.0, 0.0, 0.0], gain=1e308)
    assert np.isfinite(rwoa.LinearDS([0.0, 0.0, 0.0], gain=1e6)(np.ones(3))).all()
