"""Where the obstacles will be: constant-velocity extrapolation of obstacle rows, and
every near (shape, obstacle) pair as arrays, for :mod:`rwoa.control.avoidance.predictive`.

The pairs come from the compiled pair kernel (:func:`rwoa.robot._compiled.evaluate_pairs`)
as one array, without building a ``CriticalPoint`` per pair: at N = 10 and 1 m of reach
the tuples alone cost more than the QP. Robots without the compiled path get the same
arrays from ``RobotModel.evaluate(pairs=True)``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from rwoa._layout import ANGULAR_VELOCITY, CENTER, LINEAR_VELOCITY, ROTATION
from rwoa.obstacles import Obstacle

if TYPE_CHECKING:
    from rwoa.robot.model import RobotModel


class Pairs(NamedTuple):
    """Near (shape, obstacle) pairs, one row each (P pairs, n joints)."""

    distance: np.ndarray  # (P,) signed [m]
    normal: np.ndarray  # (P, 3) unit, obstacle -> robot
    robot_point: np.ndarray  # (P, 3) world [m]
    obstacle_point: np.ndarray  # (P, 3) world [m]
    shape: np.ndarray  # (P,) int: index into robot.collision_shapes
    obstacle: np.ndarray  # (P,) int: index into the obstacles
    jacobian: np.ndarray  # (P, 3, n): linear Jacobian of the robot point


def _no_pairs(n: int) -> Pairs:
    empty = np.zeros((0, 3))
    index = np.zeros(0, dtype=np.int64)
    return Pairs(np.zeros(0), empty, empty, empty, index, index, np.zeros((0, 3, n)))


class _Moved:
    """An obstacle's shape at an extrapolated pose: what the compiled evaluation reads
    from an obstacle besides its row (its shape; and its pose, only for the exact
    fallback of a deep contact)."""

    __slots__ = ("_row", "axes", "powers", "shape_key")

    def __init__(self, obstacle: Obstacle, row: np.ndarray):
        self.shape_key = obstacle.shape_key
        self.axes = obstacle.axes
        self.powers = obstacle.powers
        self._row = row

    @property
    def center(self) -> np.ndarray:
        """(3,) [m]."""
        return np.ascontiguousarray(self._row[CENTER : CENTER + 3])

    @property
    def rotation(self) -> np.ndarray:
        """(3, 3) world <- obstacle."""
        return np.ascontiguousarray(self._row[ROTATION : ROTATION + 9].reshape(3, 3))


def extrapolated_rows(rows: np.ndarray, tau: float | np.ndarray) -> np.ndarray:
    """``rows`` (N, ROW_SIZE) moved ``tau`` [s] (a number, or one per obstacle (N,))
    ahead at constant linear and angular velocity: ``c + v tau`` and
    ``exp([w tau]x) R`` (Rodrigues)."""
    moved = rows.copy()
    tau = np.broadcast_to(np.asarray(tau, dtype=float), (rows.shape[0],))[:, None]
    moved[:, CENTER : CENTER + 3] += tau * rows[:, LINEAR_VELOCITY : LINEAR_VELOCITY + 3]
    omega = rows[:, ANGULAR_VELOCITY : ANGULAR_VELOCITY + 3] * tau
    angle = np.sqrt(np.einsum("ij,ij->i", omega, omega))
    for k in np.flatnonzero(angle > 1e-12):
        axis = omega[k] / angle[k]
        skew = np.array(
            [[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]]
        )
        turn = np.eye(3) + np.sin(angle[k]) * skew + (1.0 - np.cos(angle[k])) * (skew @ skew)
        rotation = rows[k, ROTATION : ROTATION + 9].reshape(3, 3)
        moved[k, ROTATION : ROTATION + 9] = (turn @ rotation).ravel()
    return moved


def near_pairs(
    robot: RobotModel,
    q: np.ndarray,
    obstacles: Sequence[Obstacle],
    rows: np.ndarray,
    influence: float,
    moved: bool = False,
) -> Pairs:
    """Every (shape, obstacle) pair within ``influence`` [m] at joints ``q`` (n,), for
    the obstacles of ``rows`` (N, ROW_SIZE), in the order of ``obstacles`` (their
    shapes). ``moved``: the rows are extrapolated (:func:`extrapolated_rows`), so the
    obstacles' poses are read from them."""
    n = robot.dof
    if rows.shape[0] == 0:
        return _no_pairs(n)
    compiled = robot._compiled  # the package's own compiled evaluator
    if compiled is None:
        return _pairs_from_states(robot, q, obstacles, rows, influence, moved)
    from rwoa.robot import _compiled
    from rwoa.robot import _kernel_layout as L

    shapes = [_Moved(o, row) for o, row in zip(obstacles, rows, strict=True)] if moved else obstacles
    out, near = compiled._answered(_compiled.evaluate_pairs, q, shapes, influence, rows)
    if out.item(L.OUT_STATUS, 0) != L.FOUND or near.shape[0] == 0:
        return _no_pairs(n)
    scalars = 3 * L.SCALARS
    return Pairs(
        near[:, scalars + L.DISTANCE],
        near[:, 3 * L.NORMAL : 3 * L.NORMAL + 3],
        near[:, 3 * L.ROBOT_POINT : 3 * L.ROBOT_POINT + 3],
        near[:, 3 * L.OBSTACLE_POINT : 3 * L.OBSTACLE_POINT + 3],
        near[:, scalars + L.SHAPE].astype(np.int64),
        near[:, scalars + L.OBSTACLE].astype(np.int64),
        near[:, L.PAIR_COLUMNS :].reshape(-1, 3, n),
    )


