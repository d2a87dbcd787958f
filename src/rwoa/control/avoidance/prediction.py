"""Every near (shape, obstacle) pair as arrays, for the obstacles as they are or as
extrapolated (:func:`rwoa.control.avoidance._predictive_kernels.stacked_rows`), for
:mod:`rwoa.control.avoidance.predictive`.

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
    fallback of a deep contact), the pose read from row ``index`` of ``stack.rows``."""

    __slots__ = ("axes", "index", "powers", "shape_key", "stack")

    def __init__(self, obstacle: Obstacle, stack: MovedStack, index: int):
        self.shape_key = obstacle.shape_key
        self.axes = obstacle.axes
        self.powers = obstacle.powers
        self.stack = stack
        self.index = index

    @property
    def center(self) -> np.ndarray:
        """(3,) [m]."""
        return np.ascontiguousarray(self.stack.rows[self.index, CENTER : CENTER + 3])

    @property
    def rotation(self) -> np.ndarray:
        """(3, 3) world <- obstacle."""
        row = self.stack.rows[self.index]
        return np.ascontiguousarray(row[ROTATION : ROTATION + 9].reshape(3, 3))


class MovedStack:
    """Extrapolated obstacles: ``copies`` copies of the obstacles, their rows stacked
    copy-major. The shapes are made once per set of obstacle shapes (snapshots are new
    objects every step; their shapes rarely change)."""

    def __init__(self) -> None:
        self.rows = np.zeros((0, 0))
        self._shapes: dict[tuple, list[_Moved]] = {}

    def shapes(self, obstacles: Sequence[Obstacle], copies: int, rows: np.ndarray) -> list:
        """The ``copies * N`` moved shapes of ``obstacles``, their poses from ``rows``."""
        self.rows = rows
        key = (copies, *[o.shape_key for o in obstacles])
        shapes = self._shapes.get(key)
        if shapes is None:
            if len(self._shapes) > 64:
                self._shapes.clear()
            stacked = list(obstacles) * copies
            shapes = [_Moved(o, self, i) for i, o in enumerate(stacked)]
            self._shapes[key] = shapes
        return shapes


def near_pairs(
    robot: RobotModel,
    q: np.ndarray,
    obstacles: Sequence[Obstacle],
    rows: np.ndarray,
    influence: float,
    moved: MovedStack | None = None,
) -> Pairs:
    """Every (shape, obstacle) pair within ``influence`` [m] at joints ``q`` (n,), for
    the obstacles of ``rows`` (M, ROW_SIZE): ``obstacles`` (M) themselves, or, with
    ``moved``, ``M / N`` extrapolated copies of the N ``obstacles`` stacked copy-major
    (``stacked_rows``), their poses read from ``rows``."""
    n = robot.dof
    if rows.shape[0] == 0:
        return _no_pairs(n)
    compiled = robot._compiled  # the package's own compiled evaluator
    if compiled is None:
        return _pairs_from_states(robot, q, obstacles, rows, influence, moved)
    from rwoa.robot import _compiled
    from rwoa.robot import _kernel_layout as L

    shapes = moved.shapes(obstacles, rows.shape[0] // len(obstacles), rows) if moved else obstacles
    out, near = compiled._answered(_compiled.evaluate_pairs, q, shapes, influence, rows)
    if out.item(L.OUT_STATUS, 0) != L.FOUND or near.shape[0] == 0:
        return _no_pairs(n)
    return _as_pairs(near, n)


def near_pairs_ahead(
    robot: RobotModel,
    qs: np.ndarray,
    obstacles: Sequence[Obstacle],
    rows: np.ndarray,
    influence: float,
    moved: MovedStack,
) -> Pairs:
    """:func:`near_pairs` for H extrapolated copies of the N ``obstacles`` (``rows``
    (H N, ROW_SIZE), copy-major), copy h with the arm at ``qs[h]`` (H, n); each pair's
    ``obstacle`` counts over all the rows (``h N + k``). One compiled call for all
    copies; copy by copy where one needs coal's answer (a deep contact) or the robot has
    no compiled evaluator."""
    count = len(obstacles)
    compiled = robot._compiled
    if compiled is not None and rows.shape[0]:
        from rwoa.robot import _compiled, _evaluator
        from rwoa.robot import _kernel_layout as L

        shapes = moved.shapes(obstacles, rows.shape[0] // count, rows)
        inputs = compiled._inputs(shapes, rows)
        status, near = _compiled.evaluate_pairs_ahead(
            qs, *compiled.tables, *inputs, influence, _evaluator._NO_EXACT
        )
        if status == L.FOUND:
            return _as_pairs(near, robot.dof) if near.shape[0] else _no_pairs(robot.dof)
    parts = []
    for h in range(qs.shape[0]):
        block = np.ascontiguousarray(rows[h * count : (h + 1) * count])
        found = near_pairs(robot, qs[h], obstacles, block, influence, moved)
        parts.append(found._replace(obstacle=found.obstacle + h * count))
    return Pairs(*(np.concatenate(column) for column in zip(*parts, strict=True)))


def _as_pairs(near: np.ndarray, n: int) -> Pairs:
    """The :class:`Pairs` of the compiled pair rows ``near`` (P, PAIR_COLUMNS + 3 n).

    Every field is a C-contiguous copy: a column slice of one row is C-contiguous and of
    several rows is not, and numba compiles (or loads from its cache, 4-5 ms) one kernel
    per layout, so with slices the first step with a single near pair, in the middle of a
    motion, paid for it (``rwoa drive``: missed cycles)."""
    from rwoa.robot import _kernel_layout as L

    scalars = 3 * L.SCALARS
    contiguous = np.ascontiguousarray
    return Pairs(
        contiguous(near[:, scalars + L.DISTANCE]),
        contiguous(near[:, 3 * L.NORMAL : 3 * L.NORMAL + 3]),
        contiguous(near[:, 3 * L.ROBOT_POINT : 3 * L.ROBOT_POINT + 3]),
        contiguous(near[:, 3 * L.OBSTACLE_POINT : 3 * L.OBSTACLE_POINT + 3]),
        near[:, scalars + L.SHAPE].astype(np.int64),
        near[:, scalars + L.OBSTACLE].astype(np.int64),
        contiguous(near[:, L.PAIR_COLUMNS :]).reshape(-1, 3, n),
    )


def _pairs_from_states(
    robot: RobotModel,
    q: np.ndarray,
    obstacles: Sequence[Obstacle],
    rows: np.ndarray,
    influence: float,
    moved: MovedStack | None,
) -> Pairs:
    """:func:`near_pairs` through ``robot.evaluate`` (robots without compiled kernels)."""
    if moved:
        copies = rows.shape[0] // len(obstacles)
        obstacles = [
            o.with_pose(
                row[CENTER : CENTER + 3],
                row[ROTATION : ROTATION + 9].reshape(3, 3),
                row[LINEAR_VELOCITY : LINEAR_VELOCITY + 3],
                row[ANGULAR_VELOCITY : ANGULAR_VELOCITY + 3],
            )
            for o, row in zip(list(obstacles) * copies, rows, strict=True)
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
