"""The suite's oracle, part 2: replay a found trajectory at physics rate and check it,
and describe how it avoided.

:func:`verify_trajectory` does not trust the search (:mod:`rwoa.bench.oracle`): it turns
the trajectory's positions at the control times into a joint-velocity schedule (one
command per control period, ``(q_{k+1} - q_k) / dt``), plays that schedule open loop
(:class:`PlaybackController`) in the project's kinematic simulator at the setup's physics
rate (MuJoCo geometry and distance queries, not the coal distances the search used) and
accepts it only if

- the schedule is within the velocity limits and, from rest, the acceleration limits
  (``|dq_k - dq_{k-1}| / dt``, ``dq_{-1} = 0``), and ends at rest;
- every physics sample is within the position limits;
- :func:`rwoa.sim.compute_metrics` finds no collision (whatever it counts: obstacles,
  and the floor and self-collision where it measures them), a minimum clearance of at least
  ``verify_margin_m`` and the target reached (1 cm, 2 degrees at the end; the EE stays
  there from ``time_to_target_s`` on).

:func:`avoidance_summary` says how the replayed trajectory avoided, against the nominal
path (the straight EE line to the target, tracked by IK: :mod:`rwoa.bench.nominal_path`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from rwoa.bench.nominal_path import NominalPath, configuration_at
from rwoa.bench.panda_geometry import body_point, segment_distance
from rwoa.errors import InvalidInput

if TYPE_CHECKING:
    from rwoa.obstacles import Obstacle
    from rwoa.robot.model import RobotModel
    from rwoa.sim.episode import Episode, EpisodeSetup

_LIMIT_TOLERANCE = 1e-9  # relative slack on the limit checks (rounding only)


class PlaybackController:
    """Plays a joint-velocity schedule (K, n) [rad/s], one row per control period,
    open loop (it ignores the measured ``q`` and the obstacles)."""

    def __init__(self, velocities: np.ndarray, dt: float) -> None:
        self.velocities = np.asarray(velocities, dtype=float)
        self.dt = float(dt)

    def reset(self) -> None:
        """Nothing to reset: the row played is a function of ``t`` alone."""

    def step(self, q: np.ndarray, t: float, obstacles: Sequence[Obstacle], dt: float) -> np.ndarray:
        """The schedule's row for the control step at ``t`` [s] (zero after its end)."""
        k = int(round(t / self.dt))
        if k >= len(self.velocities):
            return np.zeros(self.velocities.shape[1])
        return self.velocities[k]


def velocity_schedule(positions: np.ndarray, dt: float) -> np.ndarray:
    """(K, n) commands ``(q_{k+1} - q_k) / dt`` [rad/s] from (K + 1, n) positions at the
    control times."""
    positions = np.asarray(positions, dtype=float)
    if positions.ndim != 2 or len(positions) < 2:
        raise InvalidInput("positions", positions.shape, "(K + 1, n) with K >= 1")
    return np.diff(positions, axis=0) / float(dt)


class Verification(NamedTuple):
    """The replay's verdict."""

    verified: bool
    reasons: tuple[str, ...]  # why not (empty when verified)
    metrics: dict[str, Any]  # compute_metrics of the replay
    episode: Episode
    max_velocity_ratio: float  # max |dq| / dq_max over the schedule
    max_acceleration_ratio: float  # max |ddq| / ddq_max over the schedule


def verify_trajectory(
    robot: RobotModel,
    setup: EpisodeSetup,
    positions: np.ndarray,
    acceleration_limits: Sequence[float],
    verify_margin_m: float = 0.01,
) -> Verification:
    """Replay ``positions`` (K + 1, n) at the control times ``0, dt, .., K dt`` (K the
    setup's control steps) in the kinematic simulator and check it (module notes)."""
    from rwoa.sim import compute_metrics, run_episode
    from rwoa.sim.base import SimOptions

    dt = setup.control_dt
    n = len(robot.joint_names)
    positions = np.asarray(positions, dtype=float)
    if positions.shape != (setup.control_steps + 1, n):
        raise InvalidInput("positions", positions.shape, f"({setup.control_steps + 1}, {n})")
    if not np.allclose(positions[0], setup.q0, atol=1e-12):
        raise InvalidInput("positions[0]", positions[0], "the setup's q0")
    velocities = velocity_schedule(positions, dt)
    dq_max = np.asarray(robot.dq_max, dtype=float)
    ddq_max = np.asarray(acceleration_limits, dtype=float)
    accelerations = np.diff(np.vstack([np.zeros(n), velocities]), axis=0) / dt
    velocity_ratio = float(np.max(np.abs(velocities) / dq_max))
    acceleration_ratio = float(np.max(np.abs(accelerations) / ddq_max))
    reasons = []
    if velocity_ratio > 1.0 + _LIMIT_TOLERANCE:
        reasons.append(f"velocity limit exceeded ({velocity_ratio:.2f} x)")
    if acceleration_ratio > 1.0 + _LIMIT_TOLERANCE:
        reasons.append(f"acceleration limit exceeded ({acceleration_ratio:.2f} x)")
    if np.any(np.abs(velocities[-1]) / dq_max > 1e-6):
        reasons.append("does not end at rest")

    options = SimOptions(physics_rate_hz=setup.physics_rate_hz, limit_velocity=False)
    episode = run_episode(
        robot,
        PlaybackController(velocities, dt),
        setup,
        "kinematic",
        method="oracle",
        options=options,
        progress=False,
    )
    q = episode.physics.q  # (T, n)
    if np.any(q < np.asarray(robot.q_lower)) or np.any(q > np.asarray(robot.q_upper)):
        reasons.append("position limit exceeded")
    if np.any(np.abs(q[-1] - positions[-1]) > 1e-6):
        reasons.append("the replay left the planned path (clipped)")
    metrics = compute_metrics(episode)
    clearance = metrics["min_clearance_m"]
    if metrics["collision"]:  # which: obstacles (EE, body) and, where measured, more
        kinds = [k for k, v in metrics.items() if k.endswith("_collision") and v]
        reasons.append(f"collision: {', '.join(kinds)} (min obstacle clearance {clearance} m)")
    elif clearance is not None and clearance < verify_margin_m:
        reasons.append(f"clearance {clearance:.3f} m < {verify_margin_m} m")
    if not metrics["reached"]:
        reasons.append("target not reached")
    return Verification(
        not reasons, tuple(reasons), metrics, episode, velocity_ratio, acceleration_ratio
    )


