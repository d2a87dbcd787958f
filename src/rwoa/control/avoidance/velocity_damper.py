"""NEO's velocity-damper QP (Haviland & Corke, RA-L 2021) as an avoidance strategy (``neo``).

A QP over ``(q_dot, delta)`` minimizing ``lambda_q |q_dot|^2 + lambda_d |delta|^2``
subject to ``J q_dot + delta = x_dot``, one velocity damper per near link-obstacle pair
``d_dot >= -xi (d - d_s)/(d_i - d_s)`` (``d_dot`` relative to the obstacle's own
motion), and joint velocity and position bounds. Solved with qpsolvers (daqp). NEO's
manipulability term in the cost is left out (it does not affect avoidance). The
controller tracks the original (unmodulated) DS with it. numpy: not the paper's hot path.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from rwoa.control.avoidance.potential_field import require_positive
from rwoa.control.limits import bounded, position_bounds
from rwoa.control.params import ControllerParams
from rwoa.control.strategy import Command, DistanceNeeds
from rwoa.errors import InvalidInput
from rwoa.obstacles import Obstacle

if TYPE_CHECKING:
    from rwoa.robot.model import KinematicState, RobotModel


@dataclass(frozen=True)
class VelocityDamperParams:
    """NEO-style velocity dampers."""

    influence_distance: float = 0.25
    """d_i [m]: pairs within it get a damper constraint."""
    stop_distance: float = 0.03
    """d_s [m]: the damper allows no approach below it."""
    damper_gain: float = 1.0
    """xi [m/s]: approach speed allowed at d_i."""
    joint_weight: float = 0.01
    """lambda_q: cost weight of |q_dot|^2."""
    slack_weight: float = 100.0
    """lambda_d: cost weight of the task slack |delta|^2."""
    solver: str = "daqp"
    """qpsolvers solver name (daqp or quadprog)."""

    def __post_init__(self) -> None:
        if not 0 <= self.stop_distance < self.influence_distance:
            raise InvalidInput("stop_distance", self.stop_distance, "0 <= d_s < d_i")
        require_positive(self, ("damper_gain", "joint_weight", "slack_weight"))


class VelocityDamper:
    """NEO-style QP with a velocity damper per near link-obstacle pair."""

    def __init__(self, damper: VelocityDamperParams | None = None):
        import qpsolvers  # deferred: only this strategy needs it

        self._solve_qp = qpsolvers.solve_qp
        self.damper = damper if damper is not None else VelocityDamperParams()
        if not isinstance(self.damper, VelocityDamperParams):
            raise InvalidInput("damper", damper, "a VelocityDamperParams or None")
        if self.damper.solver not in qpsolvers.available_solvers:
            raise InvalidInput(
                "solver", self.damper.solver, f"one of {qpsolvers.available_solvers}"
            )
        self.infeasible_steps = 0
        """Steps whose dampers were infeasible (solved again without them)."""

    def distances(self, params: ControllerParams) -> DistanceNeeds:
        """Every pair within d_i."""
        return DistanceNeeds(self.damper.influence_distance, pairs=True)

    def command(
        self,
        robot: RobotModel,
        params: ControllerParams,
        state: KinematicState,
        q: np.ndarray,
        dt: float,
        obstacles: Sequence[Obstacle],
        rows: np.ndarray,
        x_dot: np.ndarray,
    ) -> Command:
        """The QP's joint velocity, within the joint limits; reports the closest pair
        as ``body``."""
        damper = self.damper
        n = robot.dof
        cost = np.diag(np.r_[np.full(n, damper.joint_weight), np.full(6, damper.slack_weight)])
        linear = np.zeros(n + 6)
        constraint_rows, constraint_limits = [], []
        closest = None
        for pair in state.pairs or ():
            if pair.distance >= damper.influence_distance:
                continue
            obstacle_velocity = obstacles[pair.obstacle_index].point_velocity(
                pair.point_on_obstacle
            )
            # d_dot = n^T (J_p q_dot - v_obs) >= -xi (d - d_s)/(d_i - d_s)
            allowed = (
                damper.damper_gain
                * (pair.distance - damper.stop_distance)
                / (damper.influence_distance - damper.stop_distance)
            )
            constraint_rows.append(np.r_[-(pair.normal @ pair.jacobian), np.zeros(6)])
            constraint_limits.append(allowed - float(pair.normal @ obstacle_velocity))
            if closest is None or pair.distance < closest.distance:
                closest = pair
        lo, hi = position_bounds(q, robot.q_lower, robot.q_upper, params.position_limit_buffer, dt)
        lower = np.r_[np.maximum(lo, -robot.dq_max), np.full(6, -1e3)]
        upper = np.r_[np.minimum(hi, robot.dq_max), np.full(6, 1e3)]
        equality = np.hstack((state.ee_jacobian, np.eye(6)))
        inequality = np.array(constraint_rows) if constraint_rows else None
        bound = np.array(constraint_limits) if constraint_rows else None
        solution = self._solve_qp(
            cost, linear, inequality, bound, equality, x_dot, lower, upper, solver=damper.solver
        )
        if solution is None:  # infeasible dampers (e.g. already inside d_s): no damper
            self.infeasible_steps += 1
            solution = self._solve_qp(
                cost, linear, None, None, equality, x_dot, lower, upper, solver=damper.solver
            )
        dq = np.zeros(n) if solution is None else solution[:n]
        limited = bounded(robot, params, q, dq, dt)
        return Command(
            limited.joint_velocity, limited.saturated, limited.scale, closest, 0.0, 0.0, 0.0, 0.0
        )
