"""Compiled (numba) per-step evaluation: kinematics, broad phase, GJK distances and the
critical points (the fast path of :meth:`rwoa.robot.RobotModel.evaluate`).

It computes what the Pinocchio + coal path of :mod:`rwoa.robot.model` and
:mod:`rwoa.robot.distance` computes, in one compiled call, because there most of the
time went to Python around the C++ calls (about a dozen calls of a few µs each).
``tests/test_compiled.py`` checks it against that path (Pinocchio FK and Jacobians,
coal distances) and dense sampling.

Kinematics: a kinematic tree of 1-DoF revolute or prismatic joints (``oMi[j] =
oMi[parent] * placement[j] * M_j(q_j)``, as Pinocchio composes them), tabled from the
reduced Pinocchio model. Models with other joint types do not get a fast path.

Distances (GJK, Gilbert-Johnson-Keerthi 1988, with the closest-point-on-simplex tests of
Ericson, *Real-Time Collision Detection*, 2005, ch. 5): between the *core* of a robot
shape (a point for a sphere, a segment for a capsule, the shape itself for cylinders,
boxes and convex hulls) and an obstacle (an ellipsoid, or the convex mesh the coal path
uses for ``p > 1``). A sphere or capsule is its core grown by its radius, so its signed
distance is the core's distance minus the radius, exact also in penetration as long as
the core itself stays outside. GJK stops when the duality gap ``|v| - v.w/|v|`` (an
upper bound on the distance error) is below ``GJK_TOLERANCE``. When a core touches or
overlaps an obstacle, or GJK does not converge in ``GJK_MAX_ITERATIONS``, the kernel
stops and names that pair; the caller answers it with coal's EPA and calls again with
the answer (``exact``), so only the pairs in deep contact leave the compiled path.

Convex hulls carry their vertex adjacency: the support point is found by hill climbing
on the hull's edge graph from the last support vertex (a vertex no neighbour beats is a
global maximum of a linear function on a convex polytope).

Tables (built by ``rwoa.robot.model``; the layout is written out here because numba's
disk cache notices changes to this file only):

* joints ``(J, 5, 3)``: placement in the parent joint (rotation rows, translation) and
  the local axis; ``joint_info (J, 2 + J)`` int: parent, prismatic, ancestor flags;
* ``ee (4, 3)``: the EE frame in joint ``ee_joint``;
* shapes ``(S, 24)`` float rows: kind, inflation radius, half length, half sizes or
  semi-axes (3), first vertex, joint, placement (4 x 3), bounding sphere (centre in
  the shape frame, radius);
* groups ``(G, 6)``: joint, bounding-sphere centre (in the joint frame), radius,
  portion (0 body, 1 EE); ``members (G, 1 + M)`` int: count, then shape indices;
* ``vertices (V, 3)`` of the robot's hulls and their ``graph`` (CSR offsets into
  itself, then neighbour indices);
* obstacles: ``rows (N, 29)`` (``Obstacle.kernel_row``: center 0:3, rotation 3:12,
  powers 21:24, true semi-axes 26:29) and ``mesh (N,)``, the first vertex of the
  obstacle's convex mesh in the obstacle vertex buffer, or -1 for an ellipsoid.
"""

from __future__ import annotations

import math

import numpy as np

from rwoa import _layout
from rwoa._layout import TRUE_AXES
from rwoa._numba import drop_stale_cache
from rwoa._numba import inlined as _inlined
from rwoa._numba import jit as _jit

# shape kinds
SPHERE = 0  # core: the centre point
CAPSULE = 1  # core: segment along local z, +-half length
CYLINDER = 2  # along local z: radius (column 3), half length
BOX = 3  # half sizes in columns 3:6
ELLIPSOID = 4  # semi-axes in columns 3:6
CONVEX = 5  # vertices [first, first + count) of a vertex buffer with adjacency


