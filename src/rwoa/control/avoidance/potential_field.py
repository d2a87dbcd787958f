"""Khatib's artificial potential field (IJRR 1986) as an avoidance strategy (``apf``).

FIRAS repulsion ``F = eta (1/d - 1/d_0) / d^2 n`` at every robot point within ``d_0`` of
an obstacle, mapped to joint velocities by the point Jacobian's transpose and added to
the task solution ``J^# x_dot``; then the joint limits (:func:`rwoa.control.limits.bounded`).
The controller tracks the original (unmodulated) DS with it. numpy: not the paper's hot
path.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from rwoa.control.limits import bounded
from rwoa.control.nullspace import damped_pinv
from rwoa.control.params import ControllerParams
from rwoa.control.strategy import Command, DistanceNeeds
from rwoa.errors import InvalidInput
from rwoa.obstacles import Obstacle

if TYPE_CHECKING:
    from rwoa.robot.model import KinematicState, RobotModel


def require_positive(params: object, names: Sequence[str]) -> None:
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
        require_positive(self, ("influence_distance", "gain", "max_repulsion", "min_distance"))


class PotentialField:
    """Task solution plus Khatib's repulsion at every near link-obstacle pair."""

    def __init__(self, field: PotentialFieldParams | None = None):
        self.field = field if field is not None else PotentialFieldParams()
        if not isinstance(self.field, PotentialFieldParams):
            raise InvalidInput("field", field, "a PotentialFieldParams or None")

    def distances(self, params: ControllerParams) -> DistanceNeeds:
        """Every pair within d_0."""
        return DistanceNeeds(self.field.influence_distance, pairs=True)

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
        """``J^# x_dot + sum_pairs J_p^T F_p``, within the joint limits; reports the
        closest pair as ``body``."""
        f = self.field
        inverse = damped_pinv(state.ee_jacobian, params.damping, params.singular_threshold)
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
        limited = bounded(robot, params, q, dq, dt)
        return Command(
            limited.joint_velocity, limited.saturated, limited.scale, closest,
            0.0, 0.0, 0.0, inverse.damping,
        )  # fmt: skip
