"""Issue 13, item 4 (hardening): inputs that the constructors accepted made one step NaN
and left NaN in the controller. Every reproducer now raises the library's error naming
the field, or returns finite values; a good step after a failed one gives exactly what a
controller that never saw the bad call gives."""

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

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


# --- issue 22, part 7: the last raw errors and NaN of the public entries -----------------
BAD_POSITIONS = [
    [np.nan, 0.0, 0.0],
    [0.0, np.inf, 0.0],
    [1j, 0.0, 0.0],
    np.array([1.0 + 1.0j, 0.0, 0.0]),  # numpy would drop the imaginary part
    "abc",
    ["1", "2", "3"],  # numpy would read the strings as reals
    [0.0, 0.0],
    [[0.0, 0.0]],
    1.0,  # numpy would broadcast a scalar to every axis
    None,
]


@pytest.mark.parametrize("x", BAD_POSITIONS)
def test_linear_ds_rejects_positions_that_are_not_finite_real_points(x) -> None:  # noqa: ANN001
    """``ds(x)`` gave NaN for NaN, inf and None, raw TypeError / ValueError for complex
    numbers, strings and wrong shapes, and read "1" as 1.0 and 1.0 as (1, 1, 1)."""
    ds = LinearDS([0.0, 0.0, 0.0], 1.5)
    with pytest.raises(InvalidInput) as error:
        ds(x)
    assert error.value.field == "x"


def test_linear_ds_still_takes_points_and_batches() -> None:
    ds = LinearDS([1.0, 2.0, 3.0], 2.0)
    np.testing.assert_array_equal(ds([0.0, 0.0, 0.0]), [2.0, 4.0, 6.0])  # lists of reals
    np.testing.assert_array_equal(ds(np.array([1, 2, 3])), [0.0, 0.0, 0.0])  # integers
    batch = np.arange(12.0).reshape(2, 2, 3)
    np.testing.assert_array_equal(ds(batch), -2.0 * (batch - [1.0, 2.0, 3.0]))
    assert ds(np.zeros((0, 3))).shape == (0, 3)


def test_linear_ds_raises_where_a_finite_position_overflows() -> None:
    """A gain of 1e6 (MAX_GAIN) at 1e303 m gave -inf; the position is finite, so no single
    field is out of range: NonFiniteResult."""
    ds = LinearDS([0.0, 0.0, 0.0], 1e6)
    for x in ([1e303, 0.0, 0.0], np.full((2, 3), -1e303)):
        with pytest.raises(NonFiniteResult, match="^f\\(x\\): "):
            with np.errstate(over="ignore", invalid="ignore"):
                ds(x)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(
    x=st.lists(st.floats(allow_nan=True, allow_infinity=True, width=64), min_size=3, max_size=3),
    gain=st.floats(1e-3, 1e6),
)
@example(x=[np.nan, 0.0, 0.0], gain=1.0)  # was NaN
@example(x=[1e303, 0.0, 0.0], gain=1e6)  # was -inf
@example(x=[1.0, 2.0, 3.0], gain=1.0)
def test_linear_ds_never_returns_nan(x: list[float], gain: float) -> None:
    ds = LinearDS([0.1, -0.2, 0.3], gain)
    try:
        with np.errstate(over="ignore", invalid="ignore"):
            velocity = ds(x)
    except (InvalidInput, NonFiniteResult) as error:
        assert isinstance(error, NonFiniteResult) or error.field == "x"
        assert isinstance(error, InvalidInput) or np.isfinite(x).all()
    else:
        assert np.isfinite(velocity).all() and np.isfinite(x).all()


MODULATION_ENTRIES = (
    "modulated_velocity", "modulated_velocity_batch", "modulation_terms", "velocity_shift"
)  # fmt: skip


def modulate(entry: str, x: np.ndarray, obstacles) -> np.ndarray:  # noqa: ANN001
    """The velocity (shift) of one of :mod:`rwoa.modulation`'s public entries at x (3,)."""
    from rwoa.modulation import functions

    f_x = np.array([1.0, 0.0, 0.0])
    if entry == "velocity_shift":
        return functions.velocity_shift(x, obstacles)
    if entry == "modulation_terms":
        return functions.modulation_terms(x, f_x, obstacles).velocity
    if entry == "modulated_velocity_batch":
        return functions.modulated_velocity_batch(x[None], f_x[None], obstacles)[0]
    return functions.modulated_velocity(x, f_x, obstacles)


