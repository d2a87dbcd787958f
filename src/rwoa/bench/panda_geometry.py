"""Franka Panda facts the benchmark suite's scenario drawing relies on.

Everything here is specific to the Panda's links and frames (``panda_link*``): the body
points obstacles are aimed at, capsules enclosing the base (links 0-1, which cannot
dodge), and a polyline through the arm that bounds all its collision geometry. The
scenario drawing (:mod:`rwoa.bench.generate`) uses them for cheap, conservative checks
before exact clearances.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from rwoa.robot.model import RobotModel

BODY_POINTS: dict[str, tuple[str, tuple[float, float, float]]] = {
    "elbow": ("panda_link4", (0.0, 0.0, 0.0)),  # the elbow joint
    "forearm": ("panda_link5", (0.0, 0.0, -0.26)),  # centre of the link 5 capsule
}
"""Body points obstacles are aimed at: name -> (Panda link frame, point in it [m]). (The
upper arm is too close to the base: almost every line through it hits the base.)"""

BASE_CAPSULES = (  # (start, end, radius) [m]: capsules that contain links 0 and 1
    (np.array([0.0, 0.0, 0.0]), np.array([0.0, 0.0, 0.333]), 0.1),  # link 1 (axisymmetric)
    (np.array([-0.09, 0.0, 0.06]), np.array([-0.06, 0.0, 0.06]), 0.1),  # link 0
)
"""Capsules ``(start (3,), end (3,), radius)`` [m] in the base frame that contain the
Panda's links 0 and 1 whatever the joint positions (checked in tests)."""

CHAIN_FRAMES = tuple(f"panda_link{i}" for i in (0, 2, 3, 4, 5, 6, 7)) + ("panda_hand",)
"""Frames whose origins, with the EE point, make the polyline of :func:`robot_chain`."""

CHAIN_RADIUS = 0.22
"""[m]: all collision geometry lies within this of the polyline (> 0.172 m, the largest
excess found over 3000 random draws)."""


def body_point(robot: RobotModel, q: np.ndarray, name: str) -> np.ndarray:
    """World position [m] (3,) of the body point ``name`` (see :data:`BODY_POINTS`)."""
    frame, offset = BODY_POINTS[name]
    pose = robot.frame_pose(q, frame)
    return pose.position + pose.rotation @ np.asarray(offset)


def segment_distance(points: np.ndarray, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """Distances [m] (...,) from points (..., 3) to the segment ``start``-``end``."""
    axis = end - start
    s = np.clip(((points - start) @ axis) / max(float(axis @ axis), 1e-18), 0.0, 1.0)
    return np.linalg.norm(points - (start + s[..., None] * axis), axis=-1)


def base_gap(centers: np.ndarray, rotation: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """Lower bounds (S,) [m] of the distance between the base (links 0-1) and an ellipsoid
    (rotation (3, 3), semi-axes (3,)) at ``centers`` (S, 3): per base capsule, the center
    distance minus the ellipsoid's support function toward it, ``|diag(axes) R^T n|``
    (no point of the ellipsoid is farther than that along ``n``)."""
    gaps = []
    for start, end, radius in BASE_CAPSULES:
        axis = end - start
        s = np.clip(((centers - start) @ axis) / (axis @ axis), 0.0, 1.0)
        offset = centers - (start + s[:, None] * axis)  # (S, 3) base -> center
        distance = np.linalg.norm(offset, axis=-1)
        direction = offset / np.maximum(distance, 1e-12)[:, None]
        support = np.linalg.norm((direction @ rotation) * axes, axis=-1)
        gaps.append(distance - support - radius)
    return np.min(gaps, axis=0)


def robot_chain(robot: RobotModel, q: np.ndarray) -> np.ndarray:
    """(K, 3) [m] points whose polyline is within :data:`CHAIN_RADIUS` of all the Panda's
    collision geometry at ``q``."""
    points = [robot.frame_pose(q, frame).position for frame in CHAIN_FRAMES]
    return np.array([*points, robot.ee_position(q)])


def chain_distance(points: np.ndarray, chain: np.ndarray) -> np.ndarray:
    """Distances [m] (S,) from points (S, 3) to the polyline ``chain`` (K, 3)."""
    distances = [segment_distance(points, a, b) for a, b in zip(chain[:-1], chain[1:], strict=True)]
    return np.min(distances, axis=0)


__all__ = [
    "BASE_CAPSULES",
    "BODY_POINTS",
    "CHAIN_FRAMES",
    "CHAIN_RADIUS",
    "base_gap",
    "body_point",
    "chain_distance",
    "robot_chain",
    "segment_distance",
]
