"""The ``metrics.json`` record of an episode (design.md §4).

Fields, in order: ``method, robot, scenario, collision, ee_collision, body_collision,
floor_collision, self_collision, min_clearance_m, min_ee_clearance_m,
min_body_clearance_m, min_floor_clearance_m, min_self_clearance_m, reached,
final_position_error_m, final_orientation_error_rad, time_to_target_s, step_time_us
{median, p99, max}, duration_s, control_rate_hz``.

- Clearances are the simulator's signed distances between the robot's collision
  geometry and the obstacles' true shapes (no margin), minimum over every physics step
  (the same samples ``trajectory.npz`` holds) and every obstacle; a collision is a
  clearance < 0. Without obstacles (or without EE/body geometry) a minimum is ``inf``:
  it is written as ``null`` and the collision flag is ``false``. ``min_clearance_m`` is
  the obstacles' (EE and body).
- ``min_floor_clearance_m``: the lowest point of the robot's moving geometry above the
  floor, ``min_self_clearance_m``: the least signed distance between two of the robot's
  links that can collide (which: :class:`rwoa.sim.clearance.RobotClearanceProbe`), both
  over every physics step; ``floor_collision`` / ``self_collision``: that minimum < 0.
  ``collision`` is true for any collision: an obstacle, the floor or the robot itself.
- ``reached``: at the final sample the EE position error is <= ``position_m`` (1 cm)
  and the orientation error (angle of ``R_target^T R_ee``) <= ``orientation_rad`` (2 deg).
  ``time_to_target_s`` is the first sample time from which the error stays within both
  tolerances to the end (``null`` if the final sample is outside). Without a target the
  errors and the time are ``null`` and ``reached`` is ``false``.
- ``step_time_us``: wall time of ``controller.step`` per control step [us].
- JSON never holds NaN or inf (``allow_nan=False``).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from rwoa._validate import positive_scalar

if TYPE_CHECKING:
    from rwoa.sim.episode import Episode

METRIC_FIELDS = (
    "method",
    "robot",
    "scenario",
    "collision",
    "ee_collision",
    "body_collision",
    "floor_collision",
    "self_collision",
    "min_clearance_m",
    "min_ee_clearance_m",
    "min_body_clearance_m",
    "min_floor_clearance_m",
    "min_self_clearance_m",
    "reached",
    "final_position_error_m",
    "final_orientation_error_rad",
    "time_to_target_s",
    "step_time_us",
    "duration_s",
    "control_rate_hz",
)


@dataclass(frozen=True)
class Tolerances:
    """When the EE counts as at the target.

    Attributes:
        position_m: Position error tolerance [m].
        orientation_rad: Orientation error tolerance [rad].
    """

    position_m: float = 0.01
    orientation_rad: float = float(np.deg2rad(2.0))

    def __post_init__(self) -> None:
        object.__setattr__(self, "position_m", positive_scalar("position_m", self.position_m))
        object.__setattr__(
            self, "orientation_rad", positive_scalar("orientation_rad", self.orientation_rad)
        )


def rotation_angle(rotation_error: np.ndarray) -> np.ndarray:
    """Angle [rad] of rotations (..., 3, 3), robust near 0 and pi."""
    r = np.asarray(rotation_error, dtype=float)
    vee = np.stack(
        [r[..., 2, 1] - r[..., 1, 2], r[..., 0, 2] - r[..., 2, 0], r[..., 1, 0] - r[..., 0, 1]],
        axis=-1,
    )
    cos = (np.trace(r, axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.arctan2(np.linalg.norm(vee, axis=-1) / 2.0, cos)


def tracking_errors(episode: Episode) -> tuple[np.ndarray, np.ndarray] | None:
    """(T,) position errors [m] and (T,) orientation errors [rad] to the target, or None."""
    setup = episode.setup
    if setup.target_position is None:
        return None
    position_error = np.linalg.norm(episode.ee_position - setup.target_position, axis=-1)
    if setup.target_rotation is None:
        orientation_error = np.zeros_like(position_error)
    else:
        relative = np.einsum("ji,tjk->tik", setup.target_rotation, episode.ee_rotation)
        orientation_error = rotation_angle(relative)
    return position_error, orientation_error


def _finite_or_none(value: float) -> float | None:
    return float(value) if np.isfinite(value) else None


def _minimum(values: np.ndarray) -> float | None:
    return _finite_or_none(np.min(values)) if values.size else None


def _optional_minimum(values: np.ndarray | None) -> float | None:
    return None if values is None else _minimum(np.asarray(values))


def compute_metrics(episode: Episode, tolerances: Tolerances | None = None) -> dict[str, Any]:
    """The metrics.json dictionary of an :class:`~rwoa.sim.episode.Episode`."""
    tolerances = Tolerances() if tolerances is None else tolerances
    physics = episode.physics
    min_ee = _minimum(physics.ee_clearance)
    min_body = _minimum(physics.body_clearance)
    finite = [v for v in (min_ee, min_body) if v is not None]
    min_all = min(finite) if finite else None
    min_floor = _optional_minimum(physics.floor_clearance)
    min_self = _optional_minimum(physics.self_clearance)
    flags = {
        "ee_collision": min_ee is not None and min_ee < 0.0,
        "body_collision": min_body is not None and min_body < 0.0,
        "floor_collision": min_floor is not None and min_floor < 0.0,
        "self_collision": min_self is not None and min_self < 0.0,
    }

    reached, final_position, final_orientation, time_to_target = False, None, None, None
    errors = tracking_errors(episode)
    if errors is not None:
        position_error, orientation_error = errors
        within = (position_error <= tolerances.position_m) & (
            orientation_error <= tolerances.orientation_rad
        )
        final_position = float(position_error[-1])
        final_orientation = float(orientation_error[-1])
        reached = bool(within[-1])
        if reached:
            outside = np.flatnonzero(~within)
            first = 0 if outside.size == 0 else int(outside[-1]) + 1
            time_to_target = float(physics.t[first])

    step_us = np.asarray(episode.step_time_ns, dtype=float) / 1e3
    step_time = {
        "median": float(np.median(step_us)) if step_us.size else None,
        "p99": float(np.percentile(step_us, 99)) if step_us.size else None,
        "max": float(np.max(step_us)) if step_us.size else None,
    }
    metrics = {
        "method": str(episode.method),
        "robot": str(episode.robot_name),
        "scenario": str(episode.scenario_name),
        "collision": any(flags.values()),
        **flags,
        "min_clearance_m": min_all,
        "min_ee_clearance_m": min_ee,
        "min_body_clearance_m": min_body,
        "min_floor_clearance_m": min_floor,
        "min_self_clearance_m": min_self,
        "reached": reached,
        "final_position_error_m": final_position,
        "final_orientation_error_rad": final_orientation,
        "time_to_target_s": time_to_target,
        "step_time_us": step_time,
        "duration_s": float(episode.duration_s),
        "control_rate_hz": float(episode.control_rate_hz),
    }
    return metrics


def metrics_json(metrics: dict[str, Any]) -> str:
    """Serialize metrics; raises ``ValueError`` on NaN or inf."""
    return json.dumps(metrics, indent=2, allow_nan=False)


def write_metrics(path: str | Path, metrics: dict[str, Any]) -> Path:
    """Write ``metrics`` as JSON to ``path`` and return the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(metrics_json(metrics) + "\n")
    return path


__all__ = [
    "METRIC_FIELDS",
    "Tolerances",
    "compute_metrics",
    "metrics_json",
    "rotation_angle",
    "tracking_errors",
    "write_metrics",
]
