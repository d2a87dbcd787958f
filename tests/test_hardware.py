"""The driver's parts without a robot: the FR3 model, the command shaper, the feeds, the
cycle (against a perfect robot stepped in simulated time). The drives of franky-sim over
libfranka's protocol are in tests/test_drive.py."""

from __future__ import annotations

import json
import math
import uuid
from pathlib import Path

import numpy as np
import pytest

from rwoa.errors import InvalidInput
from rwoa.hardware.feeds import SCHEMA, NetworkFeed, ScriptedFeed, parse_message
from rwoa.hardware.loop import PHASES, DriveSettings
from rwoa.hardware.shaping import CommandShaper
from rwoa.robot import load_robot
from rwoa.robot.robots import FRANKA_LIMITS

DATA = Path(__file__).parent / "data"
FR3 = FRANKA_LIMITS["fr3"]


# --- the FR3 model -------------------------------------------------------------------------
def test_fr3_has_the_datasheet_limits_and_the_panda_kinematics():
    fr3, panda = load_robot("fr3"), load_robot("panda")
    assert fr3.name == "fr3" and fr3.joint_names == panda.joint_names
    np.testing.assert_allclose(fr3.q_lower, FR3.q_lower)
    np.testing.assert_allclose(fr3.q_upper, FR3.q_upper)
    np.testing.assert_allclose(fr3.dq_max, FR3.dq_max)
    q = np.array([0.3, -0.4, 0.2, -2.0, 0.1, 1.8, 0.5])
    np.testing.assert_allclose(fr3.ee_position(q), panda.ee_position(q), atol=1e-12)


def test_fr3_limits_are_checked():
    with pytest.raises(InvalidInput, match="limits"):
        load_robot("fr3", limits={"q_lower": [0.0] * 7, "q_upper": [0.0] * 7})
    with pytest.raises(InvalidInput, match="keys among"):
        load_robot("fr3", limits={"ddq_max": [1.0] * 7})


# --- the shaper ----------------------------------------------------------------------------
def _shaped(targets: np.ndarray, shaper: CommandShaper) -> np.ndarray:
    return np.array([shaper.step(target).copy() for target in targets])


def test_shaper_keeps_velocity_acceleration_and_jerk_within_the_limits():
    rng = np.random.default_rng(3)
    shaper = CommandShaper(FR3.dq_max, FR3.ddq_max, FR3.dddq_max)
    # targets held for random stretches, some far past the velocity limit
    targets = np.repeat(rng.uniform(-4.0, 4.0, (400, 7)), rng.integers(1, 40, 400), axis=0)
    velocity = _shaped(np.vstack([np.zeros((1, 7)), targets]), shaper)
    acceleration = np.diff(velocity, axis=0) / 1e-3
    jerk = np.diff(acceleration, axis=0) / 1e-3
    assert np.all(np.abs(velocity) <= 0.9 * np.array(FR3.dq_max) + 1e-9)
    assert np.all(np.abs(acceleration) <= 0.9 * np.array(FR3.ddq_max) + 1e-6)
    assert np.all(np.abs(jerk) <= 0.9 * np.array(FR3.dddq_max) + 1e-3)
    # and it used them: some joint hit each limit
    assert np.abs(acceleration).max() > 0.85 * 10.0 and np.abs(jerk).max() > 0.85 * 5000.0


def test_shaper_settles_on_a_held_target_and_stops_within_its_braking_time():
    shaper = CommandShaper(FR3.dq_max, FR3.ddq_max, FR3.dddq_max)
    target = np.array([1.0, -0.5, 0.2, 2.0, -1.0, 0.0, 3.0])
    velocity = _shaped(np.tile(target, (600, 1)), shaper)
    np.testing.assert_allclose(velocity[-1], target, atol=1e-9)
    assert np.all(np.abs(velocity) <= np.abs(target) * 1.01 + 1e-9)  # no overshoot
    bound = shaper.braking_time_s()
    cycles = 0
    while not shaper.stopped():
        shaper.step(np.zeros(7))
        cycles += 1
    assert 0 < cycles * 1e-3 <= bound