@pytest.mark.parametrize("entry", MODULATION_ENTRIES)
def test_modulation_rejects_centers_beyond_max_position(entry: str) -> None:
    """A center of 1e300 m (the constructor takes any finite one) spinning at 1e9 rad/s
    gave NaN near it (w x c overflows), and with_pose's and packed rows' NaN or inf
    centers gave NaN anywhere; centers within 1e9 m (MAX_POSITION) stay finite."""
    from rwoa.modulation import pack_obstacles
    from rwoa.modulation.functions import MAX_POSITION

    spin = {"axes": [1e9] * 3, "angular_velocity": [0.0, 0.0, 1e9]}
    shape = Obstacle(center=[0.0, 0.0, 0.0], axes=[0.1] * 3)
    pose = (shape.rotation, np.zeros(3), np.zeros(3))
    cases = {
        "constructor 1e300": Obstacle(center=[1e300, 0.0, 0.0], **spin),
        "constructor 1e10": Obstacle(center=[0.0, -1e10, 0.0], **spin),
        "with_pose nan": shape.with_pose(np.array([np.nan, 0.0, 0.0]), *pose),
        "with_pose inf": shape.with_pose(np.array([0.0, 0.0, -np.inf]), *pose),
        "with_pose 1e300": shape.with_pose(np.array([1e300, 0.0, 0.0]), *pose),
    }
    for label, obstacle in cases.items():
        x = np.nan_to_num(obstacle.center, posinf=0.0, neginf=0.0)  # at the center
        for index, obstacles in (
            (0, [obstacle]),
            (1, (o for o in [shape, obstacle])),
            (0, pack_obstacles([obstacle])),
        ):
            with pytest.raises(InvalidInput) as error:
                modulate(entry, x, obstacles)
            assert error.value.field == f"obstacles[{index}].center", label
            assert "1e+09" in error.value.allowed
    edge = Obstacle(center=[MAX_POSITION, -MAX_POSITION, 0.0], **spin)
    assert np.isfinite(modulate(entry, edge.center.copy(), [edge])).all()


@pytest.mark.parametrize("entry", MODULATION_ENTRIES)
def test_modulation_rejects_unchecked_velocities_and_rotations(entry: str) -> None:
    """with_pose's velocities of 1e308 and NaN rotations gave 1e306 or NaN velocities."""
    shape = Obstacle(center=[0.0, 0.0, 0.0], axes=[0.1] * 3)
    zero, eye = np.zeros(3), np.eye(3)
    cases = {
        "linear_velocity": shape.with_pose(zero, eye, np.array([1e308, 0.0, 0.0]), zero),
        "angular_velocity": shape.with_pose(zero, eye, zero, np.array([0.0, np.nan, 0.0])),
        "rotation": shape.with_pose(zero, np.full((3, 3), np.nan), zero, zero),
    }
    for field, obstacle in cases.items():
        with pytest.raises(InvalidInput) as error:
            modulate(entry, np.array([0.2, 0.0, 0.0]), [obstacle])
        assert error.value.field == f"obstacles[0].{field}"


@pytest.mark.parametrize("entry", MODULATION_ENTRIES)
def test_modulation_raises_where_accepted_inputs_overflow(entry: str) -> None:
    """A point 1e300 m out, an obstacle of smoothing 1e300 (both accepted) spinning at 1e9
    rad/s: the shift w x x of Eq 11 overflows, and the velocity was NaN."""
    obstacle = Obstacle(
        center=[0.0, 0.0, 0.0], axes=[1e9] * 3, angular_velocity=[0, 0, 1e9], smoothing=1e300
    )
    with pytest.raises(NonFiniteResult) as error:
        modulate(entry, np.array([1e300, 1e300, 0.0]), [obstacle])
    assert error.value.where == entry


@settings(max_examples=80, deadline=None, derandomize=True)
@given(
    exponent=st.floats(0.0, 308.0),
    spin=st.floats(-1e9, 1e9),
    offset=st.floats(-1.0, 1.0),
)
@example(exponent=9.0, spin=1e9, offset=0.0)  # the edge: finite
@example(exponent=300.0, spin=1e9, offset=0.0)  # the reproducer: was NaN
def test_modulation_never_returns_nan_near_far_centers(
    exponent: float, spin: float, offset: float
) -> None:
    from rwoa import modulated_velocity
    from rwoa.modulation.functions import MAX_POSITION

    center = np.array([10.0**exponent, -(10.0 ** (exponent / 2)), 0.0])
    obstacle = Obstacle(center=center, axes=[1e9] * 3, angular_velocity=[0.0, 0.0, spin])
    x = center * (1.0 + 1e-3 * offset)
    try:
        velocity = modulated_velocity(x, [1.0, 0.0, 0.0], [obstacle])
    except InvalidInput as error:
        assert error.field == "obstacles[0].center"
        assert np.abs(center).max() > MAX_POSITION
    else:
        assert np.isfinite(velocity).all()
        assert np.abs(center).max() <= MAX_POSITION