KIND, INFLATION, HALF_LENGTH, SIZE, FIRST_VERTEX = 0, 1, 2, 3, 6
SHAPE_JOINT, SHAPE_PLACEMENT, SPHERE_CENTER, SPHERE_RADIUS = 7, 8, 20, 23
SHAPE_COLUMNS = 24

PARENT, PRISMATIC, ANCESTORS = 0, 1, 2  # columns of joint_info
GROUP_JOINT, GROUP_CENTER, GROUP_RADIUS, GROUP_PORTION = 0, 1, 4, 5  # columns of groups

GJK_TOLERANCE = 1e-9  # [m] duality gap at which GJK stops (as the coal path's)
GJK_MAX_ITERATIONS = 200
CORE_CONTACT = 1e-9  # [m] a core this close to an obstacle is treated as overlapping

# status of a critical-point search
FOUND = 0  # the result holds
NEEDS_EXACT = 1  # a core overlaps an obstacle or GJK did not converge: ask coal for
# that pair (OUT_STATUS, OUT_POSE) and call again with its answer in ``exact``
NOT_FINITE = 2  # q or an obstacle row has a NaN or infinity

# rows of evaluate's (OUT_ROWS, n) output, n >= 3 (so that slices need no reshape):
OUT_EE_JACOBIAN = 0  # rows 0:6, the EE Jacobian (6, n)
OUT_POINT_JACOBIAN = 6  # rows 6:9 body, 9:12 EE portion: point Jacobians (3, n)
OUT_EE_ROTATION = 12  # rows 12:15, columns 0:3
OUT_EE_POSITION = 15  # columns 0:3
OUT_RECORDS = 16  # two records of RECORD_ROWS rows (body, EE), columns 0:3:
ROBOT_POINT, OBSTACLE_POINT, NORMAL, SCALARS = 0, 1, 2, 3  # row offsets in a record
DISTANCE, SHAPE, OBSTACLE = 0, 1, 2  # columns of its SCALARS row; SHAPE -1: none in reach
RECORD_ROWS = 4
PAIR_COLUMNS = 3 * RECORD_ROWS  # a pair of evaluate_pairs: its record rows, flattened
OUT_STATUS = 24  # column 0; for NEEDS_EXACT columns 1, 2 are the shape and obstacle
OUT_POSE = 25  # rows 25:29, columns 0:3: for NEEDS_EXACT, that shape's world pose
OUT_ROWS = 29
# rows of the ``exact`` input: pairs answered by coal (shape, obstacle, then a record)
EXACT_SHAPE, EXACT_OBSTACLE, EXACT_DISTANCE, EXACT_ROBOT_POINT = 0, 1, 2, 3
EXACT_OBSTACLE_POINT, EXACT_NORMAL, EXACT_COLUMNS = 6, 9, 12


# --- support mappings ----------------------------------------------------------------
# The helpers below take scalars, not arrays: numba passes an array to a function with
# reference counting (atomic operations), which cost more than the arithmetic here.
@_inlined
def _climb(vertices, graph, first, start, d0, d1, d2):
    """Index (global) of a vertex of the hull at ``first`` maximising v . d, by hill
    climbing from ``start`` (global index). ``graph[v]:graph[v + 1]`` are the positions
    in ``graph`` of vertex v's neighbours."""
    best = start
    if best < first:
        best = first
    value = vertices[best, 0] * d0 + vertices[best, 1] * d1 + vertices[best, 2] * d2
    improved = True
    while improved:
        improved = False
        for k in range(graph[best], graph[best + 1]):
            j = graph[k]
            candidate = vertices[j, 0] * d0 + vertices[j, 1] * d1 + vertices[j, 2] * d2
            if candidate > value:
                value = candidate
                best = j
                improved = True
    return best


