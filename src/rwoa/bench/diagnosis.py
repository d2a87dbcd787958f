"""What happened in one suite run: diagnostics from the episode's log, failure classes.

:func:`episode_diagnostics` measures the :data:`DIAGNOSTIC_COLUMNS` of ``results.csv``
from an episode; :func:`failure_mode` classes a row in one line and
:func:`describe_failure` says in words what happened.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from rwoa.obstacles import MovingObstacle
    from rwoa.robot.model import RobotModel
    from rwoa.sim import Episode

DIAGNOSTIC_COLUMNS = (
    "collision_time_s",
    "collision_obstacle",
    "collision_part",
    "collision_link",
    "collision_obstacle_speed_mps",
    "warning_time_s",
    "closing_speed_mps",
    "min_clearance_time_s",
    "min_clearance_obstacle",
    "joint_limit_fraction",
    "joints_at_limit",
    "final_ee_speed_mps",
    "stalled",
    "failure_mode",
    "error",
    "wall_time_s",
)
"""What happened, from the episode's log (see :func:`episode_diagnostics`):

- ``collision_*``: the first sample with a clearance < 0 (to an obstacle, the floor or
  the robot itself; an obstacle first at the same sample): its time [s], the obstacle
  (1-based, as ``obstacle k`` in the scenario; None for the floor and self), the part
  (``ee`` / ``body`` / ``floor`` / ``self``), the robot link (self: ``linkA+linkB``),
  the obstacle's speed [m/s];
- ``warning_time_s``: from the last time that obstacle was farther than the controller's
  influence distance ``d_i`` to the collision [s] (the whole time before it if it never
  was; None for the floor and self); ``closing_speed_mps``: how fast the clearance fell
  over the 0.1 s before [m/s];
- ``min_clearance_time_s`` / ``min_clearance_obstacle``: where the minimum clearance was;
- ``joint_limit_fraction``: share of samples with a joint within 0.03 rad of a limit;
  ``joints_at_limit``: the joints (names, ``;``-separated) near a limit for >= 10% of
  the episode;
- ``final_ee_speed_mps``: mean EE speed over the last 0.5 s; ``stalled``: not reached,
  position error > tolerance and that speed < 1 cm/s;
- ``failure_mode``: a one-line class of the failure (None for a success; see
  :func:`failure_mode`); ``error``: the exception of a run that raised;
