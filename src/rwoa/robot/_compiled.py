"""Compiled (numba) per-step evaluation of a robot: kinematics, broad phase, GJK
distances and the critical points, in one call (the fast path of
:meth:`rwoa.robot.RobotModel.evaluate`; :class:`rwoa.robot._evaluator.CompiledEvaluator`
calls it and turns its output into a ``KinematicState``).

It computes what the brute-force Pinocchio + coal evaluation
(:mod:`rwoa.robot.distance`, ``RobotModel.evaluate_exact``) computes, because there most
of the time goes to Python around the C++ calls. ``tests/test_compiled.py`` checks it
against that path (Pinocchio FK and Jacobians, coal distances) and dense sampling.

* Kinematics: :mod:`rwoa.robot._kinematics`; distances: :mod:`rwoa.robot._gjk`.
* Critical points by branch and bound: (group, obstacle) candidates in increasing order
  of the gap between their bounding spheres, each queried only while the gap is below
  the best distance of its portion, so the result is the minimum over all pairs.
* When a core touches or overlaps an obstacle, or GJK does not converge in
  ``GJK_MAX_ITERATIONS``, the kernel stops and names that pair (``NEEDS_EXACT``); the
  caller answers it with coal's EPA and calls again with the answer (``exact``), so only
  the pairs in deep contact leave the compiled path.

Every table, the output and the ``exact`` rows are laid out as
:mod:`rwoa.robot._kernel_layout` says; obstacles come as ``rows (N, ROW_SIZE)``
(:mod:`rwoa._layout`) and ``obstacle_mesh (N,)``, the first vertex of the obstacle's
convex mesh in the obstacle vertex buffer, or -1 for an ellipsoid.
"""

from __future__ import annotations

import math

import numpy as np

from rwoa import _layout
from rwoa._layout import CENTER, ROTATION, TRUE_AXES
from rwoa._numba import drop_stale_cache
from rwoa._numba import inlined as _inlined
from rwoa._numba import jit as _jit
from rwoa.robot import _gjk, _kernel_layout, _kinematics
from rwoa.robot._gjk import CORE_CONTACT, gjk
from rwoa.robot._kernel_layout import (
    ANCESTORS,
    CONVEX,
    DISTANCE,
    ELLIPSOID,
    EXACT_DISTANCE,
    EXACT_NORMAL,
    EXACT_OBSTACLE,
    EXACT_OBSTACLE_POINT,
    EXACT_ROBOT_POINT,
    EXACT_SHAPE,
    FIRST_VERTEX,
    FOUND,
    GROUP_CENTER,
    GROUP_JOINT,
    GROUP_PORTION,
    GROUP_RADIUS,
    INFLATION,
    KIND,
    NEEDS_EXACT,
    NORMAL,
    NOT_FINITE,
    OBSTACLE,
    OBSTACLE_POINT,
    OUT_EE_JACOBIAN,
    OUT_EE_POSITION,
    OUT_EE_ROTATION,
    OUT_POINT_JACOBIAN,
    OUT_POSE,
    OUT_RECORDS,
    OUT_ROWS,
    OUT_STATUS,
    PAIR_COLUMNS,
    PRISMATIC,
    RECORD_ROWS,
    ROBOT_POINT,
    SCALARS,
    SHAPE,
    SHAPE_COLUMNS,
    SHAPE_JOINT,
    SHAPE_PLACEMENT,
    SIZE,
    SPHERE_CENTER,
    SPHERE_RADIUS,
)
from rwoa.robot._kinematics import forward_kinematics, frame_pose, point_jacobian


@_inlined
def _all_finite(values: np.ndarray) -> bool:
    for value in values.flat:
        if not math.isfinite(value):
            return False
    return True


