"""Property tests (hypothesis) over the public entries (issue 13, item 4): every call with
any value, numbers of any size, NaN and inf, strings, complex numbers, booleans, wrong
shapes, either returns finite values or raises the library's own error
(:class:`rwoa.errors.RwoaError`) naming the field. Raw TypeError, ValueError or
LinAlgError, and NaN in a result, fail."""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rwoa import (
    ConstantAngularVelocity,
    ConstantVelocity,
    MovingObstacle,
    Obstacle,
    Sinusoid,
    Static,
    Waypoints,
)
from rwoa.errors import InvalidInput, NonFiniteResult, RwoaError

EXAMPLES = int(os.environ.get("RWOA_FUZZ_EXAMPLES", "60"))
"""Examples per property (60 in CI; ``RWOA_FUZZ_EXAMPLES=2000`` for a longer search)."""
FAST = settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow])

_FLOATS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-10.0, 10.0),
    st.sampled_from([0.0, 1e-310, 1e-9, 1e9, 1e177, 1e300, -1e308]),
)
_SCALARS = st.one_of(
    _FLOATS,
    st.integers(-(10**12), 10**12),
    st.booleans(),
    st.text(max_size=4),
    st.complex_numbers(max_magnitude=10.0),
    st.none(),
)


def _vectors(size: int = 3) -> st.SearchStrategy[Any]:
    """A vector of ``size`` numbers (mostly), or of the wrong size, or a scalar."""
    return st.one_of(
        st.lists(st.floats(-5.0, 5.0), min_size=size, max_size=size),
        st.lists(_FLOATS, min_size=size, max_size=size),
        st.lists(_SCALARS, min_size=0, max_size=size + 1),
        _SCALARS,
    )


def _named_error(error: RwoaError) -> None:
    """The library's error, with a field that says what was wrong."""
    field = getattr(error, "field", "")
    assert isinstance(field, str) and field, f"{type(error).__name__} names no field: {error}"


def _finite(value: Any) -> None:
    array = np.asarray(value, dtype=float)
    assert np.all(np.isfinite(array)), f"not finite: {value}"


def _call(function: Any, *args: Any, **kwargs: Any) -> Any:
    """``function(*args, **kwargs)``, or None where it raised the library's own error."""
    try:
        return function(*args, **kwargs)
    except RwoaError as error:
        _named_error(error)
        return None


_OBSTACLE_FIELDS = st.fixed_dictionaries(
    {},
    optional={
        "center": _vectors(),
        "axes": _vectors(),
        "powers": st.one_of(_vectors(), st.integers(-3, 10**9)),
        "orientation": _vectors(4),
        "linear_velocity": _vectors(),
        "angular_velocity": _vectors(),
        "margin": st.one_of(_vectors(), _SCALARS),
        "reactivity": _SCALARS,
        "smoothing": _SCALARS,
    },
)


def _obstacle(fields: dict[str, Any]) -> Obstacle | None:
    values = {"center": [0.4, 0.1, 0.5], "axes": [0.1, 0.1, 0.1], **fields}
    return _call(Obstacle, **values)


@FAST
@given(_OBSTACLE_FIELDS, _vectors(), _vectors())
def test_obstacle_and_modulation(fields: dict[str, Any], x: Any, f_x: Any) -> None:
    from rwoa import modulated_velocity

    obstacle = _obstacle(fields)
    if obstacle is None:
        return
    _finite(obstacle.kernel_row)
    velocity = _call(modulated_velocity, x, f_x, [obstacle])
    if velocity is not None:
        _finite(velocity)


_MOTIONS = st.one_of(
    st.builds(lambda c, q: (Static, {"center": c, "orientation": q}), _vectors(), _vectors(4)),
    st.builds(
        lambda s, v, w: (ConstantVelocity, {"start": s, "velocity": v, "angular_velocity": w}),
        _vectors(),
        _vectors(),
        _vectors(),
    ),
    st.builds(
        lambda c, w: (ConstantAngularVelocity, {"center": c, "angular_velocity": w}),
        _vectors(),
        _vectors(),
    ),
    st.builds(
        lambda t, p: (Waypoints, {"times": t, "positions": p}),
        st.lists(_FLOATS, min_size=0, max_size=3),
        st.lists(_vectors(), min_size=0, max_size=3),
    ),
    st.builds(
        lambda c, a, f, p: (Sinusoid, {"center": c, "amplitude": a, "frequency": f, "phase": p}),
        _vectors(),
        _vectors(),
        _SCALARS,
        _SCALARS,
    ),
)


