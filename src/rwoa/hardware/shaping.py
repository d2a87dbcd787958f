"""The command between controller steps: a jerk-limited joint-velocity servo at 1 kHz.

The controller gives a joint-velocity target every ``k``-th robot cycle; the robot wants a
command every cycle whose velocity, acceleration and jerk stay within its limits
(libfranka rejects a motion whose commanded signals jump: ``joint_motion_generator_
velocity_discontinuity``, ``..._acceleration_discontinuity``). :class:`CommandShaper`
turns the held target into such a command. Per joint and cycle (period ``h``):

1. the target is clipped into ``[-v_max, v_max]`` (stated, not silent: the controllers
   already stay inside their own limits, and the shaper's ``v_max`` is the robot's);
2. the acceleration wanted is the largest that can still be braked to zero, within the
   jerk limit, before the velocity reaches the target:
   ``a_want = sign(e) min(a_max, sqrt(2 j_max |e|))`` with ``e = target - v``, and
   ``e / h`` when that is smaller (the last step lands on the target);
3. the acceleration moves toward ``a_want`` by at most ``j_max h``;
4. the velocity integrates it: ``v += a h``.

So the commanded velocity is continuous, its acceleration is within ``a_max`` and its jerk
within ``j_max`` by construction (steps 2-3); it follows a held target with a lag of a few
cycles (``tests/test_hardware_shaping.py`` checks the limits over random target sequences
and the settling). Every limit is the datasheet's times ``limit_fraction`` (0.9 by
default), libfranka's own margin for its rate limiter.

A stop (:meth:`CommandShaper.stopped`) is the target 0: within the limits the arm comes to
rest in at most ``max(v / a_max) + a_max / j_max`` plus a few cycles.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from rwoa._numba import jit
from rwoa._validate import finite_array
from rwoa.errors import InvalidInput


def _servo(
    target: np.ndarray,
    velocity: np.ndarray,
    acceleration: np.ndarray,
    v_max: np.ndarray,
    a_max: np.ndarray,
    j_max: np.ndarray,
    h: float,
) -> None:
    """One cycle of the servo (module notes), in place on ``velocity`` and
    ``acceleration`` (each (n,))."""
    for i in range(velocity.shape[0]):
        goal = min(max(target[i], -v_max[i]), v_max[i])
        error = goal - velocity[i]
        brake = min(a_max[i], math.sqrt(2.0 * j_max[i] * abs(error)))
        wanted = min(brake, abs(error) / h)
        wanted = wanted if error >= 0.0 else -wanted
        jerk_step = j_max[i] * h
        change = min(max(wanted - acceleration[i], -jerk_step), jerk_step)
        acceleration[i] = min(max(acceleration[i] + change, -a_max[i]), a_max[i])
        velocity[i] += acceleration[i] * h


_servo_compiled = jit(_servo)


class CommandShaper:
    """A jerk-limited velocity servo per joint (module notes).

    Args:
        dq_max: Velocity limits [rad/s] (n,).
        ddq_max: Acceleration limits [rad/s^2] (n,).
        dddq_max: Jerk limits [rad/s^3] (n,).
        period_s: The robot's cycle [s] (libfranka: 0.001).
        limit_fraction: The fraction of each limit used, in (0, 1].
    """

    def __init__(
        self,
        dq_max: Sequence[float] | np.ndarray,
        ddq_max: Sequence[float] | np.ndarray,
        dddq_max: Sequence[float] | np.ndarray,
        period_s: float = 0.001,
        limit_fraction: float = 0.9,
    ) -> None:
        v = finite_array("dq_max", dq_max)
        n = v.shape[0] if v.ndim == 1 else 0
        if n == 0 or np.any(v <= 0):
            raise InvalidInput("dq_max", dq_max, "velocity limits > 0 [rad/s], one per joint")
        a = finite_array("ddq_max", ddq_max, (n,))
        j = finite_array("dddq_max", dddq_max, (n,))
        if np.any(a <= 0) or np.any(j <= 0):
            raise InvalidInput("limits", (ddq_max, dddq_max), "acceleration and jerk limits > 0")
        if not (isinstance(period_s, int | float) and 0 < period_s <= 0.1):
            raise InvalidInput("period_s", period_s, "a cycle in (0, 0.1] s")
        if not (isinstance(limit_fraction, int | float) and 0 < limit_fraction <= 1):
            raise InvalidInput("limit_fraction", limit_fraction, "a fraction in (0, 1]")
        self.dq_max = v * limit_fraction
        self.ddq_max = a * limit_fraction
        self.dddq_max = j * limit_fraction
        self.period_s = float(period_s)
        self.velocity = np.zeros(n)  # the last command [rad/s]
        self.acceleration = np.zeros(n)  # its acceleration [rad/s^2]

    @property
    def dof(self) -> int:
        return self.velocity.shape[0]

    def reset(self, velocity: np.ndarray | None = None) -> None:
        """Start from ``velocity`` (the robot's, default rest) with zero acceleration."""
        self.velocity[:] = 0.0 if velocity is None else finite_array("velocity", velocity)
        self.acceleration[:] = 0.0

    def step(self, target: np.ndarray) -> np.ndarray:
        """The next command (n,) toward ``target`` (n,) [rad/s], a finite float64 array
        (the loop's own; not checked here, the hot path). Returns the shaper's own array:
        copy it to keep it."""
        _servo_compiled(
            target,
            self.velocity,
            self.acceleration,
            self.dq_max,
            self.ddq_max,
            self.dddq_max,
            self.period_s,
        )
        return self.velocity

    def stopped(self, tolerance: float = 1e-4) -> bool:
        """Whether the command is at rest: every velocity below ``tolerance`` [rad/s] and
        every acceleration below ``tolerance / period`` (the next cycle stays at rest)."""
        return bool(
            np.all(np.abs(self.velocity) < tolerance)
            and np.all(np.abs(self.acceleration) * self.period_s < tolerance)
        )

    def braking_time_s(self, from_full_speed: bool = False) -> float:
        """An upper bound [s] on the time to rest from the current command (or, with
        ``from_full_speed``, from any command within the limits)."""
        ramp = float(np.max(self.ddq_max / self.dddq_max))
        speed = self.dq_max if from_full_speed else np.abs(self.velocity)
        return float(np.max(speed / self.ddq_max)) + 2.0 * ramp + 0.01


__all__ = ["CommandShaper"]
