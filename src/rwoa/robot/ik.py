"""Offline inverse kinematics: track a sequence of EE positions at a fixed orientation.

Used to plan nominal joint paths (the benchmark suite's scenario drawing), not in the
control loop: the controller's damped inverse is
:func:`rwoa.control.nullspace.damped_pinv`. This one keeps a *constant* damping,
``J^T (J J^T + damping^2 I)^-1`` solved with LAPACK, whereas ``damped_pinv`` damps only
near singularities (``lambda`` grows from 0 below a threshold on the smallest singular
value) and inverts with its own compiled loops; the two give different joint paths, and
the suite's drawn scenarios depend on this one to the last digit.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from rwoa.rotations import log_so3

if TYPE_CHECKING:
    from rwoa.robot.model import RobotModel


class TrackedPath(NamedTuple):
    """Joint positions along a tracked EE path (K samples, n joints)."""

    q: np.ndarray  # (K, n) [rad], q[0] is the start
    hit_limit: bool  # a step reached a joint position limit (and was clipped to it)


def track_positions(
    robot: RobotModel,
    q0: np.ndarray,
    positions: np.ndarray,
    rotation: np.ndarray,
    dt: float,
    damping: float = 0.02,
) -> TrackedPath:
    """Follow ``positions`` (K, 3) [m] with the EE rotation held at ``rotation`` (3, 3).

    One damped-least-squares step per sample, the step that lands on the next point:
    ``dq = J^T (J J^T + damping^2 I)^-1 [x_{k+1} - x_k; log(R R_k^T)] / dt`` with ``J``
    the (6, n) EE Jacobian (world-aligned), scaled down uniformly to the velocity limits
    ``robot.dq_max`` [rad/s], integrated over ``dt`` [s] and clipped to the joint
    position limits. ``damping`` is lambda [m] (constant).
    """
    lower = np.asarray(robot.q_lower, dtype=float)
    upper = np.asarray(robot.q_upper, dtype=float)
    dq_max = np.asarray(robot.dq_max, dtype=float)
    steps = len(positions) - 1
    q = np.array(q0, dtype=float)
    qs = np.empty((steps + 1, q.size))  # (K, n)
    qs[0] = q
    hit_limit = False
    identity = damping**2 * np.eye(6)
    for k in range(steps):
        state = robot.evaluate(q, (), 0.0)
        jacobian = state.ee_jacobian  # (6, n)
        twist = (
            np.concatenate(
                [
                    positions[k + 1] - state.ee_position,
                    log_so3(rotation @ state.ee_rotation.T),
                ]
            )
            / dt
        )  # (6,)
        dq = jacobian.T @ np.linalg.solve(jacobian @ jacobian.T + identity, twist)  # (n,)
        dq *= min(1.0, float(np.min(dq_max / np.maximum(np.abs(dq), 1e-12))))
        q = q + dq * dt
        if np.any(q <= lower) or np.any(q >= upper):
            hit_limit = True
            q = np.clip(q, lower, upper)
        qs[k + 1] = q
    return TrackedPath(qs, hit_limit)


__all__ = ["TrackedPath", "track_positions"]
