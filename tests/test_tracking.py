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


# --- the compiled tracker against the numpy one it replaced ---------------------------------
# tests/tracking_reference.py is the tracker as it was before it was compiled (numpy
# matrix algebra, one Python object per track): the brute-force reference.


def _random_observations(seed: int, steps: int, ids: list) -> list[tuple[float, list]]:
    """(control time, observations arriving then) for a control step of 10 ms: every
    observation field present or absent at random (orientations as quaternions or
    matrices), stamps up to 60 ms late and at times older than the track's newest, gaps
    of 0.7 s that make tracks stale, and a track (the last id) that is never observed."""
    rng = np.random.default_rng(seed)
    observed = ids[:-1]
    start = {key: rng.uniform(-1.0, 1.0, 3) for key in observed}
    velocity = {key: rng.uniform(-1.0, 1.0, 3) for key in observed}
    spin = {key: rng.uniform(-2.0, 2.0, 3) for key in observed}
    cycles, t = [], 0.0
    for _ in range(steps):
        t += 0.01 if rng.random() > 0.02 else 0.7  # a gap: every track goes stale
        arrived = []
        for key in observed:
            if rng.random() < 0.3:
                continue
            stamp = t - rng.uniform(0.0, 0.06)
            kwargs: dict = {}
            if rng.random() < 0.7:
                rotation = exp_so3(spin[key] * stamp)
                kwargs["orientation"] = rotation if rng.random() < 0.5 else _quat(rotation)
            if rng.random() < 0.5:
                kwargs["linear_velocity"] = velocity[key] + rng.normal(0.0, 0.05, 3)
            if rng.random() < 0.4:
                kwargs["angular_velocity"] = spin[key] + rng.normal(0.0, 0.05, 3)
            if rng.random() < 0.5:
                m = rng.normal(0.0, 0.01, (3, 3))
                kwargs["covariance"] = m @ m.T + 1e-5 * np.eye(3)
            center = start[key] + velocity[key] * stamp + rng.normal(0.0, 0.005, 3)
            arrived.append(Observation(key, stamp, center, **kwargs))
        rng.shuffle(arrived)  # several per track in a cycle: the older ones come after
        cycles.append((t, arrived))
    return cycles


def _quat(rotation: np.ndarray) -> np.ndarray:
    from rwoa.rotations import matrix_to_quat_wxyz

    return matrix_to_quat_wxyz(rotation)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_compiled_tracker_equals_the_numpy_reference(seed: int) -> None:
    """Snapshots, estimates, watchdog and counts of the compiled tracker equal the numpy
    tracker's to 1e-12 over a random observation sequence; the growth of every snapshot
    is the same number of growth steps."""
    from tracking_reference import ReferenceTracker

    shapes = {
        "box": Obstacle(center=[0.0, 0.0, 0.0], axes=[0.1, 0.2, 0.15], margin=1.2),
        "ball": Obstacle(center=[0.3, 0.0, 0.0], axes=[0.05, 0.05, 0.05], powers=[2, 2, 1]),
        7: Obstacle(center=[0.0, 0.0, 0.0], axes=[0.1, 0.1, 0.3], orientation=[0, 1, 0, 0]),
        "never": Obstacle(center=[0.0, 0.0, 0.0], axes=[0.1, 0.1, 0.1]),
    }
    params = TrackerParams(max_growth_m=0.05, stale_after_s=0.5, stale_command_scale=0.25)
    compiled, reference = Tracker(shapes, params), ReferenceTracker(shapes, params)
    seen = {"ignored": 0, "stale": 0, "capped": 0, "spin": 0, "fused": 0}
    for t, arrived in _random_observations(seed, 250, list(shapes)):
        compiled.update_all(arrived)
        reference.update_all(arrived)
        seen["fused"] += len(arrived)
        mine, theirs = compiled.obstacles(t), reference.obstacles(t)
        keys = compiled.packed(t).track_ids
        assert len(mine) == len(theirs) == len(keys) and "never" not in keys
        for key, a, b in zip(keys, mine, theirs, strict=True):
            np.testing.assert_allclose(a.kernel_row, b.kernel_row, rtol=1e-12, atol=1e-12)
            np.testing.assert_array_equal(a.scaled_axes(), b.scaled_axes())  # same steps
            growth = a.scaled_axes() - shapes[key].scaled_axes()
            seen["capped"] += bool(np.allclose(growth, 0.05, rtol=0.0, atol=1e-12))
        for key in shapes:
            _assert_estimates_equal(compiled.estimate(key, t), reference.estimate(key, t))
            assert compiled.track(key).ignored == reference.track(key).ignored
            assert compiled.track(key).updates == reference.track(key).updates
            if compiled.track(key).spin is not None:
                seen["spin"] += 1
        watchdog = compiled.watchdog(t)
        assert watchdog == reference.watchdog(t)
        assert compiled.packed(t).watchdog == watchdog
        seen["stale"] += bool(watchdog.stale)
    seen["ignored"] = sum(compiled.track(key).ignored for key in shapes)
    # the sequence exercised what it is for
    assert seen["ignored"] > 20 and seen["stale"] >= 2 and seen["capped"] > 0
    assert seen["spin"] > 100 and seen["fused"] > 400


