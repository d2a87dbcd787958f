"""Joint limits the paper leaves out: velocity scaling and position-limit saturation.

* Velocity limits: the whole command is scaled by one factor ``s <= 1`` so that every
  ``|dq_i| <= dq_max_i``. Scaling keeps the direction of the EE motion.
* Position limits: a joint may not move further than ``(limit - buffer - q_i)`` in one
  control period. A joint whose command would cross it is saturated at that bound and
  the task is solved again with the remaining joints (saturation in the null space,
  after Flacco, De Luca & Khatib 2012). A joint already beyond its buffered limit may
  only move back inside. Both are documented clamps, reported in the step diagnostics.
"""

from __future__ import annotations

import numpy as np

from rwoa._numba import jit as _jit


@_jit
def position_bounds(q, q_lower, q_upper, buffer, dt):  # pragma: no cover - compiled
    """Joint-velocity bounds (lo, hi) [rad/s] that keep ``q + dq dt`` inside the limits."""
    lo = np.minimum((q_lower + buffer - q) / dt, 0.0)
    hi = np.maximum((q_upper - buffer - q) / dt, 0.0)
    return lo, hi


@_jit
def outside(dq, lo, hi):  # pragma: no cover - compiled
    """Mask of joints whose velocity is outside [lo, hi]."""
    return (dq < lo) | (dq > hi)


@_jit
def velocity_scale(dq, dq_max):  # pragma: no cover - compiled
    """The largest factor ``s <= 1`` with ``|s dq_i| <= dq_max_i`` for every joint."""
    ratio = np.max(np.abs(dq) / dq_max)
    return 1.0 if ratio <= 1.0 else 1.0 / ratio