@_inlined
def _local_support(kind, half_length, size0, size1, size2, l0, l1, l2):
    """Support point of a primitive core in its own frame, direction l (local)."""
    s0 = 0.0
    s1 = 0.0
    s2 = 0.0
    if kind == CAPSULE:
        s2 = half_length if l2 >= 0.0 else -half_length
    elif kind == CYLINDER:
        radial = math.sqrt(l0 * l0 + l1 * l1)
        if radial > 0.0:
            s0 = size0 * l0 / radial
            s1 = size0 * l1 / radial
        s2 = half_length if l2 >= 0.0 else -half_length
    elif kind == BOX:
        s0 = size0 if l0 >= 0.0 else -size0
        s1 = size1 if l1 >= 0.0 else -size1
        s2 = size2 if l2 >= 0.0 else -size2
    elif kind == ELLIPSOID:  # x = A^2 l / |A l|
        e0, e1, e2 = size0 * l0, size1 * l1, size2 * l2
        norm = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
        if norm > 0.0:
            s0 = size0 * e0 / norm
            s1 = size1 * e1 / norm
            s2 = size2 * e2 / norm
    return s0, s1, s2


# --- closest point of a simplex to the origin ----------------------------------------
@_inlined
def _segment(ax, ay, az, bx, by, bz):
    """Closest point of segment ab to the origin: ``(count, i0, i1, w0, w1, |v|^2)`` with
    the supporting vertices (0 = a, 1 = b) in increasing order and their weights."""
    abx, aby, abz = bx - ax, by - ay, bz - az
    length2 = abx * abx + aby * aby + abz * abz
    t = -(ax * abx + ay * aby + az * abz) / length2 if length2 > 0.0 else 0.0
    if t <= 0.0:
        return 1, 0, 0, 1.0, 0.0, ax * ax + ay * ay + az * az
    if t >= 1.0:
        return 1, 1, 0, 1.0, 0.0, bx * bx + by * by + bz * bz
    px, py, pz = ax + t * abx, ay + t * aby, az + t * abz
    return 2, 0, 1, 1.0 - t, t, px * px + py * py + pz * pz


@_inlined
def _triangle(ax, ay, az, bx, by, bz, cx, cy, cz):
    """Closest point of triangle abc to the origin (Ericson 5.1.5):
    ``(count, i0, i1, i2, w0, w1, w2, |v|^2)``, vertices 0 = a, 1 = b, 2 = c in
    increasing order."""
    abx, aby, abz = bx - ax, by - ay, bz - az
    acx, acy, acz = cx - ax, cy - ay, cz - az
    d1 = -(abx * ax + aby * ay + abz * az)
    d2 = -(acx * ax + acy * ay + acz * az)
    if d1 <= 0.0 and d2 <= 0.0:
        return 1, 0, 0, 0, 1.0, 0.0, 0.0, ax * ax + ay * ay + az * az
    d3 = -(abx * bx + aby * by + abz * bz)
    d4 = -(acx * bx + acy * by + acz * bz)
    if d3 >= 0.0 and d4 <= d3:
        return 1, 1, 0, 0, 1.0, 0.0, 0.0, bx * bx + by * by + bz * bz
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        v = d1 / (d1 - d3)
        px, py, pz = ax + v * abx, ay + v * aby, az + v * abz
        return 2, 0, 1, 0, 1.0 - v, v, 0.0, px * px + py * py + pz * pz
    d5 = -(abx * cx + aby * cy + abz * cz)
    d6 = -(acx * cx + acy * cy + acz * cz)
    if d6 >= 0.0 and d5 <= d6:
        return 1, 2, 0, 0, 1.0, 0.0, 0.0, cx * cx + cy * cy + cz * cz
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        w = d2 / (d2 - d6)
        px, py, pz = ax + w * acx, ay + w * acy, az + w * acz
        return 2, 0, 2, 0, 1.0 - w, w, 0.0, px * px + py * py + pz * pz
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        px, py, pz = bx + w * (cx - bx), by + w * (cy - by), bz + w * (cz - bz)
        return 2, 1, 2, 0, 1.0 - w, w, 0.0, px * px + py * py + pz * pz
    total = va + vb + vc
    if total > 1e-300:
        v = vb / total
        w = vc / total
        px = ax + abx * v + acx * w
        py = ay + aby * v + acy * w
        pz = az + abz * v + acz * w
        return 3, 0, 1, 2, 1.0 - v - w, v, w, px * px + py * py + pz * pz
    # degenerate (collinear) triangle: the closest of its edges
    count, i0, i1, w0, w1, best = _segment(ax, ay, az, bx, by, bz)
    n2, j0, j1, u0, u1, e2 = _segment(ax, ay, az, cx, cy, cz)
    if e2 < best:
        count, i0, i1, w0, w1, best = n2, 2 * j0, 2 * j1, u0, u1, e2
    n2, j0, j1, u0, u1, e2 = _segment(bx, by, bz, cx, cy, cz)
    if e2 < best:
        count, i0, i1, w0, w1, best = n2, 1 + j0, 1 + j1, u0, u1, e2
    if count == 1:
        i1 = 0
    return count, i0, i1, 0, w0, w1, 0.0, best