def _assert_estimates_equal(mine: object, theirs: object) -> None:
    if theirs is None:
        assert mine is None
        return
    for a, b in zip(mine, theirs, strict=True):  # type: ignore[call-overload]
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)


def test_filter_equals_the_numpy_reference() -> None:
    """The compiled filter's prediction, both updates and the largest sigma equal the
    numpy filter's (matrix products, np.linalg.solve, eigvalsh) on random states."""
    import tracking_reference as ref

    rng = np.random.default_rng(5)
    for _ in range(50):
        a = rng.normal(size=(6, 6))
        state = kf.Gaussian(rng.normal(size=6), a @ a.T + 0.1 * np.eye(6))
        theirs = ref.Gaussian(state.mean, state.covariance)
        h, s = rng.uniform(-0.1, 0.3), rng.uniform(0.1, 3.0)
        _assert_gaussians_equal(kf.predict(state, h, s), ref.predict(theirs, h, s))
        for k, with_rate in ((3, False), (6, True)):
            b = rng.normal(size=(k, k))
            noise, innovation = 0.01 * (b @ b.T) + 1e-3 * np.eye(k), rng.normal(size=k)
            _assert_gaussians_equal(
                kf.update(state, innovation, noise, with_rate),
                ref.update(theirs, innovation, noise, with_rate),
            )
        block = state.covariance[:3, :3]
        assert kf.largest_sigma(block) == pytest.approx(ref.largest_sigma(block), rel=1e-12)
    isotropic = 4e-6 * np.eye(3)  # the closed form's special case: no off-diagonal terms
    assert kf.largest_sigma(isotropic) == pytest.approx(2e-3, rel=1e-15)
    nearly = isotropic + 1e-22 * np.ones((3, 3))  # p -> 0: nearly equal eigenvalues
    assert kf.largest_sigma(nearly) == pytest.approx(ref.largest_sigma(nearly), rel=1e-12)


def _assert_gaussians_equal(mine: kf.Gaussian, theirs: object) -> None:
    np.testing.assert_allclose(mine.mean, theirs.mean, rtol=1e-12, atol=1e-14)  # type: ignore[attr-defined]
    np.testing.assert_allclose(
        mine.covariance,
        theirs.covariance,
        rtol=1e-12,
        atol=1e-14,  # type: ignore[attr-defined]
    )