def _pairs_from_states(
    robot: RobotModel,
    q: np.ndarray,
    obstacles: Sequence[Obstacle],
    rows: np.ndarray,
    influence: float,
    moved: bool,
) -> Pairs:
    """:func:`near_pairs` through ``robot.evaluate`` (robots without compiled kernels)."""
    if moved:
        obstacles = [
            o.with_pose(
                row[CENTER : CENTER + 3],
                row[ROTATION : ROTATION + 9].reshape(3, 3),
                row[LINEAR_VELOCITY : LINEAR_VELOCITY + 3],
                row[ANGULAR_VELOCITY : ANGULAR_VELOCITY + 3],
            )
            for o, row in zip(obstacles, rows, strict=True)
        ]
    state = robot.evaluate(q, obstacles, influence, pairs=True)
    found = state.pairs or ()
    if not found:
        return _no_pairs(robot.dof)
    index = {name: i for i, name in enumerate(robot.collision_shapes)}
    return Pairs(
        np.array([p.distance for p in found]),
        np.array([p.normal for p in found]),
        np.array([p.point_on_robot for p in found]),
        np.array([p.point_on_obstacle for p in found]),
        np.array([index.get(p.geometry, -1) for p in found], dtype=np.int64),
        np.array([p.obstacle_index for p in found], dtype=np.int64),
        np.array([p.jacobian for p in found]),
    )


def obstacle_point_velocity(rows: np.ndarray, pairs: Pairs) -> np.ndarray:
    """(P, 3) [m/s]: the velocity of each pair's obstacle point, ``v + w x (p - c)``."""
    k = pairs.obstacle
    linear = rows[k, LINEAR_VELOCITY : LINEAR_VELOCITY + 3]
    angular = rows[k, ANGULAR_VELOCITY : ANGULAR_VELOCITY + 3]
    return linear + np.cross(angular, pairs.obstacle_point - rows[k, CENTER : CENTER + 3])


def fastest_obstacle(rows: np.ndarray) -> float:
    """An upper bound [m/s] of any obstacle surface point's speed: ``|v| + |w| a_max``."""
    from rwoa._layout import TRUE_AXES

    if rows.shape[0] == 0:
        return 0.0
    linear = np.linalg.norm(rows[:, LINEAR_VELOCITY : LINEAR_VELOCITY + 3], axis=1)
    angular = np.linalg.norm(rows[:, ANGULAR_VELOCITY : ANGULAR_VELOCITY + 3], axis=1)
    reach = np.max(rows[:, TRUE_AXES : TRUE_AXES + 3], axis=1)
    return float(np.max(linear + angular * reach))