_FACES = ((1, 2, 3, 0), (0, 2, 3, 1), (0, 1, 3, 2), (0, 1, 2, 3))  # (a, b, c, opposite)


@_jit
def gjk(
    shape_a, rotation_a, position_a, vertices_a, graph_a, hint_a,
    shape_b, rotation_b, position_b, vertices_b, graph_b, hint_b,
    out, simplex,
):  # pragma: no cover - compiled  # fmt: skip
    """Closest points between the cores of shapes a (robot) and b (obstacle).

    Writes ``out[0:3]`` the point on a's core, ``out[3:6]`` the point on b; returns
    ``(|v|, converged, hint_a, hint_b)``; |v| is 0 when the cores overlap.
    ``simplex`` (4, 10) is scratch space (rows: w, a, b, weight)."""
    kind_a = int(shape_a[KIND])
    half_a, sa0, sa1, sa2 = (
        shape_a[HALF_LENGTH],
        shape_a[SIZE],
        shape_a[SIZE + 1],
        shape_a[SIZE + 2],
    )
    first_a = int(shape_a[FIRST_VERTEX])
    kind_b = int(shape_b[KIND])
    half_b, sb0, sb1, sb2 = (
        shape_b[HALF_LENGTH],
        shape_b[SIZE],
        shape_b[SIZE + 1],
        shape_b[SIZE + 2],
    )
    first_b = int(shape_b[FIRST_VERTEX])
    a00, a01, a02 = rotation_a[0, 0], rotation_a[0, 1], rotation_a[0, 2]
    a10, a11, a12 = rotation_a[1, 0], rotation_a[1, 1], rotation_a[1, 2]
    a20, a21, a22 = rotation_a[2, 0], rotation_a[2, 1], rotation_a[2, 2]
    b00, b01, b02 = rotation_b[0, 0], rotation_b[0, 1], rotation_b[0, 2]
    b10, b11, b12 = rotation_b[1, 0], rotation_b[1, 1], rotation_b[1, 2]
    b20, b21, b22 = rotation_b[2, 0], rotation_b[2, 1], rotation_b[2, 2]
    pa0, pa1, pa2 = position_a[0], position_a[1], position_a[2]
    pb0, pb1, pb2 = position_b[0], position_b[1], position_b[2]
    v0, v1, v2 = pa0 - pb0, pa1 - pb1, pa2 - pb2
    if v0 * v0 + v1 * v1 + v2 * v2 == 0.0:
        v0 = 1.0
    vv = v0 * v0 + v1 * v1 + v2 * v2
    count = 0
    converged = False
    for _ in range(GJK_MAX_ITERATIONS):
        # support of a in -v (local: R_a^T (-v)), of b in +v
        l0 = -(a00 * v0 + a10 * v1 + a20 * v2)
        l1 = -(a01 * v0 + a11 * v1 + a21 * v2)
        l2 = -(a02 * v0 + a12 * v1 + a22 * v2)
        if kind_a == CONVEX:
            hint_a = _climb(vertices_a, graph_a, first_a, hint_a, l0, l1, l2)
            s0, s1, s2 = vertices_a[hint_a, 0], vertices_a[hint_a, 1], vertices_a[hint_a, 2]
        else:
            s0, s1, s2 = _local_support(kind_a, half_a, sa0, sa1, sa2, l0, l1, l2)
        ax = pa0 + a00 * s0 + a01 * s1 + a02 * s2
        ay = pa1 + a10 * s0 + a11 * s1 + a12 * s2
        az = pa2 + a20 * s0 + a21 * s1 + a22 * s2
        l0 = b00 * v0 + b10 * v1 + b20 * v2
        l1 = b01 * v0 + b11 * v1 + b21 * v2
        l2 = b02 * v0 + b12 * v1 + b22 * v2
        if kind_b == CONVEX:
            hint_b = _climb(vertices_b, graph_b, first_b, hint_b, l0, l1, l2)
            s0, s1, s2 = vertices_b[hint_b, 0], vertices_b[hint_b, 1], vertices_b[hint_b, 2]
        else:
            s0, s1, s2 = _local_support(kind_b, half_b, sb0, sb1, sb2, l0, l1, l2)
        bx = pb0 + b00 * s0 + b01 * s1 + b02 * s2
        by = pb1 + b10 * s0 + b11 * s1 + b12 * s2
        bz = pb2 + b20 * s0 + b21 * s1 + b22 * s2
        wx, wy, wz = ax - bx, ay - by, az - bz
        if count > 0 and vv - (v0 * wx + v1 * wy + v2 * wz) <= GJK_TOLERANCE * math.sqrt(vv):
            converged = True  # duality gap |v| - v.w/|v| below the tolerance
            break
        row = simplex[count]
        row[0], row[1], row[2], row[3], row[4] = wx, wy, wz, ax, ay
        row[5], row[6], row[7], row[8] = az, bx, by, bz
        count += 1

        # closest point of the simplex to the origin; keep its supporting vertices
        i0 = i1 = i2 = 0
        w0 = 1.0
        w1 = w2 = 0.0
        if count == 1:
            kept, vv = 1, wx * wx + wy * wy + wz * wz
        elif count == 2:
            kept, i0, i1, w0, w1, vv = _segment(
                simplex[0, 0], simplex[0, 1], simplex[0, 2], wx, wy, wz
            )
        elif count == 3:
            kept, i0, i1, i2, w0, w1, w2, vv = _triangle(
                simplex[0, 0], simplex[0, 1], simplex[0, 2],
                simplex[1, 0], simplex[1, 1], simplex[1, 2], wx, wy, wz,
            )  # fmt: skip
        else:  # tetrahedron: the closest point on the faces the origin is outside of
            kept = 0
            vv = np.inf
            for f in range(4):
                fa, fb, fc, fo = _FACES[f]
                ox, oy, oz = simplex[fa, 0], simplex[fa, 1], simplex[fa, 2]
                ux, uy, uz = simplex[fb, 0] - ox, simplex[fb, 1] - oy, simplex[fb, 2] - oz
                tx, ty, tz = simplex[fc, 0] - ox, simplex[fc, 1] - oy, simplex[fc, 2] - oz
                nx, ny, nz = uy * tz - uz * ty, uz * tx - ux * tz, ux * ty - uy * tx
                side_origin = -(nx * ox + ny * oy + nz * oz)
                side_opposite = (
                    nx * (simplex[fo, 0] - ox)
                    + ny * (simplex[fo, 1] - oy)
                    + nz * (simplex[fo, 2] - oz)
                )
                if side_origin * side_opposite > 0.0:
                    continue  # the origin is on the inner side of this face
                n_f, j0, j1, j2, u0, u1, u2, d2 = _triangle(
                    ox, oy, oz, simplex[fb, 0], simplex[fb, 1], simplex[fb, 2],
                    simplex[fc, 0], simplex[fc, 1], simplex[fc, 2],
                )  # fmt: skip
                if d2 < vv:
                    ids = (fa, fb, fc)
                    kept, vv = n_f, d2
                    i0, i1, i2 = ids[j0], ids[j1], ids[j2]
                    w0, w1, w2 = u0, u1, u2
            if kept == 0:  # inside every face: the cores overlap
                out[:] = 0.0
                return 0.0, True, hint_a, hint_b
        # compact the simplex (indices increase, so rows move only toward the front)
        for i, (index, weight) in enumerate(((i0, w0), (i1, w1), (i2, w2))):
            if i < kept:
                if index != i:
                    for c in range(9):
                        simplex[i, c] = simplex[index, c]
                simplex[i, 9] = weight
        count = kept
        if vv <= CORE_CONTACT * CORE_CONTACT:
            out[:] = 0.0
            return 0.0, True, hint_a, hint_b
        v0 = v1 = v2 = 0.0
        for i in range(count):
            v0 += simplex[i, 9] * simplex[i, 0]
            v1 += simplex[i, 9] * simplex[i, 1]
            v2 += simplex[i, 9] * simplex[i, 2]
        vv = v0 * v0 + v1 * v1 + v2 * v2
    for c in range(6):
        out[c] = 0.0
        for i in range(count):
            out[c] += simplex[i, 9] * simplex[i, 3 + c]
    return math.sqrt(vv), converged, hint_a, hint_b