def test_packed_snapshot_equals_the_obstacle_snapshots() -> None:
    """``packed(t)``'s rows are ``obstacles(t)``'s kernel rows bit for bit, its views give
    their poses and true shapes, and fusing through ``packed(t, observations)`` is
    ``update_all`` then ``packed``."""
    shapes = [SHAPE, Obstacle(center=[0.0, 0.0, 0.0], axes=[0.05, 0.1, 0.1], powers=2)]
    one, other = Tracker(shapes), Tracker(shapes)
    for t, arrived in _random_observations(3, 60, [0, 1, 2])[:60]:
        arrived = [o for o in arrived if o.track_id in (0, 1)]
        one.update_all(arrived)
        packed = one.packed(t)
        np.testing.assert_array_equal(other.packed(t, arrived).rows, packed.rows)
        obstacles = one.obstacles(t)
        assert packed.track_ids == tuple(k for k in (0, 1) if one.track(k).t is not None)
        assert not packed.rows.flags.writeable and len(obstacles) == len(packed.track_ids)
        rows = np.array([o.kernel_row for o in obstacles]).reshape(-1, packed.rows.shape[1])
        np.testing.assert_array_equal(packed.rows, rows)
        for view, obstacle in zip(packed.obstacles, obstacles, strict=True):
            assert view.shape_key == obstacle.shape_key
            np.testing.assert_array_equal(view.powers, obstacle.powers)
            for name in ("axes", "center", "rotation", "linear_velocity", "angular_velocity"):
                np.testing.assert_array_equal(getattr(view, name), getattr(obstacle, name))
            x = np.array([0.3, 0.2, 0.1])
            np.testing.assert_allclose(view.point_velocity(x), obstacle.point_velocity(x))


def test_observation_row_names_every_field() -> None:
    from rwoa.tracking import _layout as L

    rotation = exp_so3([0.1, 0.2, 0.3])
    full = Observation(
        "a", 1.5, [1.0, 2.0, 3.0], rotation, [4.0, 5.0, 6.0], [7.0, 8.0, 9.0], 2.0 * np.eye(3)
    ).row
    assert full.shape == (L.OBSERVATION_SIZE,) and not full.flags.writeable
    assert full[L.T] == 1.5
    np.testing.assert_array_equal(full[L.CENTER : L.CENTER + 3], [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(full[L.ROTATION : L.ROTATION + 9], rotation.ravel())
    np.testing.assert_array_equal(full[L.LINEAR_VELOCITY : L.LINEAR_VELOCITY + 3], [4, 5, 6])
    np.testing.assert_array_equal(full[L.ANGULAR_VELOCITY : L.ANGULAR_VELOCITY + 3], [7, 8, 9])
    np.testing.assert_array_equal(full[L.COVARIANCE : L.COVARIANCE + 9], 2.0 * np.eye(3).ravel())
    flags = [L.HAS_ROTATION, L.HAS_LINEAR_VELOCITY, L.HAS_ANGULAR_VELOCITY, L.HAS_COVARIANCE]
    np.testing.assert_array_equal(full[flags], 1.0)
    bare = Observation("a", 1.5, [1.0, 2.0, 3.0]).row
    np.testing.assert_array_equal(bare[flags], 0.0)
    assert not np.any(bare[L.ROTATION : L.OBSERVATION_SIZE])


def test_a_bad_item_stops_the_batch_after_the_ones_before_it() -> None:
    """update_all fuses the observations before a bad item, as one call per item did."""

    class Tagged(Observation):  # a subclass is an Observation too
        pass

    tracker = Tracker({"a": SHAPE, "b": SHAPE})
    good = [Observation("a", 0.0, [1.0, 0.0, 0.0]), Tagged("b", 0.0, [0.0, 1.0, 0.0])]
    with pytest.raises(InvalidInput, match="track_id"):
        tracker.update_all([*good, Observation("z", 0.0, [0.0, 0.0, 0.0]), good[0]])
    assert tracker.track("a").updates == 1 and tracker.track("b").updates == 1
    with pytest.raises(InvalidInput, match="^observation"):
        tracker.update_all([good[0], "not an observation"])  # type: ignore[list-item]
    assert tracker.track("a").updates == 2
    with pytest.raises(InvalidInput, match="^t: "):
        tracker.packed(float("nan"), [good[0]])  # fused all the same
    assert tracker.track("a").updates == 3


@pytest.fixture(scope="module")
def panda():
    from rwoa.robot import load_robot

    return load_robot("panda")


@pytest.mark.parametrize("method", ["rwoa", "predictive"])
def test_tracked_controller_commands_are_those_of_the_obstacle_snapshots(
    method: str, panda
) -> None:
    """A WholeBodyController behind a TrackedController steps on the packed snapshot
    (rows and views, no rwoa.Obstacle built); its commands equal, bit for bit, the
    controller's on the tracker's rwoa.Obstacle snapshots with the watchdog's scale."""
    from rwoa.bench.latency import benchmark_obstacles
    from rwoa.control import make_controller
    from rwoa.ds import LinearDS

    q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785])
    ds = LinearDS(panda.ee_position(q0) + np.array([0.0, 0.3, -0.1]), 1.0)
    moving = benchmark_obstacles(panda, q0, 4, 4)
    shapes = [m.shape for m in moving]
    tracked = TrackedController(make_controller(method, panda, ds), Tracker(shapes))
    plain, tracker = make_controller(method, panda, ds), Tracker(shapes)
    q, near = q0.copy(), 0
    for k in range(40):
        t = 0.01 * k
        observations = [_observed(i, m, t - 0.02) for i, m in enumerate(moving)]
        observations = observations if k % 10 != 5 else []
        command = tracked.step(q, t, observations, 0.01)
        tracker.update_all(observations)
        expected = plain.step(q, t, tracker.obstacles(t), 0.01) * tracker.watchdog(t).command_scale
        np.testing.assert_array_equal(command, expected)
        near += plain.last.body is not None
        q = q + command * 0.01
    assert near > 10  # the obstacles were near the arm: distances were used