# --- how it avoided -------------------------------------------------------------------
WAIT_SPEED_MPS = 0.02
"""EE speed [m/s] below which the EE counts as waiting (before it reaches the target)."""
OFF_PATH_M = 0.05
"""EE deviation [m] from the straight path above which the solution left the path."""
RETREAT_M = 0.05
"""Backing off [m]: the EE got this much farther from the target than it had been."""
WAIT_S = 0.3
"""Waiting [s]: the EE stood still (< WAIT_SPEED_MPS) this long before reaching."""
ELBOW_SWING_M = 0.10
"""Elbow displacement [m] from its nominal position (same time) counted as a swing."""


HOW_FIELDS = (
    "ee_path_deviation_m",
    "retreat_m",
    "wait_s",
    "elbow_displacement_m",
    "off_path",
    "retreat",
    "wait",
    "elbow_swing",
)
"""How a found solution avoided (:func:`avoidance_summary`)."""


def _longest_run(flags: np.ndarray) -> int:
    best = current = 0
    for flag in flags:
        current = current + 1 if flag else 0
        best = max(best, current)
    return best


def avoidance_summary(
    robot: RobotModel, episode: Episode, nominal: NominalPath, stride: int = 5
) -> dict[str, Any]:
    """How the replayed solution avoided, against the nominal path (every ``stride``-th
    physics sample): ``ee_path_deviation_m`` (max EE distance from the straight segment
    start -> target), ``retreat_m`` (max over t of the EE's distance to the target minus
    its smallest distance so far), ``wait_s`` (longest stretch with EE speed <
    :data:`WAIT_SPEED_MPS` while > 1 cm from the target), ``elbow_displacement_m`` (max
    distance of the elbow from its nominal position at the same time), and the flags
    ``off_path``, ``retreat``, ``wait``, ``elbow_swing`` (thresholds above)."""
    setup = episode.setup
    if setup.target_position is None:
        raise InvalidInput("episode.setup.target_position", None, "a target")
    t = episode.physics.t[::stride]  # (T',)
    x = episode.ee_position[::stride]  # (T', 3)
    q = episode.physics.q[::stride]  # (T', n)
    target = setup.target_position
    deviation = float(np.max(segment_distance(x, x[0], target)))
    distance = np.linalg.norm(x - target, axis=-1)  # (T',)
    retreat = float(np.max(distance - np.minimum.accumulate(distance)))
    speed = np.linalg.norm(np.diff(x, axis=0), axis=-1) / np.diff(t)  # (T' - 1,)
    waiting = (speed < WAIT_SPEED_MPS) & (distance[:-1] > 0.01)
    wait_s = float(_longest_run(waiting) * (t[1] - t[0])) if len(t) > 1 else 0.0
    elbow = np.array([body_point(robot, qk, "elbow") for qk in q])
    elbow_nominal = np.array(
        [body_point(robot, configuration_at(nominal, float(tk)), "elbow") for tk in t]
    )
    elbow_displacement = float(np.max(np.linalg.norm(elbow - elbow_nominal, axis=-1)))
    return {
        "ee_path_deviation_m": deviation,
        "retreat_m": retreat,
        "wait_s": wait_s,
        "elbow_displacement_m": elbow_displacement,
        "off_path": deviation > OFF_PATH_M,
        "retreat": retreat > RETREAT_M,
        "wait": wait_s >= WAIT_S,
        "elbow_swing": elbow_displacement > ELBOW_SWING_M,
    }


__all__ = [
    "ELBOW_SWING_M",
    "HOW_FIELDS",
    "OFF_PATH_M",
    "RETREAT_M",
    "WAIT_S",
    "WAIT_SPEED_MPS",
    "PlaybackController",
    "Verification",
    "avoidance_summary",
    "velocity_schedule",
    "verify_trajectory",
]