- ``wall_time_s``: wall time of the run (a timing column).
"""


_JOINT_LIMIT_MARGIN_RAD = 0.03
_SHORT_WARNING_S = 0.3
_FAST_OBSTACLE_MPS = 1.0
_STALL_SPEED_MPS = 0.01


def _obstacle_speed(moving: MovingObstacle, t: float) -> float:
    return float(np.linalg.norm(moving.at(t).linear_velocity))


def _link(geometry_name: str) -> str:
    """The link of a Pinocchio geometry name ``f"{link}_{k}"``."""
    return geometry_name.rsplit("_", 1)[0]


def _first_robot_collision(physics: Any) -> tuple[int, str, str, np.ndarray] | None:
    """(sample, ``"floor"`` or ``"self"``, link(s), that clearance series) of the first
    floor or self collision, or None (also for a log without those measurements)."""
    names = physics.robot_geometry_names
    first = None
    for part, series, which in (
        ("floor", physics.floor_clearance, physics.floor_geometry),
        ("self", physics.self_clearance, physics.self_pair),
    ):
        if series is None:
            continue
        hits = np.flatnonzero(np.asarray(series) < 0.0)
        if hits.size and (first is None or hits[0] < first[0]):
            k = int(hits[0])
            indices = np.atleast_1d(which[k])
            link = "+".join(_link(names[int(i)]) for i in indices) if names else None
            first = (k, part, link, np.asarray(series))
    return first


def episode_diagnostics(
    robot: RobotModel, episode: Episode, influence_distance: float
) -> dict[str, Any]:
    """The diagnostic columns of one episode (see :data:`DIAGNOSTIC_COLUMNS`)."""
    from rwoa.sim import Tolerances

    physics = episode.physics
    t = np.asarray(physics.t)  # (T,)
    q = np.asarray(physics.q)  # (T, n)
    measured = (c for c in DIAGNOSTIC_COLUMNS if c not in ("failure_mode", "error", "wall_time_s"))
    out: dict[str, Any] = dict.fromkeys(measured)
    clearance = np.asarray(physics.clearance)  # (T, N)
    obstacles = episode.setup.obstacles
    robot_hit = _first_robot_collision(physics)
    if clearance.size:
        overall = clearance.min(axis=1)  # (T,)
        k_min = int(np.argmin(overall))
        out["min_clearance_time_s"] = float(t[k_min])
        out["min_clearance_obstacle"] = int(np.argmin(clearance[k_min])) + 1
        hits = np.flatnonzero(overall < 0.0)
        if hits.size and (robot_hit is None or hits[0] <= robot_hit[0]):
            k = int(hits[0])
            j = int(np.argmin(clearance[k]))
            ee_k, body_k = float(physics.ee_clearance[k, j]), float(physics.body_clearance[k, j])
            part = "ee" if ee_k <= body_k else "body"
            closest = robot.closest_pairs(q[k], [obstacles[j].at(float(t[k]))], 1, portion=part)
            far = np.flatnonzero(clearance[:k, j] > influence_distance)
            k_before = int(np.searchsorted(t, t[k] - 0.1))
            elapsed = float(t[k] - t[k_before])
            out.update(
                collision_time_s=float(t[k]),
                collision_obstacle=j + 1,
                collision_part=part,
                collision_link=closest[0].link if closest else None,
                collision_obstacle_speed_mps=_obstacle_speed(obstacles[j], float(t[k])),
                warning_time_s=float(t[k] - (t[far[-1]] if far.size else 0.0)),
                closing_speed_mps=(
                    float((clearance[k_before, j] - clearance[k, j]) / elapsed)
                    if elapsed > 0
                    else None
                ),
            )
            robot_hit = None
    if robot_hit is not None:
        k, part, link, series = robot_hit
        k_before = int(np.searchsorted(t, t[k] - 0.1))
        elapsed = float(t[k] - t[k_before])
        out.update(
            collision_time_s=float(t[k]),
            collision_part=part,
            collision_link=link,
            closing_speed_mps=(
                float((series[k_before] - series[k]) / elapsed) if elapsed > 0 else None
            ),
        )
    lower = np.asarray(robot.q_lower, dtype=float)
    upper = np.asarray(robot.q_upper, dtype=float)
    near = (q - lower < _JOINT_LIMIT_MARGIN_RAD) | (upper - q < _JOINT_LIMIT_MARGIN_RAD)  # (T, n)
    out["joint_limit_fraction"] = float(near.any(axis=1).mean())
    joints = np.flatnonzero(near.mean(axis=0) >= 0.1)
    out["joints_at_limit"] = ";".join(robot.joint_names[j] for j in joints) or None
    ee = np.asarray(episode.ee_position)  # (T, 3)
    k_tail = int(np.searchsorted(t, t[-1] - 0.5))
    span = float(t[-1] - t[k_tail])
    tail_length = float(np.sum(np.linalg.norm(np.diff(ee[k_tail:], axis=0), axis=-1)))
    out["final_ee_speed_mps"] = tail_length / span if span > 0 else 0.0
    target = episode.setup.target_position
    error = None if target is None else float(np.linalg.norm(ee[-1] - target))
    out["stalled"] = bool(
        error is not None
        and error > Tolerances().position_m
        and out["final_ee_speed_mps"] < _STALL_SPEED_MPS
    )
    return out


def failure_mode(row: dict[str, Any]) -> str:
    """A one-line class of what went wrong in a row ("" for a success)."""
    from rwoa.sim import Tolerances

    if row.get("error"):
        return "error"
    if row.get("collision"):
        if row.get("collision_part") == "floor":
            return "arm hits the floor"
        if row.get("collision_part") == "self":
            return "self-collision"
        who = "EE" if row.get("collision_part") == "ee" else "body"
        speed = row.get("collision_obstacle_speed_mps") or 0.0
        if speed == 0.0:
            what = "a static obstacle"
        else:
            what = "a fast (>= 1 m/s)" if speed >= _FAST_OBSTACLE_MPS else "a slow (< 1 m/s)"
            what += " obstacle"
        warning = row.get("warning_time_s")
        short = warning is not None and warning < _SHORT_WARNING_S
        return f"{who} hit by {what}" + (f" with < {_SHORT_WARNING_S} s warning" if short else "")
    if row.get("reached"):
        return ""
    tolerance = Tolerances().position_m
    position_error = row.get("final_position_error_m")
    if position_error is not None and position_error <= tolerance:
        return "orientation not reached"
    limits = (row.get("joint_limit_fraction") or 0.0) >= 0.5
    if row.get("stalled"):
        return "EE stalls at joint limits" if limits else "EE stalls (local minimum)"
    return "EE still moving at the end (too slow)"


def describe_failure(row: dict[str, Any]) -> str:
    """What happened in a failed run, in words."""
    if row.get("error"):
        return f"error: {row['error']}"
    words = []
    if row.get("collision"):
        flags = (
            ("EE", "ee_collision"),
            ("body", "body_collision"),
            ("floor", "floor_collision"),
            ("self", "self_collision"),
        )
        parts = [p for p, flag in flags if row.get(flag)]
        first = f"{' and '.join(parts)} collision; first at t={row['collision_time_s']:.2f} s "
        if row.get("collision_part") in ("floor", "self"):
            what = "the floor" if row["collision_part"] == "floor" else "itself"
            words.append(first + f"({row['collision_link']}) with {what}")
        else:
            speed = row.get("collision_obstacle_speed_mps")
            moving = "static" if not speed else f"{speed:.2f} m/s"
            words.append(
                first + f"({row['collision_link']}) with obstacle {row['collision_obstacle']} "
                f"({moving}), warning {row['warning_time_s']:.2f} s"
            )
    else:
        words.append("no collision")
    if row.get("reached"):
        words.append("reached")
    else:
        error = row.get("final_position_error_m")
        words.append(
            "not reached"
            + (f" (final error {error:.3f} m)" if error is not None else "")
            + (", stalled" if row.get("stalled") else "")
        )
    if row.get("joints_at_limit"):
        words.append(f"{row['joints_at_limit'].replace(';', ', ')} at a limit")
    return "; ".join(words)


__all__ = ["DIAGNOSTIC_COLUMNS", "describe_failure", "episode_diagnostics", "failure_mode"]