def test_shaper_rejects_bad_limits():
    with pytest.raises(InvalidInput, match="dq_max"):
        CommandShaper([0.0] * 7, FR3.ddq_max, FR3.dddq_max)
    with pytest.raises(InvalidInput, match="limit_fraction"):
        CommandShaper(FR3.dq_max, FR3.ddq_max, FR3.dddq_max, limit_fraction=1.5)


# --- the feeds -----------------------------------------------------------------------------
def _message(**fields) -> bytes:
    base = {"schema": SCHEMA, "id": "sphere", "t": 1000.0, "center": [0.1, 0.2, 0.3]}
    base.update(fields)
    return json.dumps({k: v for k, v in base.items() if v is not None}).encode()


def test_a_good_message_is_an_observation_on_the_drive_clock():
    payload = _message(linear_velocity=[0.0, 0.5, 0.0], quat_wxyz=[1, 0, 0, 0])
    observation, reason = parse_message(payload, origin_unix_s=999.5)
    assert reason is None and observation is not None
    assert observation.track_id == "sphere" and observation.t == pytest.approx(0.5)
    np.testing.assert_allclose(observation.linear_velocity, [0.0, 0.5, 0.0])


@pytest.mark.parametrize(
    ("payload", "reason"),
    [
        (b"not json", "malformed"),
        (b"\xff\xfe", "malformed"),
        (b"[1, 2, 3]", "malformed"),
        (_message(schema="other/1"), "malformed"),
        (_message(id=7), "malformed"),
        (_message(center=[1, 2]), "malformed"),
        (_message(center="0,0,0"), "malformed"),
        (_message(center=None), "malformed"),
        (_message(t="now"), "malformed"),
        (_message(t=True), "malformed"),
        (
            b'{"schema": "rwoa.observation/1", "id": "sphere", "t": NaN, "center": [0, 0, 0]}',
            "non_finite",
        ),
        (
            b'{"schema": "rwoa.observation/1", "id": "sphere", "t": 1, "center": [0, Infinity, 0]}',
            "non_finite",
        ),
        (_message(linear_velocity=[1e300, 0, 0]), "invalid"),
        (_message(quat_wxyz=[0, 0, 0, 0]), "invalid"),
        (_message(covariance=[[1, 0, 0], [0, -1, 0], [0, 0, 1]]), "invalid"),
        (_message(t=1e300), "invalid"),
    ],
)
def test_a_bad_message_is_dropped_with_its_reason(payload, reason):
    assert parse_message(payload, origin_unix_s=1000.0) == (None, reason)


@pytest.fixture
def publisher():
    """A PUB socket on ZeroMQ's in-process transport (no network at all), the feed's
    context, and the endpoint."""
    import zmq

    context = zmq.Context.instance()
    socket = context.socket(zmq.PUB)
    endpoint = f"inproc://rwoa-test-feed-{uuid.uuid4().hex}"
    socket.bind(endpoint)
    yield socket, endpoint
    socket.close(0)


def _received(feed: NetworkFeed, now: float, polls: int = 50) -> list:
    import time

    observations = []
    for _ in range(polls):
        observations += feed.poll(now)
        time.sleep(0.002)
    return observations


def test_network_feed_counts_every_kind_of_bad_message_and_passes_only_good_ones(publisher):
    import time

    socket, endpoint = publisher
    feed = NetworkFeed(endpoint, ["sphere"], max_messages_per_poll=8, max_rate_hz=100.0)
    feed.start(origin_unix_s=1000.0)
    time.sleep(0.05)  # the subscription reaches the publisher
    good = [_message(t=1000.0 + 0.02 * k) for k in range(5)]  # drive times 0 .. 0.08 s
    bad = [
        b"{",  # malformed
        b'{"schema": "rwoa.observation/1", "id": "sphere", "t": 1, "center": [NaN, 0, 0]}',
        _message(quat_wxyz=[0, 0, 0, 0]),  # invalid
        _message(t=1000.0 + 5.0),  # from the future (now = 0.1 s)
        _message(id="ghost"),  # an unknown obstacle
        _message(t=1000.0 + 0.005),  # older than the newest
        _message(t=1000.0 + 0.0805),  # 0.5 ms after the newest: a flood at 100 Hz
    ]
    for payload in good + bad:
        socket.send(payload)
    observations = _received(feed, now=0.1)
    assert [round(o.t, 3) for o in observations] == [0.0, 0.02, 0.04, 0.06, 0.08]
    stats = feed.stats.to_dict()
    assert stats["received"] == 12 and stats["accepted"] == 5
    assert stats["dropped"] == {
        "malformed": 1,
        "non_finite": 1,
        "invalid": 1,
        "future": 1,
        "unknown": 1,
        "old": 1,
        "flood": 1,
    }
    feed.close()


