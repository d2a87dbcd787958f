"""Tests of rwoa.tracking.filter and rwoa.tracking.tracker: the Kalman filter against a
least-squares fit, velocity and spin estimation, latency compensation, the uncertainty
margin, the watchdog and the TrackedController wrapper."""

from __future__ import annotations

import numpy as np
import pytest

from rwoa import InvalidInput, Obstacle
from rwoa.rotations import exp_so3
from rwoa.tracking import Observation, TrackedController, Tracker, TrackerParams
from rwoa.tracking import filter as kf

SHAPE = Obstacle(center=[0.0, 0.0, 0.0], axes=[0.1, 0.2, 0.15], margin=1.2)


def test_process_noise_by_hand() -> None:
    q = kf.process_noise(0.1, 2.0)
    assert q[0, 0] == pytest.approx(4.0 * 0.1**3 / 3.0)
    assert q[0, 3] == pytest.approx(4.0 * 0.1**2 / 2.0)
    assert q[3, 3] == pytest.approx(4.0 * 0.1)
    assert q[0, 1] == 0.0
    np.testing.assert_allclose(kf.process_noise(-0.1, 2.0), q)  # noise never shrinks


def test_filter_without_process_noise_is_the_least_squares_line() -> None:
    """With (almost) no process noise and a vague prior, the filtered [p, v] at the last
    time equals the least-squares line through the positions (one axis, brute force)."""
    rng = np.random.default_rng(3)
    times = np.linspace(0.0, 1.0, 21)
    truth = np.array([0.3, -0.1, 0.5]) + np.outer(times, [1.0, 2.0, -0.5])
    measured = truth + rng.normal(0.0, 0.01, truth.shape)
    noise = 1e-4 * np.eye(3)
    state = kf.initial(measured[0], noise, np.zeros(3), 1e4)
    for k in range(1, len(times)):
        prior = kf.predict(state, times[k] - times[k - 1], 1e-9)
        state = kf.update(prior, measured[k] - prior.mean[:3], noise, with_rate=False)
    design = np.column_stack((np.ones_like(times), times - times[-1]))  # p(t_end), v
    fit, *_ = np.linalg.lstsq(design, measured, rcond=None)
    np.testing.assert_allclose(state.mean[:3], fit[0], atol=1e-6)
    np.testing.assert_allclose(state.mean[3:], fit[1], atol=1e-5)


def _observe(
    tracker: Tracker, times: np.ndarray, velocity: np.ndarray, spin: np.ndarray, delay: float = 0.0
) -> np.ndarray:
    start = np.array([0.5, -0.4, 0.6])
    for t in times:
        stamp = t - delay
        tracker.update(
            Observation(0, stamp, start + velocity * stamp, orientation=exp_so3(spin * stamp))
        )
    return start


def test_velocity_and_spin_are_estimated_from_poses() -> None:
    tracker = Tracker([SHAPE])
    velocity, spin = np.array([1.0, -2.0, 0.5]), np.array([0.0, 0.4, 1.0])
    _observe(tracker, np.arange(40) * 0.01, velocity, spin)
    estimate = tracker.estimate(0, 0.39)
    np.testing.assert_allclose(estimate.linear_velocity, velocity, atol=2e-3)
    np.testing.assert_allclose(estimate.angular_velocity, spin, atol=2e-3)


def test_orientations_in_some_observations_only() -> None:
    """Every other observation has an orientation: the spin is predicted from the newest
    orientation's time, not from the newest position's."""
    tracker = Tracker([SHAPE])
    spin = np.array([0.0, 0.0, 1.0])
    for k in range(40):
        t = k * 0.01
        orientation = exp_so3(spin * t) if k % 2 == 0 else None
        tracker.update(Observation(0, t, [0.0, 0.0, 0.0], orientation=orientation))
    estimate = tracker.estimate(0, 0.5)
    np.testing.assert_allclose(estimate.rotation, exp_so3(spin * 0.5), atol=2e-3)


def test_latency_is_compensated() -> None:
    """Observations 0.2 s old, no velocity in them: the snapshot at the control time is
    where the obstacle is now."""
    tracker = Tracker([SHAPE])
    velocity, spin = np.array([0.0, 2.0, 0.0]), np.array([0.0, 0.0, 0.5])
    times = np.arange(60) * 0.01
    start = _observe(tracker, times, velocity, spin, delay=0.2)
    t = float(times[-1])
    (snapshot,) = tracker.obstacles(t)
    np.testing.assert_allclose(snapshot.center, start + velocity * t, atol=2e-3)
    np.testing.assert_allclose(snapshot.rotation, exp_so3(spin * t), atol=2e-3)
    np.testing.assert_allclose(snapshot.axes, SHAPE.axes)  # true axes: only the margin grows


def test_margin_grows_with_the_age_of_the_data() -> None:
    tracker = Tracker([SHAPE], TrackerParams(max_growth_m=1.0))
    _observe(tracker, np.arange(30) * 0.01, np.array([1.0, 0.0, 0.0]), np.zeros(3))
    reach = [tracker.obstacles(0.29 + age)[0].scaled_axes() for age in (0.0, 0.1, 0.3)]
    assert np.all(reach[0] >= SHAPE.scaled_axes())
    assert np.all(reach[1] > reach[0]) and np.all(reach[2] > reach[1])
    growth = reach[2] - SHAPE.scaled_axes()
    np.testing.assert_allclose(growth, growth[0])  # the same length on every axis
    sigma = tracker.estimate(0, 0.59).position_sigma_m
    assert growth[0] >= sigma  # margin_sigmas = 1, rounded up


