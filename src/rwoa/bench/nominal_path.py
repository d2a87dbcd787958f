"""The nominal path of a drawn scenario: the unmodulated linear DS, tracked by IK.

The linear DS ``x_dot = -gain (x - x_t)`` has a closed form (a straight line to the
target); :func:`nominal_path` tracks it with the start orientation by damped-least-squares
IK (:mod:`rwoa.robot.ik`). The scenario drawing (:mod:`rwoa.bench.generate`) aims
obstacles at the EE and body points along it.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from rwoa.bench.panda_geometry import body_point
from rwoa.robot.ik import track_positions
from rwoa.rotations import log_so3

if TYPE_CHECKING:
    from rwoa.robot.model import RobotModel


class NominalPath(NamedTuple):
    """The unmodulated straight-line path, tracked by IK (K samples, n joints)."""

    t: np.ndarray  # (K,) [s]
    q: np.ndarray  # (K, n)
    ee_position: np.ndarray  # (K, 3) [m] the DS's closed-form x(t)
    converged: bool  # final error <= 2 mm / 0.5 deg and no joint at a limit


def ds_path(x0: np.ndarray, target: np.ndarray, gain: float, t: np.ndarray) -> np.ndarray:
    """Closed form of ``x_dot = -gain (x - target)``: (K, 3) [m] at times ``t`` (K,)."""
    decay = np.exp(-gain * np.asarray(t, dtype=float))[:, None]
    return target + (np.asarray(x0) - target) * decay


def nominal_path(
    robot: RobotModel,
    q0: np.ndarray,
    target_position: np.ndarray,
    gain: float,
    duration_s: float,
    rate_hz: float = 25.0,
    damping: float = 0.02,
) -> NominalPath:
    """Track the DS's straight line with the start orientation by damped-least-squares
    IK (:func:`rwoa.robot.ik.track_positions`), one step per sample at ``rate_hz`` [Hz]:
    ``dq = J^T (J J^T + damping^2 I)^-1 [x(t_k+1) - x_k; log(R_0 R_k^T)] / dt`` (the step
    that lands on the next path point), scaled to the velocity limits."""
    dt = 1.0 / rate_hz
    steps = int(math.ceil(duration_s * rate_hz))
    t = np.arange(steps + 1) * dt
    pose = robot.ee_pose(q0)
    x_path = ds_path(pose.position, target_position, gain, t)  # (K, 3)
    rotation_goal = pose.rotation
    tracked = track_positions(robot, q0, x_path, rotation_goal, dt, damping)
    q = tracked.q[-1]
    final = robot.ee_pose(q)
    position_error = float(np.linalg.norm(final.position - x_path[-1]))
    orientation_error = float(np.linalg.norm(log_so3(rotation_goal.T @ final.rotation)))
    converged = (
        not tracked.hit_limit and position_error <= 2e-3 and orientation_error <= np.deg2rad(0.5)
    )
    return NominalPath(t, tracked.q, x_path, converged)


def configuration_at(path: NominalPath, t: float) -> np.ndarray:
    """Joint positions (n,) at time ``t`` [s], linearly interpolated along the path."""
    return np.array([np.interp(t, path.t, path.q[:, j]) for j in range(path.q.shape[1])])


def part_state(
    robot: RobotModel, path: NominalPath, part: str, t: float
) -> tuple[np.ndarray, np.ndarray]:
    """Nominal position (3,) [m] and velocity (3,) [m/s] of ``part`` at ``t`` [s]."""
    h = 0.5 * float(path.t[1] - path.t[0])
    positions = []
    for s in (t - h, t, t + h):
        s = min(max(s, 0.0), float(path.t[-1]))
        if part == "ee":
            positions.append(
                np.array([np.interp(s, path.t, path.ee_position[:, i]) for i in range(3)])
            )
        else:
            positions.append(body_point(robot, configuration_at(path, s), part))
    return positions[1], (positions[2] - positions[0]) / (2 * h)


__all__ = ["NominalPath", "configuration_at", "ds_path", "nominal_path", "part_state"]