# --- 3x3 algebra (numba's @ calls BLAS, which costs about 1 µs on 3x3) -------------------
@_inlined
def _rotate(out, a, b):
    """out = a @ b for 3x3 (out must not alias a or b)."""
    for r in range(3):
        for c in range(3):
            out[r, c] = a[r, 0] * b[0, c] + a[r, 1] * b[1, c] + a[r, 2] * b[2, c]


# --- kinematics ------------------------------------------------------------------------
@_jit
def forward_kinematics(q, joints, joint_info):  # pragma: no cover - compiled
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
            s, c = math.sin(theta), math.cos(theta)
            t = 1.0 - c
            m[0, 0] = c + t * ux * ux
            m[0, 1] = t * ux * uy - s * uz
            m[0, 2] = t * ux * uz + s * uy
            m[1, 0] = t * ux * uy + s * uz
            m[1, 1] = c + t * uy * uy
            m[1, 2] = t * uy * uz - s * ux
            m[2, 0] = t * ux * uz - s * uy
            m[2, 1] = t * uy * uz + s * ux
            m[2, 2] = c + t * uz * uz
            _rotate(world[j], r, m)
    return world


@_inlined
def _point_jacobian(world, joint_info, joint, p0, p1, p2, out, row):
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
def _pose(world, joint, placement, out):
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