@pytest.mark.parametrize("name", [["rwoa"], {"rwoa": 1}, ("rwoa",), 3, None, b"rwoa"])
def test_make_controller_rejects_a_name_that_is_not_a_string(panda, ds, name) -> None:  # noqa: ANN001
    """A list or a dict was a raw TypeError (unhashable) from the registry."""
    from rwoa.methods import method, unregister_method

    for call in (
        lambda: make_controller(name, panda, ds),
        lambda: method(name),
        lambda: unregister_method(name),
    ):
        with pytest.raises(InvalidInput, match="^name: ") as error:
            call()
        assert "method" in error.value.allowed


BAD_JOINTS = ["abc", "0.1", ["0.0"] * 7, Q0.astype(str), Q0 + 0j, Q0[:6], [Q0], None]


@pytest.mark.parametrize("name", method_names())
def test_step_rejects_joints_that_are_not_real_numbers(panda, ds, name: str) -> None:  # noqa: ANN001
    """``q = "abc"`` was a raw ValueError from np.ascontiguousarray; strings of numbers
    were read as reals, and complex joints lost their imaginary part silently."""
    controller = make_controller(name, panda, ds)
    for q in BAD_JOINTS:
        with pytest.raises(InvalidInput, match="^q: ") as error:
            controller.step(q, 0.0, [], DT)
        assert "7 finite joint positions" in error.value.allowed
        assert controller.last is None and controller.reference is None
    # a list of reals and a strided view still pass the full check
    expected = make_controller(name, panda, ds).step(Q0, 0.0, [], DT)
    for q in (Q0.tolist(), np.repeat(Q0, 2)[::2]):
        controller.reset()
        np.testing.assert_array_equal(controller.step(q, 0.0, [], DT), expected)


@pytest.mark.parametrize("name", method_names())
def test_step_takes_obstacles_from_any_iterable(panda, ds, name: str) -> None:  # noqa: ANN001
    """A generator was a raw TypeError (``len``) from the pair distances of rwoa, apf, neo
    and predictive, and dict values one from neo (``obstacles[i]``); each is read once at
    the step's entry and gives the list's commands, bit for bit."""
    ee = panda.ee_position(Q0)  # obstacles 4.5 and 9 cm from the hand, one moving
    obstacles = [
        Obstacle(center=ee + [0.0, 0.2, 0.0], axes=[0.05] * 3, linear_velocity=[0, -0.1, 0]),
        Obstacle(center=ee + [0.0, -0.25, 0.0], axes=[0.05] * 3),
    ]
    reference = make_controller(name, panda, ds)
    controllers = {
        kind: make_controller(name, panda, ds)
        for kind in ("generator", "dict values", "map", "array", "tuple")
    }
    q = Q0.copy()
    for k in range(3):
        t = k * DT
        expected = reference.step(q, t, obstacles, DT)
        given_as = {
            "generator": (o for o in obstacles),
            "dict values": dict(enumerate(obstacles)).values(),
            "map": map(lambda o: o, obstacles),
            "array": np.array(obstacles, dtype=object),
            "tuple": tuple(obstacles),
        }
        for kind, controller in controllers.items():
            dq = controller.step(q, t, given_as[kind], DT)
            np.testing.assert_array_equal(dq, expected, err_msg=kind)
            assert np.isfinite(dq).all()
        q = q + expected * DT
    if name in ("rwoa", "apf", "neo", "predictive"):  # their strategies read the pairs
        assert reference.last.body is not None
    empty = make_controller(name, panda, ds).step(Q0, 0.0, (o for o in ()), DT)
    np.testing.assert_array_equal(empty, make_controller(name, panda, ds).step(Q0, 0.0, [], DT))
    for bad, field in ((5, "obstacles"), (None, "obstacles"), (obstacles[0], "obstacles")):
        with pytest.raises(InvalidInput) as error:
            make_controller(name, panda, ds).step(Q0, 0.0, bad, DT)
        assert error.value.field == field
    with pytest.raises(InvalidInput, match="rwoa.Obstacle"):
        make_controller(name, panda, ds).step(Q0, 0.0, (o for o in ["not an obstacle"]), DT)
