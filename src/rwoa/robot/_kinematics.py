"""Compiled (numba) forward kinematics and point Jacobians of a kinematic tree of 1-DoF
revolute or prismatic joints, tabled from the reduced Pinocchio model
(:class:`rwoa.robot._evaluator.CompiledEvaluator`; layout in :mod:`rwoa.robot._kernel_layout`).

Joints are composed as Pinocchio composes them: ``oMi[j] = oMi[parent] * placement[j] *
M_j(q_j)``. A joint frame ``world[j]`` is (5, 3): rows 0:3 the rotation, row 3 the origin,
row 4 the joint axis in the world. ``tests/test_compiled.py`` checks the results against
Pinocchio's.
"""

from __future__ import annotations

import math

import numpy as np

from rwoa._numba import drop_stale_cache
from rwoa._numba import inlined as _inlined
from rwoa._numba import jit as _jit
from rwoa.robot import _kernel_layout
from rwoa.robot._kernel_layout import ANCESTORS, PARENT, PRISMATIC


# --- 3x3 algebra (numba's @ calls BLAS, which costs about 1 µs on 3x3) -------------------
@_inlined
def _rotate(out: np.ndarray, a: np.ndarray, b: np.ndarray) -> None:
    """out = a @ b for 3x3 (out must not alias a or b)."""
    for r in range(3):
        for c in range(3):
            out[r, c] = a[r, 0] * b[0, c] + a[r, 1] * b[1, c] + a[r, 2] * b[2, c]


# --- kinematics ------------------------------------------------------------------------
@_jit
def forward_kinematics(
    q: np.ndarray, joints: np.ndarray, joint_info: np.ndarray
) -> np.ndarray:  # pragma: no cover - compiled
    """World frames of the joints (J, 5, 3): rows 0:3 the rotation, row 3 the origin,
    row 4 the joint axis in the world (joint 0 is the universe)."""
    count = joints.shape[0]
    world = np.zeros((count, 5, 3))
    world[0, 0, 0] = world[0, 1, 1] = world[0, 2, 2] = 1.0
    r = np.empty((3, 3))
    m = np.empty((3, 3))
    for j in range(1, count):
        p = joint_info[j, PARENT]
        parent = world[p]
        placement = joints[j]
        # oMp * jMi: rotation and origin of the joint frame before its motion
        _rotate(r, parent, placement)
        for i in range(3):
            world[j, 3, i] = (
                parent[3, i]
                + parent[i, 0] * placement[3, 0]
                + parent[i, 1] * placement[3, 1]
                + parent[i, 2] * placement[3, 2]
            )
        theta = q[j - 1]
        ux, uy, uz = placement[4, 0], placement[4, 1], placement[4, 2]
        for i in range(3):  # the axis in the world (the motion does not move it)
            world[j, 4, i] = r[i, 0] * ux + r[i, 1] * uy + r[i, 2] * uz
        if joint_info[j, PRISMATIC]:
            for i in range(3):
                world[j, 3, i] += theta * world[j, 4, i]
                for c in range(3):
                    world[j, i, c] = r[i, c]
        else:  # Rodrigues: R(u, theta) = I + s [u]x + (1 - c) [u]x^2
            sin_t, cos_t = math.sin(theta), math.cos(theta)
            t = 1.0 - cos_t
            m[0, 0] = cos_t + t * ux * ux
            m[0, 1] = t * ux * uy - sin_t * uz
            m[0, 2] = t * ux * uz + sin_t * uy
            m[1, 0] = t * ux * uy + sin_t * uz
            m[1, 1] = cos_t + t * uy * uy
            m[1, 2] = t * uy * uz - sin_t * ux
            m[2, 0] = t * ux * uz - sin_t * uy
            m[2, 1] = t * uy * uz + sin_t * ux
            m[2, 2] = cos_t + t * uz * uz
            _rotate(world[j], r, m)
    return world


@_inlined
def point_jacobian(
    world: np.ndarray, joint_info: np.ndarray, joint: int,
    p0: float, p1: float, p2: float, out: np.ndarray, row: int,
) -> None:  # fmt: skip
    """Linear velocity Jacobian of a point fixed to ``joint`` into ``out[row:row+3]``:
    columns ``a_j x (p - o_j)`` (revolute) or ``a_j`` (prismatic) for its ancestors."""
    n = out.shape[1]
    for i in range(n):
        j = i + 1
        if not joint_info[joint, ANCESTORS + j]:
            out[row, i] = out[row + 1, i] = out[row + 2, i] = 0.0
            continue
        a0, a1, a2 = world[j, 4, 0], world[j, 4, 1], world[j, 4, 2]
        if joint_info[j, PRISMATIC]:
            out[row, i], out[row + 1, i], out[row + 2, i] = a0, a1, a2
        else:
            d0 = p0 - world[j, 3, 0]
            d1 = p1 - world[j, 3, 1]
            d2 = p2 - world[j, 3, 2]
            out[row, i] = a1 * d2 - a2 * d1
            out[row + 1, i] = a2 * d0 - a0 * d2
            out[row + 2, i] = a0 * d1 - a1 * d0


@_inlined
def frame_pose(world: np.ndarray, joint: int, placement: np.ndarray, out: np.ndarray) -> None:
    """World pose (4, 3) (rotation rows, origin) of a frame fixed to ``joint`` at
    ``placement`` (4, 3) in the joint frame."""
    _rotate(out, world[joint], placement)
    for i in range(3):
        out[3, i] = (
            world[joint, 3, i]
            + world[joint, i, 0] * placement[3, 0]
            + world[joint, i, 1] * placement[3, 1]
            + world[joint, i, 2] * placement[3, 2]
        )


drop_stale_cache(__file__, forward_kinematics, (_kernel_layout,))