@_inlined
def _all_finite(values):
    for value in values.flat:
        if not math.isfinite(value):
            return False
    return True


# --- the step --------------------------------------------------------------------------
@_inlined
def _begin(q, joints, joint_info, ee, ee_joint, rows, out):
    """Status, FK and the EE pose and Jacobian into ``out``; returns the joint frames."""
    n = q.shape[0]
    out[OUT_STATUS, 0] = FOUND
    for portion in range(2):
        out[OUT_RECORDS + portion * RECORD_ROWS + SCALARS, SHAPE] = -1.0
    if not _all_finite(q) or not _all_finite(rows):
        out[OUT_STATUS, 0] = NOT_FINITE
    world = forward_kinematics(q, joints, joint_info)
    pose = np.empty((4, 3))
    _pose(world, ee_joint, ee, pose)
    for i in range(3):
        for c in range(3):
            out[OUT_EE_ROTATION + i, c] = pose[i, c]
        out[OUT_EE_POSITION, i] = pose[3, i]
    _point_jacobian(
        world, joint_info, ee_joint, pose[3, 0], pose[3, 1], pose[3, 2], out, OUT_EE_JACOBIAN
    )
    for i in range(n):
        if joint_info[ee_joint, ANCESTORS + i + 1] and not joint_info[i + 1, PRISMATIC]:
            for c in range(3):
                out[OUT_EE_JACOBIAN + 3 + c, i] = world[i + 1, 4, c]
    return world