def _observed(track_id: int, moving, stamp: float) -> Observation:
    state = moving.motion.state(stamp)
    return Observation(
        track_id, stamp, state.center, state.rotation, state.linear_velocity,
        state.angular_velocity, 1e-6 * np.eye(3),
    )  # fmt: skip


def test_the_views_serve_the_exact_distances(panda) -> None:
    """Coal's distances (the fallback of the compiled evaluation) read the views' poses
    and shapes as they read the rwoa.Obstacle snapshots'."""
    q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785])
    ball = Obstacle(center=[0.0, 0.0, 0.0], axes=[0.06, 0.05, 0.08], powers=[1, 1, 2])
    tracker = Tracker([SHAPE, ball])
    ee = panda.ee_position(q0)
    tracker.update_all(
        [
            Observation(0, 0.0, ee + [0.2, 0.0, 0.0], exp_so3([0.3, 0.0, 0.1]), [0.1, 0, 0]),
            Observation(1, 0.0, ee + [0.0, -0.15, 0.05], None, None, [0.0, 0.0, 1.0]),
        ]
    )
    views = tracker.packed(0.05).obstacles
    obstacles = tracker.obstacles(0.05)
    exact = panda.evaluate_exact(q0, views, 0.5, pairs=True)
    expected = panda.evaluate_exact(q0, obstacles, 0.5, pairs=True)
    assert exact.pairs and len(exact.pairs) == len(expected.pairs)
    for a, b in zip(exact.pairs, expected.pairs, strict=True):
        assert a.distance == b.distance and a.obstacle_index == b.obstacle_index
    moved = views[0].with_pose(ee, np.eye(3), np.zeros(3), np.zeros(3))
    assert moved.shape_key == SHAPE.shape_key
    np.testing.assert_array_equal(moved.center, ee)


def test_controller_rows_must_be_obstacle_rows(panda) -> None:
    from rwoa.control import make_controller
    from rwoa.ds import LinearDS

    q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785])
    controller = make_controller("rwoa", panda, LinearDS(panda.ee_position(q0), 1.0))
    for rows in (np.zeros((1, 10)), np.zeros(29), [[0.0] * 29], np.zeros((1, 29), dtype=int)):
        with pytest.raises(InvalidInput, match="^rows"):
            controller.step(q0, 0.0, [SHAPE], 0.01, rows=rows)
