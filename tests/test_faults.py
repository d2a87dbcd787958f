"""Tests of rwoa.faults: parsing (CLI pairs, [faults] tables), the faulty observer and
actuator, and an episode run through them."""

from __future__ import annotations

import dataclasses
import tomllib

import numpy as np
import pytest

from rwoa import ConstantVelocity, InvalidInput, MovingObstacle, Obstacle
from rwoa.faults import (
    DROPOUT_RATE_HZ,
    Actuator,
    Faults,
    Observer,
    faults_from_pairs,
    faults_from_table,
)

MOVING = MovingObstacle(
    Obstacle(center=[0.0, 0.0, 0.0], axes=[0.1, 0.1, 0.1]),
    ConstantVelocity(start=[1.0, 0.0, 0.5], velocity=[0.0, 2.0, 0.0], angular_velocity=[0, 0, 1]),
)


def test_pairs_parse_over_a_base() -> None:
    base = Faults(noise_m=0.01)
    faults = faults_from_pairs(
        ["delay_s=0.2", "velocity_withheld=true", "seed=3", "delay_s=0.1"], base
    )
    assert faults == Faults(noise_m=0.01, delay_s=0.1, velocity_withheld=True, seed=3)
    assert faults_from_pairs([]) == Faults()
    assert faults.to_dict()["delay_s"] == 0.1


@pytest.mark.parametrize(
    ("pair", "field"),
    [
        ("delay=1", "--fault"),
        ("delay_s", "--fault"),
        ("delay_s=abc", "--fault delay_s"),
        ("delay_s=-1", "--fault delay_s"),
        ("delay_s=nan", "--fault delay_s"),
        ("velocity_withheld=maybe", "--fault velocity_withheld"),
        ("seed=1.5", "--fault seed"),
        ("actuation_scale=0", "--fault actuation_scale"),
        ("velocity_error=-1", "--fault velocity_error"),
    ],
)
def test_bad_pairs_name_the_key(pair: str, field: str) -> None:
    with pytest.raises(InvalidInput) as error:
        faults_from_pairs([pair])
    assert error.value.field == field


def test_table_errors_name_the_key_path() -> None:
    assert faults_from_table({"noise_m": 0.05}) == Faults(noise_m=0.05)
    for table, field in (
        ({"noise": 0.05}, "faults.noise"),
        ({"noise_m": "0.05"}, "faults.noise_m"),
        ({"velocity_withheld": 1}, "faults.velocity_withheld"),
        ({"delay_s": 1e12}, "faults.delay_s"),
        ({"seed": -1}, "faults.seed"),
    ):
        with pytest.raises(InvalidInput) as error:
            faults_from_table(table)
        assert error.value.field == field
    with pytest.raises(InvalidInput, match="faults"):
        faults_from_table([1, 2])


def test_scenario_file_with_a_faults_table() -> None:
    from rwoa.sim.scenario import parse_scenario, scenario_path

    data = tomllib.loads(scenario_path("paper").read_text())
    assert parse_scenario(data).faults is None
    data["faults"] = {"delay_s": 0.1, "velocity_withheld": True}
    assert parse_scenario(data).faults == Faults(delay_s=0.1, velocity_withheld=True)
    data["faults"] = {"delay_s": True}
    with pytest.raises(InvalidInput) as error:
        parse_scenario(data)
    assert error.value.field == "faults.delay_s"


def test_delayed_observation_is_stamped_and_true_at_its_stamp() -> None:
    observer = Observer(Faults(delay_s=0.2), [MOVING], 0.01)
    (observation,) = observer.observe(1.0)
    assert observation.t == pytest.approx(0.8)
    state = MOVING.motion.state(0.8)
    np.testing.assert_allclose(observation.center, state.center)
    np.testing.assert_allclose(observation.rotation, state.rotation)
    np.testing.assert_allclose(observation.linear_velocity, [0.0, 2.0, 0.0])


def test_velocity_withheld_and_velocity_error() -> None:
    (withheld,) = Observer(Faults(velocity_withheld=True), [MOVING], 0.01).observe(0.0)
    assert withheld.linear_velocity is None and withheld.angular_velocity is None
    (biased,) = Observer(Faults(velocity_error=-0.3), [MOVING], 0.01).observe(0.0)
    np.testing.assert_allclose(biased.linear_velocity, [0.0, 1.4, 0.0])
    np.testing.assert_allclose(biased.angular_velocity, [0.0, 0.0, 0.7])