@_inlined
def _broad_phase(world, groups, rows, obstacle_mesh):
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
            d0, d1, d2 = x0 - rows[k, 0], x1 - rows[k, 1], x2 - rows[k, 2]
            gap = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            bounds[g * count + k] = gap - groups[g, GROUP_RADIUS] - obstacle_radius[k]
    return bounds, obstacle_radius


@_inlined
def _load_obstacle(rows, obstacle_mesh, k, shape, rotation, position):
    """Obstacle k as a shape row, rotation and position; returns its first hint."""
    for c in range(3):
        position[c] = rows[k, c]
        for r in range(3):
            rotation[r, c] = rows[k, 3 + 3 * r + c]
    if obstacle_mesh[k] < 0:
        shape[KIND] = ELLIPSOID
        for c in range(3):
            shape[SIZE + c] = rows[k, TRUE_AXES + c]
    else:
        shape[KIND] = CONVEX
        shape[FIRST_VERTEX] = obstacle_mesh[k]
    return max(obstacle_mesh[k], 0)


@_inlined
def _sphere_gap(world, shapes, s, poses, posed, position, radius):
    """Poses shape s (once per call) and returns the gap between its bounding sphere
    and an obstacle's (centre ``position``, ``radius``)."""
    pose = poses[s]
    if not posed[s]:
        _pose(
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
def _write_record(out, row, column, distance, core, inflation, points, s, k):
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
def _exact_row(exact, s, k):
    """Row of ``exact`` that answers pair (s, k), or -1."""
    for e in range(exact.shape[0]):
        if exact[e, EXACT_SHAPE] == s and exact[e, EXACT_OBSTACLE] == k:
            return e
    return -1


@_inlined
def _write_exact(out, row, column, exact, e):
    """The record of pair row ``e`` of ``exact`` at ``out[row:row + 4, column:]``."""
    for c in range(3):
        out[row + ROBOT_POINT, column + c] = exact[e, EXACT_ROBOT_POINT + c]
        out[row + OBSTACLE_POINT, column + c] = exact[e, EXACT_OBSTACLE_POINT + c]
        out[row + NORMAL, column + c] = exact[e, EXACT_NORMAL + c]
    out[row + SCALARS, column + DISTANCE] = exact[e, EXACT_DISTANCE]
    out[row + SCALARS, column + SHAPE] = exact[e, EXACT_SHAPE]
    out[row + SCALARS, column + OBSTACLE] = exact[e, EXACT_OBSTACLE]


@_inlined
def _needs_exact(out, s, k, pose):
    """Status NEEDS_EXACT for pair (s, k), with the shape's world pose."""
    out[OUT_STATUS, 0] = NEEDS_EXACT
    out[OUT_STATUS, 1] = s
    out[OUT_STATUS, 2] = k
    for r in range(4):
        for c in range(3):
            out[OUT_POSE + r, c] = pose[r, c]


@_inlined
def _critical_jacobians(world, joint_info, shapes, out, best, influence):
    for portion in range(2):
        record = OUT_RECORDS + portion * RECORD_ROWS
        if best[portion] <= influence:
            s = int(out[record + SCALARS, SHAPE])
            _point_jacobian(
                world, joint_info, int(shapes[s, SHAPE_JOINT]),
                out[record + ROBOT_POINT, 0], out[record + ROBOT_POINT, 1],
                out[record + ROBOT_POINT, 2], out, OUT_POINT_JACOBIAN + 3 * portion,
            )  # fmt: skip
        else:
            out[record + SCALARS, SHAPE] = -1.0


@_jit
def evaluate(
    q, joints, joint_info, ee, ee_joint, shapes, groups, members, vertices, graph,
    rows, obstacle_mesh, obstacle_vertices, obstacle_graph, influence, exact,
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
    q, joints, joint_info, ee, ee_joint, shapes, groups, members, vertices, graph,
    rows, obstacle_mesh, obstacle_vertices, obstacle_graph, influence, exact,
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
            _point_jacobian(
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


drop_stale_cache(__file__, evaluate, (_layout,))
