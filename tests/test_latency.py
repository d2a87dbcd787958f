"""Tests of rwoa.bench.latency: the tracked run (the tracker plus the controller step)
reports what the plain run reports, and the tracker's and the observations' times."""

from __future__ import annotations

import json

import numpy as np

from rwoa.bench.latency import feed_observations, latency_benchmark
from rwoa.obstacles import MovingObstacle, Obstacle, Sinusoid


def test_tracked_latency_has_the_plain_report_and_the_tracker_times(tmp_path) -> None:
    path = tmp_path / "latency.json"
    plain = latency_benchmark("panda", [2], steps=30, warmup=5, seed=1)
    tracked = latency_benchmark(
        "panda", [2], steps=30, warmup=5, seed=1, tracked=True, json_path=path
    )
    assert json.loads(path.read_text()) == tracked
    assert not plain["tracked"] and tracked["tracked"]
    (row,) = tracked["results"]
    assert set(plain["results"][0]) < set(row)
    assert set(row) - set(plain["results"][0]) == {
        "tracker_median_us", "tracker_p99_us", "observation_median_us", "observation_p99_us"
    }  # fmt: skip
    assert 0.0 < row["tracker_median_us"] <= row["tracker_p99_us"]
    assert 0.0 < row["median_us"] <= row["p99_us"] <= row["max_us"]
    assert row["near_at_start"] == plain["results"][0]["near_at_start"]


def test_feed_observations_are_the_states_measured_late() -> None:
    shape = Obstacle(center=[0.0, 0.0, 0.0], axes=[0.1, 0.1, 0.1])
    moving = MovingObstacle(shape, Sinusoid(np.zeros(3), np.array([0.1, 0.0, 0.0]), 0.5))
    (observation,) = feed_observations([moving], 1.0, delay=0.25)
    state = moving.motion.state(0.75)
    assert observation.track_id == 0 and observation.t == 0.75
    np.testing.assert_array_equal(observation.center, state.center)
    np.testing.assert_array_equal(observation.linear_velocity, state.linear_velocity)
    np.testing.assert_array_equal(observation.rotation, state.rotation)
