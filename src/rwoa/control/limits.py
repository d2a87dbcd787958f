"""Joint limits the paper leaves out: velocity scaling and position-limit saturation.

* Velocity limits: the whole command is scaled by one factor ``s <= 1`` so that every
  ``|dq_i| <= dq_max_i``. Scaling keeps the direction of the EE motion. (This is what the
  peers and ``limit_mode = "uniform"`` do; ``rwoa``'s default, ``"priority"``, scales
  the task part alone and fits the null-space terms into what is left:
  ``rwoa.control.avoidance.nullspace``.)
* Position limits: a joint may not move further than ``(limit - buffer - q_i)`` in one
  control period. A joint whose command would cross it is saturated at that bound and
  the task is solved again with the remaining joints (saturation in the null space,
  after Flacco, De Luca & Khatib 2012). A joint already beyond its buffered limit may
  only move back inside. Both are documented clamps, reported in the step diagnostics.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol

import numpy as np

from rwoa._numba import jit as _jit
from rwoa.control.params import ControllerParams


class RobotLimits(Protocol):
    """The joint limits of a robot model (``rwoa.robot.RobotModel`` has them)."""

    dof: int
    q_lower: np.ndarray  # (n,) [rad]
    q_upper: np.ndarray  # (n,) [rad]
    dq_max: np.ndarray  # (n,) [rad/s]


@_jit
def position_bounds(
    q: np.ndarray, q_lower: np.ndarray, q_upper: np.ndarray, buffer: float, dt: float
) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover - compiled
    """Joint-velocity bounds (lo, hi) [rad/s] that keep ``q + dq dt`` inside the limits."""
    lo = np.minimum((q_lower + buffer - q) / dt, 0.0)
    hi = np.maximum((q_upper - buffer - q) / dt, 0.0)
    return lo, hi


@_jit
def outside(dq: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:  # pragma: no cover
    """Mask of joints whose velocity is outside [lo, hi]."""
    return (dq < lo) | (dq > hi)


@_jit
def velocity_scale(dq: np.ndarray, dq_max: np.ndarray) -> float:  # pragma: no cover - compiled
    """The largest factor ``s <= 1`` with ``|s dq_i| <= dq_max_i`` for every joint."""
    ratio = np.max(np.abs(dq) / dq_max)
    return 1.0 if ratio <= 1.0 else 1.0 / ratio


@_jit
def scale_to_limits(
    dq: np.ndarray, dq_max: np.ndarray, enabled: bool
) -> tuple[np.ndarray, float]:  # pragma: no cover - compiled
    """Joint velocity limits on ``dq`` (n,) [rad/s]: the whole command scaled by one
    factor, so its direction is kept: ``(dq, scale)``. Nothing is scaled unless
    ``enabled``. (The ``priority`` mode keeps the task first instead:
    ``rwoa.control.avoidance.nullspace``.)"""
    if not enabled:
        return dq, 1.0
    scale = velocity_scale(dq, dq_max)
    return dq * scale, scale


class Bounded(NamedTuple):
    """A joint velocity within the limits."""

    joint_velocity: np.ndarray  # (n,) [rad/s]
    saturated: np.ndarray  # (n,) bool: joints clipped at a position bound
    scale: float  # the velocity-limit factor applied [-]


def bounded(
    robot: RobotLimits, params: ControllerParams, q: np.ndarray, dq: np.ndarray, dt: float
) -> Bounded:
    """Clip ``dq`` (n,) [rad/s] to the position bounds of one period ``dt`` [s] at ``q``
    (n,) [rad] and scale it for the velocity limits (uniformly): the limits of a strategy
    that has no null-space part to re-solve (the peers)."""
    saturated = np.zeros(robot.dof, dtype=bool)
    if params.joint_position_limits:
        lo, hi = position_bounds(q, robot.q_lower, robot.q_upper, params.position_limit_buffer, dt)
        saturated = outside(dq, lo, hi)
        dq = np.clip(dq, lo, hi)
    dq, scale = scale_to_limits(dq, robot.dq_max, params.joint_velocity_limits)
    return Bounded(dq, saturated, scale)