def test_a_flood_never_takes_more_than_the_cap_per_poll(publisher):
    import time

    socket, endpoint = publisher
    feed = NetworkFeed(endpoint, ["sphere"], max_messages_per_poll=16, max_rate_hz=1000.0)
    feed.start(origin_unix_s=1000.0)
    time.sleep(0.05)
    for k in range(500):  # 500 messages 10 us apart: one track at 100 kHz
        socket.send(_message(t=1000.0 + 1e-5 * k))
    time.sleep(0.05)
    first = feed.poll(now=1.0)
    assert feed.stats.received == 16 and feed.stats.polls_at_cap == 1
    assert len(first) == 1  # one per millisecond of measurement time passes
    total = first + _received(feed, now=1.0, polls=60)
    assert feed.stats.received == 500
    assert len(total) == 5 and feed.stats.dropped["flood"] == 495
    feed.close()


def test_network_feed_checks_its_settings():
    with pytest.raises(InvalidInput, match="endpoint"):
        NetworkFeed("127.0.0.1:5557", ["a"])
    with pytest.raises(InvalidInput, match="max_messages_per_poll"):
        NetworkFeed("tcp://127.0.0.1:5557", ["a"], max_messages_per_poll=0)


def test_scripted_feed_waits_at_the_start_then_plays_the_motion():
    from rwoa.scenario_run import load

    scenario = load(DATA / "elbow_sphere_fr3.toml")
    feed = ScriptedFeed(scenario.obstacles, ["sphere"], rate_hz=100.0)
    feed.start(0.0)
    before = feed.poll(0.0)
    assert np.allclose(before[0].linear_velocity, 0.0)
    np.testing.assert_allclose(before[0].center, [-0.07, -0.6, 0.66])
    assert feed.poll(0.005) == []  # 100 Hz
    feed.begin(1.0)
    later = feed.poll(1.8)  # scenario time 0.8 s: half way, at 0.3 m/s
    np.testing.assert_allclose(later[0].center, [-0.07, -0.36, 0.66], atol=1e-9)
    np.testing.assert_allclose(later[0].linear_velocity, [0.0, 0.3, 0.0], atol=1e-9)


def test_scripted_feed_spreads_its_obstacles_over_the_period():
    from rwoa.scenario_run import load

    scenario = load("cell_fr3_10")
    feed = ScriptedFeed(scenario.obstacles, rate_hz=100.0)
    feed.start(0.0)
    counts = [len(feed.poll(k * 1e-3)) for k in range(1000)]  # 1 s of 1 kHz cycles
    assert max(counts) == 1  # one 30 us observation a cycle at most
    assert sum(counts) == pytest.approx(10 * 100, abs=10)  # every obstacle at 100 Hz


# --- the cycle against a perfect robot --------------------------------------------------------
def _loop(method: str = "rwoa", every: int = 1, source=None, **settings):
    from rwoa.hardware.drive import build_loop

    built = build_loop(
        DATA / "elbow_sphere_fr3.toml",
        method,
        obstacles=source,
        every=every,
        settings=DriveSettings(**settings),
    )
    return built.loop, built.robot, built.setup


def _run(loop, q_start, stop_at=None, cycles=30000):
    """A perfect robot: q integrates the command; simulated time, 1 ms a cycle."""
    loop.warm_up(loop.source.obstacles if hasattr(loop.source, "obstacles") else ())
    loop.start(0.0)
    q, dq = np.array(q_start, dtype=float), np.zeros(7)
    for k in range(cycles):
        now = k * 1e-3
        if stop_at is not None and now >= stop_at:
            loop.request_stop("interrupted (Ctrl-C)")
        command, finished = loop.cycle(q.copy(), dq.copy(), 1e-3, now)
        if finished:
            return k
        dq = command.copy()
        q = q + dq * 1e-3
    raise AssertionError("the loop never finished")


