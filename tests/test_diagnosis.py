"""Failure diagnosis of suite runs (rwoa.bench.diagnosis)."""

from __future__ import annotations

from rwoa.bench.diagnosis import describe_failure, failure_mode


def test_failure_mode_classes():
    base = {"error": None, "collision": False, "reached": True}
    assert failure_mode(base) == ""
    assert failure_mode(dict(base, error="ValueError: x")) == "error"
    hit = dict(base, collision=True, collision_part="body", collision_obstacle_speed_mps=1.8)
    assert failure_mode(dict(hit, warning_time_s=0.1)) == (
        "body hit by a fast (>= 1 m/s) obstacle with < 0.3 s warning"
    )
    assert failure_mode(dict(hit, collision_part="ee", collision_obstacle_speed_mps=0.0)) == (
        "EE hit by a static obstacle"
    )
    missed = dict(base, reached=False, final_position_error_m=0.2, joint_limit_fraction=0.0)
    assert failure_mode(dict(missed, stalled=True)) == "EE stalls (local minimum)"
    assert failure_mode(dict(missed, stalled=True, joint_limit_fraction=0.9)) == (
        "EE stalls at joint limits"
    )
    assert failure_mode(dict(missed, stalled=False)) == "EE still moving at the end (too slow)"
    assert failure_mode(dict(missed, final_position_error_m=0.005)) == "orientation not reached"


def test_describe_failure_in_words():
    row = {
        "error": None,
        "collision": True,
        "ee_collision": False,
        "body_collision": True,
        "collision_obstacle_speed_mps": 1.25,
        "collision_time_s": 1.5,
        "collision_link": "panda_link5",
        "collision_obstacle": 2,
        "warning_time_s": 0.4,
        "reached": False,
        "final_position_error_m": 0.1234,
        "stalled": True,
        "joints_at_limit": "panda_joint4;panda_joint6",
    }
    assert describe_failure(row) == (
        "body collision; first at t=1.50 s (panda_link5) with obstacle 2 (1.25 m/s), "
        "warning 0.40 s; not reached (final error 0.123 m), stalled; "
        "panda_joint4, panda_joint6 at a limit"
    )
    assert describe_failure({"error": "ValueError: x"}) == "error: ValueError: x"
