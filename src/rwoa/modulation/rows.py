"""The boundary between obstacle snapshots and the compiled modulation: their rows.

N :class:`rwoa.Obstacle` snapshots travel to compiled code as one read-only
``(N, ROW_SIZE)`` float64 array, a row per obstacle (``Obstacle.kernel_row``) in the
order of the product of Eq 10, in the layout of :mod:`rwoa._layout`.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import NamedTuple

import numpy as np

from rwoa import _layout
from rwoa.errors import InvalidInput
from rwoa.obstacles import Obstacle


class PackedObstacles(NamedTuple):
    """N obstacle snapshots packed once (:func:`pack_obstacles`), for calling the
    functions of :mod:`rwoa.modulation` many times with the same obstacles."""

    rows: np.ndarray  # (N, ROW_SIZE) read-only, one Obstacle.kernel_row per obstacle


NO_ROWS = np.zeros((0, _layout.ROW_SIZE))
"""(0, ROW_SIZE) rows of no obstacle, read-only like every array of rows."""
NO_ROWS.flags.writeable = False


def _joined(obstacles: Sequence[Obstacle]) -> np.ndarray:
    """The rows of snapshots known to be rwoa.Obstacle, joined as bytes: one C call.

    Read-only, like every array of rows (one compiled specialization). About 5 times
    faster than np.stack of the rows: measured with 100 snapshots, back to back on the
    loaded 2-core project machine, 22 us against 119 us; it runs every control step.
    """
    if not obstacles:
        return NO_ROWS
    joined = b"".join([o.kernel_row for o in obstacles])  # type: ignore[misc]  # buffers
    return np.frombuffer(joined).reshape(len(obstacles), _layout.ROW_SIZE)


def _checked(obstacles: Iterable[Obstacle]) -> tuple[Obstacle, ...]:
    if isinstance(obstacles, Obstacle):
        raise InvalidInput("obstacles", obstacles, "a sequence of rwoa.Obstacle (not one)")
    try:
        snapshots = tuple(obstacles)
    except TypeError as exc:
        raise InvalidInput("obstacles", obstacles, "a sequence of rwoa.Obstacle") from exc
    for obstacle in snapshots:
        if not isinstance(obstacle, Obstacle):
            raise InvalidInput("obstacles", obstacle, "rwoa.Obstacle snapshots")
    return snapshots


def obstacle_rows(obstacles: Iterable[Obstacle] | PackedObstacles) -> np.ndarray:
    """The compiled code's input: (N, ROW_SIZE) read-only rows of obstacle snapshots (a
    sequence of :class:`rwoa.Obstacle`) or of a :class:`PackedObstacles`."""
    if type(obstacles) is list or type(obstacles) is tuple:  # the control loop's: one pass
        rows = [o.kernel_row for o in obstacles if isinstance(o, Obstacle)]
        if rows and len(rows) == len(obstacles):
            joined = b"".join(rows)  # type: ignore[arg-type]  # ndarrays are buffers
            return np.frombuffer(joined).reshape(len(rows), _layout.ROW_SIZE)
    if isinstance(obstacles, PackedObstacles):
        rows = obstacles.rows
        if (
            type(rows) is not np.ndarray
            or rows.dtype != np.float64
            or rows.ndim != 2
            or (rows.shape[1] != _layout.ROW_SIZE)
        ):  # a narrower row would be read past its end by the kernels
            raise InvalidInput(
                "obstacles.rows",
                getattr(rows, "shape", rows),
                f"float64 rows (N, {_layout.ROW_SIZE}) from pack_obstacles",
            )
        return rows
    return _joined(_checked(obstacles))


def pack_obstacles(obstacles: Iterable[Obstacle] | PackedObstacles) -> PackedObstacles:
    """Pack obstacle snapshots (validated by :class:`rwoa.Obstacle`) once.

    A :class:`PackedObstacles` is returned unchanged. The order of ``obstacles`` is the
    order of the product of Eq 10.
    """
    if isinstance(obstacles, PackedObstacles):
        return obstacles
    return PackedObstacles(_joined(_checked(obstacles)))