# --- the step --------------------------------------------------------------------------
@_inlined
def _begin(
    q: np.ndarray, joints: np.ndarray, joint_info: np.ndarray, ee: np.ndarray,
    ee_joint: int, rows: np.ndarray, out: np.ndarray,
) -> np.ndarray:  # fmt: skip
    """Status, FK and the EE pose and Jacobian into ``out``; returns the joint frames."""
    n = q.shape[0]
    out[OUT_STATUS, 0] = FOUND
    for portion in range(2):
        out[OUT_RECORDS + portion * RECORD_ROWS + SCALARS, SHAPE] = -1.0
    if not _all_finite(q) or not _all_finite(rows):
        out[OUT_STATUS, 0] = NOT_FINITE
    world = forward_kinematics(q, joints, joint_info)
    pose = np.empty((4, 3))
    frame_pose(world, ee_joint, ee, pose)
    for i in range(3):
        for c in range(3):
            out[OUT_EE_ROTATION + i, c] = pose[i, c]
        out[OUT_EE_POSITION, i] = pose[3, i]
    point_jacobian(
        world, joint_info, ee_joint, pose[3, 0], pose[3, 1], pose[3, 2], out, OUT_EE_JACOBIAN
    )
    for i in range(n):
        if joint_info[ee_joint, ANCESTORS + i + 1] and not joint_info[i + 1, PRISMATIC]:
            for c in range(3):
                out[OUT_EE_JACOBIAN + 3 + c, i] = world[i + 1, 4, c]
    return world


