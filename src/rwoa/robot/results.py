"""The small named results of :mod:`rwoa.robot` (every vector in the world frame)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class Pose(NamedTuple):
    """A rigid pose in the world frame."""

    rotation: np.ndarray  # (3, 3) world <- frame
    position: np.ndarray  # (3,) [m]


class PairDistance(NamedTuple):
    """Signed distance between one robot collision shape and one obstacle."""

    distance: float  # [m], < 0 when penetrating (minus the penetration depth)
    point_on_robot: np.ndarray  # (3,) world [m]
    point_on_obstacle: np.ndarray  # (3,) world [m]
    normal: np.ndarray  # (3,) unit, from the obstacle to the robot
    link: str  # URDF link that carries the shape
    geometry: str  # collision shape name (Pinocchio name; merged ones joined by "+")
    obstacle_index: int  # index into the obstacle list


class CriticalPoint(NamedTuple):
    """Closest point of a robot portion to an obstacle (paper C_0, Eq 16-20; d_e, Eq 25)."""

    distance: float  # signed [m], < 0 when penetrating (|d_0| of Eq 20-24)
    point_on_robot: np.ndarray  # (3,) world [m], C_0
    point_on_obstacle: np.ndarray  # (3,) world [m]
    normal: np.ndarray  # (3,) unit, obstacle -> robot (n_0 of Eq 20)
    link: str  # URDF link of the robot point
    geometry: str  # collision shape name (Pinocchio name; merged ones joined by "+")
    obstacle_index: int  # index into the obstacle list
    jacobian: np.ndarray  # (3, n) linear velocity Jacobian of the robot point (J_0, Eq 16)


class KinematicState(NamedTuple):
    """Everything the controller needs at one configuration (one call per control step)."""

    ee_position: np.ndarray  # (3,) [m], EE point
    ee_rotation: np.ndarray  # (3, 3) world <- EE frame, C-contiguous
    ee_jacobian: np.ndarray  # (6, n), linear rows first, world-aligned at the EE point (J)
    body: CriticalPoint | None  # C_0 within the influence distance, else None
    ee: CriticalPoint | None  # EE portion's closest point within it (d_e), else None
    pairs: tuple[CriticalPoint, ...] | None  # every near pair, when asked for, else None


class PortionClearance(NamedTuple):
    """Minimum signed distances [m] of the robot's EE and body portions to obstacles, from
    the exact distances (``RobotModel.clearance``; inf without obstacles). Not to be
    confused with ``rwoa.sim.Clearance``, a simulator's per-obstacle measurement with
    witness points."""

    ee: float  # over the EE portion and all obstacles
    body: float  # over the body portion and all obstacles
    ee_per_obstacle: np.ndarray  # (N,) EE portion to each obstacle
    body_per_obstacle: np.ndarray  # (N,) body portion to each obstacle

    @property
    def minimum(self) -> float:
        """Minimum over both portions [m]."""
        return min(self.ee, self.body)


__all__ = ["CriticalPoint", "KinematicState", "PairDistance", "PortionClearance", "Pose"]
