"""Peer whole-body avoidance methods behind the same controller interface.

Both track the original (unmodulated) DS with the same reference, feedback and
orientation law as the paper's controller, and differ in how they keep the arm away
from obstacles:

* :class:`PotentialFieldController`: Khatib's artificial potential field (IJRR 1986),
  FIRAS repulsion ``F = eta (1/d - 1/d_0) / d^2 n`` at every robot point within ``d_0``
  of an obstacle, mapped to joint velocities by the point Jacobian's transpose and
  added to the task solution.
* :class:`VelocityDamperQPController`: the NEO formulation (Haviland & Corke, RA-L
  2021): a QP over ``(q_dot, delta)`` minimizing ``lambda_q |q_dot|^2 + lambda_d |delta|^2``
  subject to ``J q_dot + delta = x_dot``, one velocity damper per near link-obstacle pair
  ``d_dot >= -xi (d - d_s)/(d_i - d_s)`` (``d_dot`` relative to the obstacle's own
  motion), and joint velocity and position bounds. Solved with qpsolvers (daqp).
  NEO's manipulability term in the cost is left out (it does not affect avoidance).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rwoa.control.controller import WholeBodyController
from rwoa.control.limits import position_bounds
from rwoa.control.nullspace import damped_pinv
from rwoa.control.params import ControllerParams
from rwoa.errors import InvalidInput


def _require_positive(params, names) -> None:
    """Raise InvalidInput for the first field in ``names`` that is not a finite number > 0."""
    for name in names:
        value = getattr(params, name)
        if not (isinstance(value, int | float) and np.isfinite(value) and value > 0):
            raise InvalidInput(name, value, "a finite number > 0")


@dataclass(frozen=True)
class PotentialFieldParams:
    """Khatib's FIRAS repulsion."""

    influence_distance: float = 0.20
    """d_0 [m]: points farther than this feel no repulsion."""
    gain: float = 0.002
    """eta [m^3/s]: repulsive gain; |F| = eta (1/d - 1/d_0)/d^2 [m/s]."""
    max_repulsion: float = 1.5
    """Cap on |F| per point [m/s] (the field is unbounded at contact)."""
    min_distance: float = 0.005
    """Distances below this [m] (incl. penetration) are taken as this."""

    def __post_init__(self) -> None:
        _require_positive(self, ("influence_distance", "gain", "max_repulsion", "min_distance"))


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
        _require_positive(self, ("damper_gain", "joint_weight", "slack_weight"))


class PotentialFieldController(WholeBodyController):
    """Task tracking plus Khatib's repulsive potential field at every near point."""

    def __init__(self, robot, ds, params=None, field=None, *, target_orientation=None):
        super().__init__(
            robot,
            ds,
            params,
            modulate=False,
            avoid_body=False,
            safety=False,
            target_orientation=target_orientation,
            name="apf",
        )
        self.field = field if field is not None else PotentialFieldParams()
        self._distance_range = self.field.influence_distance
        self._uses_distances = True
        self._wants_pairs = True

    def _command(self, q, state, x_dot, obstacles, dt):
        p, f = self.params, self.field
        inverse = damped_pinv(state.ee_jacobian, p.damping, p.singular_threshold)
        dq = inverse.pinv @ x_dot
        closest = None
        for pair in state.pairs or ():
            d = max(pair.distance, f.min_distance)
            if d >= f.influence_distance:
                continue
            magnitude = min(f.gain * (1.0 / d - 1.0 / f.influence_distance) / d**2, f.max_repulsion)
            dq = dq + pair.jacobian.T @ (magnitude * pair.normal)
            if closest is None or pair.distance < closest.distance:
                closest = pair
        return _bounded(self, q, dq, dt) + ((closest, 0.0, 0.0, 0.0, inverse.damping),)


class VelocityDamperQPController(WholeBodyController):
    """NEO-style QP with a velocity damper per near link-obstacle pair."""

    def __init__(self, robot, ds, params=None, damper=None, *, target_orientation=None):
        super().__init__(
            robot,
            ds,
            params,
            modulate=False,
            avoid_body=False,
            safety=False,
            target_orientation=target_orientation,
            name="neo",
        )
        import qpsolvers  # deferred: only this peer needs it

        self._solve_qp = qpsolvers.solve_qp
        self.damper = damper if damper is not None else VelocityDamperParams()
        if self.damper.solver not in qpsolvers.available_solvers:
            raise InvalidInput(
                "solver", self.damper.solver, f"one of {qpsolvers.available_solvers}"
            )
        self._distance_range = self.damper.influence_distance
        self._uses_distances = True
        self._wants_pairs = True
        n = robot.dof
        self._cost = np.diag(
            np.r_[np.full(n, self.damper.joint_weight), np.full(6, self.damper.slack_weight)]
        )
        self._linear = np.zeros(n + 6)
        self.infeasible_steps = 0

    def _command(self, q, state, x_dot, obstacles, dt):
        robot, damper = self.robot, self.damper
        n = robot.dof
        rows, limits = [], []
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
            rows.append(np.r_[-(pair.normal @ pair.jacobian), np.zeros(6)])
            limits.append(allowed - float(pair.normal @ obstacle_velocity))
            if closest is None or pair.distance < closest.distance:
                closest = pair
        lo, hi = position_bounds(
            q, robot.q_lower, robot.q_upper, self.params.position_limit_buffer, dt
        )
        lower = np.r_[np.maximum(lo, -robot.dq_max), np.full(6, -1e3)]
        upper = np.r_[np.minimum(hi, robot.dq_max), np.full(6, 1e3)]
        equality = np.hstack((state.ee_jacobian, np.eye(6)))
        solution = self._solve_qp(
            self._cost,
            self._linear,
            np.array(rows) if rows else None,
            np.array(limits) if rows else None,
            equality,
            x_dot,
            lower,
            upper,
            solver=damper.solver,
        )
        if solution is None:  # infeasible dampers (e.g. already inside d_s): no damper
            self.infeasible_steps += 1
            solution = self._solve_qp(
                self._cost,
                self._linear,
                None,
                None,
                equality,
                x_dot,
                lower,
                upper,
                solver=damper.solver,
            )
        dq = np.zeros(n) if solution is None else solution[:n]
        return _bounded(self, q, dq, dt) + ((closest, 0.0, 0.0, 0.0, 0.0),)


def _bounded(controller: WholeBodyController, q, dq, dt):
    """Clip to the position bounds and scale for the velocity limits (dq, saturated, scale)."""
    robot, p = controller.robot, controller.params
    saturated = np.zeros(robot.dof, dtype=bool)
    if p.joint_position_limits:
        lo, hi = position_bounds(q, robot.q_lower, robot.q_upper, p.position_limit_buffer, dt)
        saturated = (dq < lo) | (dq > hi)
        dq = np.clip(dq, lo, hi)
    dq, scale = controller._scale(dq)
    return dq, saturated, scale


PEERS = {"apf": PotentialFieldController, "neo": VelocityDamperQPController}


def make_peer(name: str, robot, ds, params: ControllerParams | None = None, **kwargs):
    """A peer controller by name: ``"apf"`` or ``"neo"``."""
    if name not in PEERS:
        raise InvalidInput("name", name, f"one of {sorted(PEERS)}")
    return PEERS[name](robot, ds, params, **kwargs)