def test_noise_has_the_stated_sigma_and_the_seed_repeats_it() -> None:
    def centers(seed: int) -> np.ndarray:
        observer = Observer(Faults(noise_m=0.05, seed=seed), [MOVING], 0.01)
        return np.array([observer.observe(0.0)[0].center for _ in range(2000)])

    first = centers(1)
    assert np.std(first - MOVING.motion.state(0.0).center, axis=0) == pytest.approx(
        [0.05] * 3, rel=0.1
    )
    np.testing.assert_array_equal(first, centers(1))
    assert not np.array_equal(first, centers(2))
    (observation,) = Observer(Faults(noise_m=0.05), [MOVING], 0.01).observe(0.0)
    np.testing.assert_allclose(observation.covariance, 0.05**2 * np.eye(3))


def test_dropouts_last_as_stated() -> None:
    dt, steps = 0.01, 20_000
    observer = Observer(Faults(dropout_s=0.1, seed=0), [MOVING], dt)
    delivered = np.array([bool(observer.observe(k * dt)) for k in range(steps)])
    assert observer.dropped == np.count_nonzero(~delivered)
    starts = np.flatnonzero(np.diff(delivered.astype(int)) == -1) + 1
    stops = np.flatnonzero(np.diff(delivered.astype(int)) == 1) + 1
    lengths = (stops - starts[: len(stops)]) * dt
    # one dropout lasts 0.1 s (+ one step of rounding); one may start as another ends
    assert np.all(lengths >= 0.1 - 1e-9) and np.median(lengths) == pytest.approx(0.1, abs=dt)
    expected = steps * dt * DROPOUT_RATE_HZ  # about 200 dropouts in 200 s
    assert 0.7 * expected < len(starts) < 1.2 * expected


def test_actuator_scales_and_lags() -> None:
    assert np.allclose(Actuator(Faults(actuation_scale=0.8), 0.01).apply(np.ones(2)), 0.8)
    actuator = Actuator(Faults(actuation_lag_s=0.05), 0.01)
    first = actuator.apply(np.ones(2))
    np.testing.assert_allclose(first, 1.0 - np.exp(-0.2))
    for _ in range(100):
        last = actuator.apply(np.ones(2))
    np.testing.assert_allclose(last, 1.0, atol=1e-6)


def test_faults_validate_types() -> None:
    with pytest.raises(InvalidInput, match="velocity_withheld"):
        Faults(velocity_withheld="yes")  # type: ignore[arg-type]
    with pytest.raises(InvalidInput, match="noise_m"):
        Faults(noise_m=1j)  # type: ignore[arg-type]
    with pytest.raises(InvalidInput, match="faults.bogus"):
        Faults().replace(bogus=1)
    assert not Faults().observation_faults and not Faults().actuation_faults
    assert Faults(dropout_s=0.1).observation_faults and Faults(actuation_lag_s=0.1).actuation_faults


@pytest.fixture(scope="module")
def short_paper():
    from rwoa.scenario_run import load

    scenario = load("paper", check=False)
    return dataclasses.replace(scenario, duration_s=0.5)


def test_episode_records_faults_and_the_watchdog_stops_the_arm(short_paper) -> None:
    """A dropout longer than the watchdog's 0.5 s from the first step: the command is zero
    while no track has data, and the metrics record the faults."""
    from rwoa.scenario_run import run_scenario

    faults = Faults(dropout_s=2.0, seed=0)
    # a seed whose first step starts a dropout (probability rate * dt per step)
    while np.random.default_rng(faults.seed).random() >= DROPOUT_RATE_HZ * 0.01:
        faults = faults.replace(seed=faults.seed + 1)
    result = run_scenario(short_paper, "rwoa", "kinematic", plots=False, faults=faults)
    assert result.metrics["faults"] == faults.to_dict()
    assert result.metrics["watchdog_steps"] == 50
    np.testing.assert_array_equal(result.episode.control_dq_cmd, 0.0)
    clean = run_scenario(short_paper, "rwoa", "kinematic", plots=False, faults=Faults())
    assert clean.metrics["watchdog_steps"] == 0 and not clean.metrics["collision"]
    assert np.any(clean.episode.control_dq_cmd != 0.0)