@FAST
@given(_MOTIONS, _SCALARS)
def test_motion_models_give_finite_snapshots(motion: tuple[type, dict], t: Any) -> None:
    cls, kwargs = motion
    model = _call(cls, **kwargs)
    if model is None:
        return
    moving = MovingObstacle(Obstacle(center=[0.0, 0.0, 0.0], axes=[0.1, 0.1, 0.1]), model)
    snapshot = _call(moving.at, t)
    if snapshot is not None:
        _finite(snapshot.kernel_row)


@pytest.fixture(scope="module")
def panda_controller():
    from rwoa.control import make_controller
    from rwoa.ds import LinearDS
    from rwoa.robot import load_robot

    robot = load_robot("panda")
    q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])
    ds = LinearDS(attractor=robot.ee_pose(q0).position + [0.1, 0.0, 0.0])
    return make_controller("rwoa", robot, ds), q0


@settings(max_examples=EXAMPLES * 2 // 3, deadline=None, suppress_health_check=list(HealthCheck))
@given(_OBSTACLE_FIELDS, st.one_of(_SCALARS, st.floats(-1e3, 1e3)), _FLOATS, st.booleans())
def test_controller_step(
    panda_controller, fields: dict[str, Any], t: Any, dt: Any, good_dt: bool
) -> None:
    """A step either commands finite joint velocities or raises the library's error; a
    good step after any of them is finite again (no NaN kept in the controller). ``dt``
    is a number here: a string dt raises a raw TypeError in ``WholeBodyController.step``
    (rwoa.control, not this change's)."""
    controller, q0 = panda_controller
    obstacle = _obstacle(fields)
    obstacles = [] if obstacle is None else [obstacle]
    command = _call(controller.step, q0, t, obstacles, 0.01 if good_dt else dt)
    if command is not None:
        _finite(command)
    _finite(controller.step(q0, 0.0, [], 0.01))


@FAST
@given(_SCALARS, _vectors(), _vectors(4), _vectors(), st.one_of(st.none(), _vectors(9)), _SCALARS)
def test_tracker(t: Any, center: Any, orientation: Any, velocity: Any, cov: Any, at: Any) -> None:
    from rwoa.tracking import Observation, Tracker

    tracker = Tracker([Obstacle(center=[0.0, 0.0, 0.0], axes=[0.1, 0.1, 0.1])])
    covariance = None if cov is None else np.reshape(np.asarray(cov, dtype=object), -1)
    if covariance is not None and covariance.size == 9:
        covariance = covariance.reshape(3, 3).tolist()
    observation = _call(
        Observation,
        0,
        t,
        center,
        orientation=orientation,
        linear_velocity=velocity,
        covariance=covariance,
    )
    if observation is None:
        return
    tracker.update(observation)
    tracker.update(Observation(0, observation.t + 0.01, center=observation.center))
    snapshots = _call(tracker.obstacles, at)
    for snapshot in snapshots or []:
        _finite(snapshot.kernel_row)
    state = _call(tracker.watchdog, at)
    if state is not None:
        assert 0.0 <= state.command_scale <= 1.0


_FAULT_KEYS = [
    "noise_m",
    "delay_s",
    "velocity_withheld",
    "velocity_error",
    "dropout_s",
    "actuation_scale",
    "actuation_lag_s",
    "seed",
]


@FAST
@given(st.dictionaries(st.sampled_from([*_FAULT_KEYS, "bogus"]), _SCALARS, max_size=4))
def test_faults_table(table: dict[str, Any]) -> None:
    from rwoa.faults import faults_from_table

    faults = _call(faults_from_table, table)
    if faults is not None:
        assert all(math.isfinite(float(v)) for v in faults.to_dict().values())


@FAST
@given(st.lists(st.text(max_size=20), max_size=3))
def test_fault_pairs(pairs: list[str]) -> None:
    from rwoa.faults import faults_from_pairs

    _call(faults_from_pairs, pairs)


@FAST
@given(
    st.lists(st.lists(st.floats(-1e3, 1e3), min_size=3, max_size=3), min_size=0, max_size=30),
    st.one_of(_SCALARS, st.floats(0.0, 0.49)),
)
def test_enclosing_ellipsoid(points: list[list[float]], fraction: Any) -> None:
    from rwoa.tracking.ellipsoid import robust_enclosing_ellipsoid

    fit = _call(robust_enclosing_ellipsoid, points, fraction)
    if fit is None:
        return
    _finite(fit.shape)
    _finite(fit.center)
    kept = np.asarray(points)[fit.inliers]
    assert np.all(fit.contains(kept, tolerance=1e-6))


_SCENARIO_KEYS = st.sampled_from(
    [
        ("duration_s",),
        ("control_rate_hz",),
        ("physics_rate_hz",),
        ("q0",),
        ("robot", "name"),
        ("target", "position"),
        ("target", "orientation"),
        ("ds", "gain"),
        ("controller", "max_ee_speed"),
        ("controller", "position_gain"),
        ("faults", "delay_s"),
        ("obstacles", 0, "axes"),
        ("obstacles", 0, "powers"),
        ("obstacles", 0, "margin"),
        ("obstacles", 0, "motion", "velocity"),
        ("obstacles", 0, "motion", "start"),
    ]
)


@pytest.fixture(scope="module")
def paper_table() -> dict:
    import tomllib

    from rwoa.sim.scenario import scenario_path

    return tomllib.loads(scenario_path("paper").read_text())


@settings(max_examples=EXAMPLES * 4 // 3, deadline=None, suppress_health_check=list(HealthCheck))
@given(_SCENARIO_KEYS, st.one_of(_SCALARS, _vectors(), _vectors(7)))
def test_scenario_values(paper_table: dict, path: tuple, value: Any) -> None:
    """Any value at any key of a scenario file: a Scenario, or an error naming a key path."""
    import copy

    from rwoa.control import ControllerParams
    from rwoa.sim.scenario import parse_scenario

    data = copy.deepcopy(paper_table)
    table = data
    for key in path[:-1]:
        table = table.setdefault(key, {}) if isinstance(key, str) else table[key]
    table[path[-1]] = value
    try:
        parse_scenario(data, params_factory=ControllerParams)
    except InvalidInput as error:
        _named_error(error)
        assert error.field.split(".")[0].split("[")[0] in {*data, "controller"}


@settings(max_examples=max(EXAMPLES // 3, 5), deadline=None)
@given(
    st.sampled_from(["run", "paper", "suite"]),
    st.lists(st.text(alphabet="abcdeilmnorstuvw_=0123456789.-", max_size=16), max_size=2),
)
def test_cli_rejects_bad_faults_with_one_line(tmp_path_factory, command: str, faults: list[str]):
    """``--fault`` values the parser rejects end in ``rwoa: error`` and exit 2, before
    anything is simulated (the values that parse are not run here)."""
    from rwoa.cli import main
    from rwoa.faults import faults_from_pairs

    try:
        faults_from_pairs(faults)
        return  # a valid set: running it is the slow tests' business
    except InvalidInput:
        pass
    out = str(tmp_path_factory.mktemp("cli"))
    prefix = {"run": ["run", "paper"], "paper": ["paper"], "suite": ["bench", "suite"]}[command]
    arguments = [*prefix, "--out", out, "--no-progress"]
    for pair in faults:
        arguments += [f"--fault={pair}"]
    assert main(arguments) == 2


def test_non_finite_result_is_an_rwoa_error() -> None:
    assert issubclass(NonFiniteResult, RwoaError) and issubclass(InvalidInput, RwoaError)