def test_the_loop_moves_to_the_start_runs_the_scenario_and_stops_at_rest():
    from rwoa.hardware.drive import recorded_episode
    from rwoa.sim import compute_metrics

    loop, robot, setup = _loop()
    _run(loop, [0.0, 0.0, 0.0, -1.57, 0.0, 1.57, 0.785])
    assert loop.stop_reason == "completed"
    log = loop.log
    phases = log.phase[: log.count]
    assert [PHASES[p] for p in sorted(set(phases.tolist()))] == ["move", "wait", "run", "stop"]
    run = phases == 2
    assert np.all(np.abs(log.q[np.argmax(run)] - setup.q0) <= 5e-3)  # the run began at q0
    assert run.sum() == pytest.approx(5000, abs=2)  # the scenario's 5 s
    np.testing.assert_array_equal(log.dq_cmd[log.count - 1], 0.0)
    episode = recorded_episode(loop, robot, setup, "rwoa", scripted=True)
    metrics = compute_metrics(episode)
    assert not metrics["collision"] and metrics["reached"]
    assert metrics["min_body_clearance_m"] > 0.05


def test_the_controller_steps_every_kth_cycle_and_the_command_is_interpolated():
    loop, _, _ = _loop(every=10)
    _run(loop, [0.0, -0.47, 0.0, -2.5, 0.0, 2.03, 0.785])
    log = loop.log
    run = np.flatnonzero(log.phase[: log.count] == 2)
    stepped = log.step_ns[run] > 0
    assert stepped.sum() == pytest.approx(len(run) / 10, abs=1)
    assert np.all(np.flatnonzero(stepped) % 10 == 0)
    command = log.dq_cmd[run]
    assert np.abs(np.diff(command, axis=0)).max() <= 0.9 * 10.0 * 1e-3 + 1e-9  # a_max h


def test_ctrl_c_and_a_controller_error_end_in_a_smooth_stop():
    loop, _, _ = _loop()
    end = _run(loop, [0.0, -0.47, 0.0, -2.5, 0.0, 2.03, 0.785], stop_at=1.5)
    assert loop.stop_reason == "interrupted (Ctrl-C)"
    assert end * 1e-3 - 1.5 <= loop.shaper.braking_time_s() + 0.3

    loop, _, _ = _loop()

    def broken(*args):
        raise RuntimeError("boom")

    loop.controller.controller.step = broken
    _run(loop, [0.0, -0.47, 0.0, -2.5, 0.0, 2.03, 0.785])
    assert loop.stop_reason == "controller error: RuntimeError: boom"
    assert loop.step_errors == 1


class _SilentAfter:
    """A scripted feed that goes quiet at drive time ``silent_after``."""

    def __init__(self, inner: ScriptedFeed, silent_after: float) -> None:
        self.inner, self.silent_after, self.stats = inner, silent_after, inner.stats

    def start(self, origin):
        self.inner.start(origin)

    def begin(self, now):
        self.inner.begin(now)

    def poll(self, now):
        return [] if now >= self.silent_after else self.inner.poll(now)

    def close(self):
        return None


def test_a_stale_feed_stops_the_arm_within_the_watchdog_time_plus_braking():
    from rwoa.scenario_run import load

    scenario = load(DATA / "elbow_sphere_fr3.toml")
    source = _SilentAfter(ScriptedFeed(scenario.obstacles, ["sphere"]), silent_after=2.0)
    loop, _, _ = _loop(source=source)
    end = _run(loop, [0.0, -0.47, 0.0, -2.5, 0.0, 2.03, 0.785])
    assert loop.stop_reason.startswith("stale feed: no data for sphere")
    stale_after = loop.tracker.params.stale_after_s
    log = loop.log
    last_data = 2.0 - 0.01  # the feed's last 100 Hz measurement before it went quiet
    assert end * 1e-3 <= last_data + stale_after + loop.shaper.braking_time_s() + 1e-2
    assert not math.isnan(log.t[log.count - 1])