def test_growth_is_capped() -> None:
    tracker = Tracker([SHAPE], TrackerParams(max_growth_m=0.05))
    tracker.update(Observation(0, 0.0, [0.0, 0.0, 0.0]))
    growth = tracker.obstacles(5.0)[0].scaled_axes() - SHAPE.scaled_axes()
    np.testing.assert_allclose(growth, 0.05, atol=1e-12)


def test_watchdog_missing_fresh_stale() -> None:
    tracker = Tracker({"box": SHAPE, "ball": SHAPE}, TrackerParams(stale_after_s=0.5))
    state = tracker.watchdog(0.0)
    assert state.command_scale == 0.0 and set(state.missing) == {"box", "ball"}
    assert tracker.obstacles(0.0) == []
    tracker.update(Observation("box", 0.0, [1.0, 0.0, 0.0]))
    tracker.update(Observation("ball", 0.0, [0.0, 1.0, 0.0]))
    assert tracker.watchdog(0.4).command_scale == 1.0
    tracker.update(Observation("ball", 0.5, [0.0, 1.0, 0.0]))
    state = tracker.watchdog(0.7)
    assert state.stale == ("box",) and state.command_scale == 0.0
    assert state.oldest_age_s == pytest.approx(0.7)
    assert len(tracker.obstacles(0.7)) == 2  # a stale track keeps its prediction


def test_older_observations_are_ignored() -> None:
    tracker = Tracker([SHAPE])
    tracker.update(Observation(0, 1.0, [1.0, 0.0, 0.0]))
    tracker.update(Observation(0, 0.5, [5.0, 0.0, 0.0]))
    assert tracker.track(0).ignored == 1
    np.testing.assert_allclose(tracker.estimate(0, 1.0).center, [1.0, 0.0, 0.0])


def test_measured_velocity_is_fused() -> None:
    tracker = Tracker([SHAPE])
    tracker.update(Observation(0, 0.0, [0.0, 0.0, 0.0], linear_velocity=[1.0, 0.0, 0.0]))
    np.testing.assert_allclose(tracker.estimate(0, 0.5).center, [0.5, 0.0, 0.0])


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"t": float("nan")}, "t"),
        ({"t": "1.0"}, "t"),
        ({"t": 1e300}, "t"),  # |t| <= MAX_TIME_S: the covariance's h^3 overflowed
        ({"center": [0.0, 0.0]}, "center"),
        ({"covariance": -np.eye(3)}, "covariance"),
        ({"covariance": [[1.0, 2.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]}, "covariance"),
        ({"linear_velocity": [1e300, 0.0, 0.0]}, "linear_velocity"),
        ({"track_id": [0]}, "track_id"),
    ],
)
def test_bad_observations_name_the_field(kwargs: dict, field: str) -> None:
    values = {"track_id": 0, "t": 0.0, "center": [0.0, 0.0, 0.0], **kwargs}
    with pytest.raises(InvalidInput) as error:
        Observation(**values)
    assert error.value.field == field


def test_unknown_track_and_bad_params() -> None:
    tracker = Tracker([SHAPE])
    with pytest.raises(InvalidInput, match="track_id"):
        tracker.update(Observation(7, 0.0, [0.0, 0.0, 0.0]))
    tracker.update(Observation(0, 0.0, [0.0, 0.0, 0.0]))
    with pytest.raises(InvalidInput, match="^t: "):
        tracker.obstacles(-1e300)
    with pytest.raises(InvalidInput, match="stale_command_scale"):
        TrackerParams(stale_command_scale=2.0)
    with pytest.raises(InvalidInput, match="acceleration_noise"):
        TrackerParams(acceleration_noise=float("inf"))
    with pytest.raises(InvalidInput, match="shapes"):
        Tracker(["not an obstacle"])  # type: ignore[list-item]


class _Recorder:
    def __init__(self) -> None:
        self.seen: list[list[Obstacle]] = []
        self.resets = 0

    def reset(self) -> None:
        self.resets += 1

    def step(self, q: np.ndarray, t: float, obstacles: list[Obstacle], dt: float) -> np.ndarray:
        self.seen.append(list(obstacles))
        return np.ones(3)


def test_tracked_controller_feeds_snapshots_and_applies_the_watchdog() -> None:
    inner = _Recorder()
    controller = TrackedController(inner, Tracker([SHAPE]))
    controller.reset()
    assert inner.resets == 1
    np.testing.assert_array_equal(controller.step(np.zeros(3), 0.0, [], 0.01), np.zeros(3))
    assert inner.seen[-1] == [] and controller.last_watchdog.missing == (0,)
    command = controller.step(np.zeros(3), 0.01, [Observation(0, 0.0, [1.0, 0.0, 0.0])], 0.01)
    np.testing.assert_array_equal(command, np.ones(3))
    (snapshot,) = inner.seen[-1]
    np.testing.assert_allclose(snapshot.center, [1.0, 0.0, 0.0])
    np.testing.assert_array_equal(controller.step(np.zeros(3), 2.0, [], 0.01), np.zeros(3))