@_inlined
def _broad_phase(
    world: np.ndarray, groups: np.ndarray, rows: np.ndarray, obstacle_mesh: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Bounding-sphere gaps (G * N, group-major) and the obstacles' bounding radii."""
    count = rows.shape[0]
    group_count = groups.shape[0]
    obstacle_radius = np.empty(count)
    for k in range(count):
        a0, a1, a2 = rows[k, TRUE_AXES], rows[k, TRUE_AXES + 1], rows[k, TRUE_AXES + 2]
        if obstacle_mesh[k] < 0:
            obstacle_radius[k] = max(a0, a1, a2)
        else:
            obstacle_radius[k] = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
    bounds = np.empty(group_count * count)
    for g in range(group_count):
        j = int(groups[g, GROUP_JOINT])
        c0 = groups[g, GROUP_CENTER]
        c1 = groups[g, GROUP_CENTER + 1]
        c2 = groups[g, GROUP_CENTER + 2]
        x0 = world[j, 3, 0] + world[j, 0, 0] * c0 + world[j, 0, 1] * c1 + world[j, 0, 2] * c2
        x1 = world[j, 3, 1] + world[j, 1, 0] * c0 + world[j, 1, 1] * c1 + world[j, 1, 2] * c2
        x2 = world[j, 3, 2] + world[j, 2, 0] * c0 + world[j, 2, 1] * c1 + world[j, 2, 2] * c2
        for k in range(count):
            d0, d1, d2 = x0 - rows[k, CENTER], x1 - rows[k, CENTER + 1], x2 - rows[k, CENTER + 2]
            gap = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            bounds[g * count + k] = gap - groups[g, GROUP_RADIUS] - obstacle_radius[k]
    return bounds, obstacle_radius


@_inlined
def _load_obstacle(
    rows: np.ndarray, obstacle_mesh: np.ndarray, k: int, shape: np.ndarray,
    rotation: np.ndarray, position: np.ndarray,
) -> int:  # fmt: skip
    """Obstacle k as a shape row, rotation and position; returns its first hint."""
    for c in range(3):
        position[c] = rows[k, CENTER + c]
        for r in range(3):
            rotation[r, c] = rows[k, ROTATION + 3 * r + c]
    if obstacle_mesh[k] < 0:
        shape[KIND] = ELLIPSOID
        for c in range(3):
            shape[SIZE + c] = rows[k, TRUE_AXES + c]
    else:
        shape[KIND] = CONVEX
        shape[FIRST_VERTEX] = obstacle_mesh[k]
    return max(obstacle_mesh[k], 0)


@_inlined
def _sphere_gap(
    world: np.ndarray, shapes: np.ndarray, s: int, poses: np.ndarray, posed: np.ndarray,
    position: np.ndarray, radius: float,
) -> float:  # fmt: skip
    """Poses shape s (once per call) and returns the gap between its bounding sphere
    and an obstacle's (centre ``position``, ``radius``)."""
    pose = poses[s]
    if not posed[s]:
        frame_pose(
            world,
            int(shapes[s, SHAPE_JOINT]),
            shapes[s, SHAPE_PLACEMENT : SHAPE_PLACEMENT + 12].reshape((4, 3)),
            pose,
        )
        posed[s] = True
    b0, b1, b2 = (
        shapes[s, SPHERE_CENTER],
        shapes[s, SPHERE_CENTER + 1],
        shapes[s, SPHERE_CENTER + 2],
    )
    d0 = pose[3, 0] + pose[0, 0] * b0 + pose[0, 1] * b1 + pose[0, 2] * b2 - position[0]
    d1 = pose[3, 1] + pose[1, 0] * b0 + pose[1, 1] * b1 + pose[1, 2] * b2 - position[1]
    d2 = pose[3, 2] + pose[2, 0] * b0 + pose[2, 1] * b1 + pose[2, 2] * b2 - position[2]
    return math.sqrt(d0 * d0 + d1 * d1 + d2 * d2) - shapes[s, SPHERE_RADIUS] - radius


@_inlined
def _write_record(
    out: np.ndarray, row: int, column: int, distance: float, core: float,
    inflation: float, points: np.ndarray, s: int, k: int,
) -> None:  # fmt: skip
    """Distance, robot point, obstacle point, normal, shape and obstacle of one pair at
    ``out[row:row + 4, column:column + 3]`` (the record layout)."""
    for c in range(3):
        normal = (points[c] - points[3 + c]) / core
        out[row + NORMAL, column + c] = normal
        out[row + ROBOT_POINT, column + c] = points[c] - inflation * normal
        out[row + OBSTACLE_POINT, column + c] = points[3 + c]
    out[row + SCALARS, column + DISTANCE] = distance
    out[row + SCALARS, column + SHAPE] = s
    out[row + SCALARS, column + OBSTACLE] = k


@_inlined
def _exact_row(exact: np.ndarray, s: int, k: int) -> int:
    """Row of ``exact`` that answers pair (s, k), or -1."""
    for e in range(exact.shape[0]):
        if exact[e, EXACT_SHAPE] == s and exact[e, EXACT_OBSTACLE] == k:
            return e
    return -1


@_inlined
def _write_exact(out: np.ndarray, row: int, column: int, exact: np.ndarray, e: int) -> None:
    """The record of pair row ``e`` of ``exact`` at ``out[row:row + 4, column:]``."""
    for c in range(3):
        out[row + ROBOT_POINT, column + c] = exact[e, EXACT_ROBOT_POINT + c]
        out[row + OBSTACLE_POINT, column + c] = exact[e, EXACT_OBSTACLE_POINT + c]
        out[row + NORMAL, column + c] = exact[e, EXACT_NORMAL + c]
    out[row + SCALARS, column + DISTANCE] = exact[e, EXACT_DISTANCE]
    out[row + SCALARS, column + SHAPE] = exact[e, EXACT_SHAPE]
    out[row + SCALARS, column + OBSTACLE] = exact[e, EXACT_OBSTACLE]


@_inlined
def _needs_exact(out: np.ndarray, s: int, k: int, pose: np.ndarray) -> None:
    """Status NEEDS_EXACT for pair (s, k), with the shape's world pose."""
    out[OUT_STATUS, 0] = NEEDS_EXACT
    out[OUT_STATUS, 1] = s
    out[OUT_STATUS, 2] = k
    for r in range(4):
        for c in range(3):
            out[OUT_POSE + r, c] = pose[r, c]


@_inlined
def _critical_jacobians(
    world: np.ndarray, joint_info: np.ndarray, shapes: np.ndarray, out: np.ndarray,
    best: np.ndarray, influence: float,
) -> None:  # fmt: skip
    for portion in range(2):
        record = OUT_RECORDS + portion * RECORD_ROWS
        if best[portion] <= influence:
            s = int(out[record + SCALARS, SHAPE])
            point_jacobian(
                world, joint_info, int(shapes[s, SHAPE_JOINT]),
                out[record + ROBOT_POINT, 0], out[record + ROBOT_POINT, 1],
                out[record + ROBOT_POINT, 2], out, OUT_POINT_JACOBIAN + 3 * portion,
            )  # fmt: skip
        else:
            out[record + SCALARS, SHAPE] = -1.0


@_jit
def evaluate(
    q: np.ndarray, joints: np.ndarray, joint_info: np.ndarray, ee: np.ndarray,
    ee_joint: int, shapes: np.ndarray, groups: np.ndarray, members: np.ndarray,
    vertices: np.ndarray, graph: np.ndarray, rows: np.ndarray, obstacle_mesh: np.ndarray,
    obstacle_vertices: np.ndarray, obstacle_graph: np.ndarray, influence: float,
    exact: np.ndarray,
):  # pragma: no cover - compiled  # fmt: skip
    """One control step's evaluation; see the module docstring for the tables.
    ``exact (M, EXACT_COLUMNS)`` holds pairs already answered by coal (see NEEDS_EXACT).

    Returns one (OUT_ROWS, n) array, laid out as the OUT_ constants say (one array to
    box is several µs cheaper than eight); its status is ``FOUND``, ``NEEDS_EXACT`` or
    ``NOT_FINITE``. Critical points by branch and bound: (group, obstacle) candidates in
    increasing order of their bounding-sphere gap, each queried only while the gap is
    below the best distance of its portion, so the result is the minimum over all pairs.
    """
    out = np.zeros((OUT_ROWS, q.shape[0]))
    world = _begin(q, joints, joint_info, ee, ee_joint, rows, out)
    count = rows.shape[0]
    group_count = groups.shape[0]
    if count == 0 or group_count == 0 or out[OUT_STATUS, 0] != FOUND:
        return out
    bounds, obstacle_radius = _broad_phase(world, groups, rows, obstacle_mesh)
    # the candidates within reach, by increasing bound (ties by index: a stable sort)
    order = np.empty(group_count * count, np.int64)
    candidates = 0
    for index in range(group_count * count):
        bound = bounds[index]
        if bound > influence:
            continue
        slot = candidates
        while slot > 0 and bounds[order[slot - 1]] > bound:
            order[slot] = order[slot - 1]
            slot -= 1
        order[slot] = index
        candidates += 1

    shape_count = shapes.shape[0]
    poses = np.empty((shape_count, 4, 3))  # world poses of the shapes, when first needed
    posed = np.zeros(shape_count, np.bool_)
    hints = np.empty(shape_count, np.int64)
    for s in range(shape_count):
        hints[s] = int(shapes[s, FIRST_VERTEX])
    obstacle_shape = np.zeros(SHAPE_COLUMNS)
    obstacle_r = np.empty((3, 3))
    obstacle_p = np.empty(3)
    points = np.empty(6)
    simplex = np.empty((4, 10))
    best = np.array([np.inf, np.inf])
    for position in range(candidates):
        index = order[position]
        bound = bounds[index]
        g = index // count
        k = index - g * count
        portion = int(groups[g, GROUP_PORTION])
        if bound >= best[portion]:
            if bound >= best[0] and bound >= best[1]:
                break
            continue
        obstacle_hint = _load_obstacle(
            rows, obstacle_mesh, k, obstacle_shape, obstacle_r, obstacle_p
        )
        for m in range(1, members[g, 0] + 1):
            s = members[g, m]
            gap = _sphere_gap(world, shapes, s, poses, posed, obstacle_p, obstacle_radius[k])
            if gap >= best[portion] or gap > influence:
                continue  # the shape's own bounding sphere: it cannot beat the best
            pose = poses[s]
            e = _exact_row(exact, s, k)
            if e >= 0:
                distance = exact[e, EXACT_DISTANCE]
                if distance < best[portion]:
                    best[portion] = distance
                    _write_exact(out, OUT_RECORDS + portion * RECORD_ROWS, 0, exact, e)
                continue
            core, converged, hints[s], obstacle_hint = gjk(
                shapes[s], pose[:3], pose[3], vertices, graph, hints[s],
                obstacle_shape, obstacle_r, obstacle_p, obstacle_vertices, obstacle_graph,
                obstacle_hint, points, simplex,
            )  # fmt: skip
            if not converged or core <= CORE_CONTACT:
                _needs_exact(out, s, k, pose)
                return out
            distance = core - shapes[s, INFLATION]
            if distance < best[portion]:
                best[portion] = distance
                row = OUT_RECORDS + portion * RECORD_ROWS
                _write_record(out, row, 0, distance, core, shapes[s, INFLATION], points, s, k)
    _critical_jacobians(world, joint_info, shapes, out, best, influence)
    return out


@_jit
def evaluate_pairs(
    q: np.ndarray, joints: np.ndarray, joint_info: np.ndarray, ee: np.ndarray,
    ee_joint: int, shapes: np.ndarray, groups: np.ndarray, members: np.ndarray,
    vertices: np.ndarray, graph: np.ndarray, rows: np.ndarray, obstacle_mesh: np.ndarray,
    obstacle_vertices: np.ndarray, obstacle_graph: np.ndarray, influence: float,
    exact: np.ndarray,
):  # pragma: no cover - compiled  # fmt: skip
    """:func:`evaluate` plus every (shape, obstacle) pair within ``influence``.

    Returns ``(out, pairs)``: ``out`` as :func:`evaluate` (its critical points are the
    minima of the pairs) and ``pairs (P, PAIR_COLUMNS + 3 n)``: a pair's record rows
    (robot point, obstacle point, normal, then distance, shape, obstacle) flattened,
    then its point Jacobian (3, n) row-major; ordered by obstacle, then shape.
    """
    n = q.shape[0]
    out = np.zeros((OUT_ROWS, n))
    world = _begin(q, joints, joint_info, ee, ee_joint, rows, out)
    count = rows.shape[0]
    group_count = groups.shape[0]
    shape_count = shapes.shape[0]
    if count == 0 or group_count == 0 or out[OUT_STATUS, 0] != FOUND:
        return out, np.zeros((0, PAIR_COLUMNS + 3 * n))
    bounds, obstacle_radius = _broad_phase(world, groups, rows, obstacle_mesh)
    poses = np.empty((shape_count, 4, 3))
    posed = np.zeros(shape_count, np.bool_)
    hints = np.empty(shape_count, np.int64)
    for s in range(shape_count):
        hints[s] = int(shapes[s, FIRST_VERTEX])
    near = np.zeros(shape_count, np.bool_)
    portion_of = np.zeros(shape_count, np.int64)
    obstacle_shape = np.zeros(SHAPE_COLUMNS)
    obstacle_r = np.empty((3, 3))
    obstacle_p = np.empty(3)
    points = np.empty(6)
    simplex = np.empty((4, 10))
    best = np.array([np.inf, np.inf])
    record = np.empty((RECORD_ROWS, 3))
    pairs = np.empty((count * shape_count, PAIR_COLUMNS + 3 * n))
    found = 0
    for k in range(count):
        any_near = False
        near[:] = False
        for g in range(group_count):
            if bounds[g * count + k] <= influence:
                for m in range(1, members[g, 0] + 1):
                    near[members[g, m]] = True
                    portion_of[members[g, m]] = int(groups[g, GROUP_PORTION])
                any_near = True
        if not any_near:
            continue
        obstacle_hint = _load_obstacle(
            rows, obstacle_mesh, k, obstacle_shape, obstacle_r, obstacle_p
        )
        for s in range(shape_count):
            if not near[s]:
                continue
            gap = _sphere_gap(world, shapes, s, poses, posed, obstacle_p, obstacle_radius[k])
            if gap > influence:
                continue
            pose = poses[s]
            e = _exact_row(exact, s, k)
            if e >= 0:
                distance = exact[e, EXACT_DISTANCE]
                if distance > influence:
                    continue
                _write_exact(record, 0, 0, exact, e)
            else:
                core, converged, hints[s], obstacle_hint = gjk(
                    shapes[s], pose[:3], pose[3], vertices, graph, hints[s],
                    obstacle_shape, obstacle_r, obstacle_p, obstacle_vertices, obstacle_graph,
                    obstacle_hint, points, simplex,
                )  # fmt: skip
                if not converged or core <= CORE_CONTACT:
                    _needs_exact(out, s, k, pose)
                    return out, pairs[:0]
                distance = core - shapes[s, INFLATION]
                if distance > influence:
                    continue
                _write_record(record, 0, 0, distance, core, shapes[s, INFLATION], points, s, k)
            pair = pairs[found]
            for r in range(RECORD_ROWS):
                for c in range(3):
                    pair[3 * r + c] = record[r, c]
            jacobian = pair[PAIR_COLUMNS:].reshape((3, n))
            point_jacobian(
                world, joint_info, int(shapes[s, SHAPE_JOINT]),
                record[ROBOT_POINT, 0], record[ROBOT_POINT, 1], record[ROBOT_POINT, 2],
                jacobian, 0,
            )  # fmt: skip
            found += 1
            portion = portion_of[s]
            if distance < best[portion]:
                best[portion] = distance
                row = OUT_RECORDS + portion * RECORD_ROWS
                for r in range(RECORD_ROWS):
                    for c in range(3):
                        out[row + r, c] = record[r, c]
    _critical_jacobians(world, joint_info, shapes, out, best, influence)
    return out, pairs[:found]


@_jit
def evaluate_pairs_ahead(
    qs: np.ndarray, joints: np.ndarray, joint_info: np.ndarray, ee: np.ndarray,
    ee_joint: int, shapes: np.ndarray, groups: np.ndarray, members: np.ndarray,
    vertices: np.ndarray, graph: np.ndarray, rows: np.ndarray, obstacle_mesh: np.ndarray,
    obstacle_vertices: np.ndarray, obstacle_graph: np.ndarray, influence: float,
    exact: np.ndarray,
):  # pragma: no cover - compiled  # fmt: skip
    """:func:`evaluate_pairs` at each of the H joint vectors ``qs`` (H, n) for its block
    of ``rows`` (H N, ROW_SIZE; block h is rows h N .. h N + N - 1), in one call.

    Returns ``(status, pairs)``: the pairs of every block, concatenated, each pair's
    obstacle index counted over all the rows (``h N + k``); or the first block's status
    other than ``FOUND`` and no pairs (the caller then evaluates block by block, with
    the exact answer of a deep contact).
    """
    blocks, n = qs.shape[0], qs.shape[1]
    count = rows.shape[0] // blocks
    pairs = np.empty((rows.shape[0] * shapes.shape[0], PAIR_COLUMNS + 3 * n))
    found = 0
    column = 3 * SCALARS + OBSTACLE
    for h in range(blocks):
        first, last = h * count, (h + 1) * count
        out, near = evaluate_pairs(
            np.ascontiguousarray(qs[h]), joints, joint_info, ee, ee_joint, shapes, groups,
            members, vertices, graph, np.ascontiguousarray(rows[first:last]),
            np.ascontiguousarray(obstacle_mesh[first:last]), obstacle_vertices, obstacle_graph,
            influence, exact,
        )  # fmt: skip
        if out[OUT_STATUS, 0] != FOUND:
            return out[OUT_STATUS, 0], pairs[:0]
        for p in range(near.shape[0]):
            pairs[found] = near[p]
            pairs[found, column] += h * count
            found += 1
    return FOUND, pairs[:found]


drop_stale_cache(__file__, evaluate, (_layout, _kernel_layout, _gjk, _kinematics))
