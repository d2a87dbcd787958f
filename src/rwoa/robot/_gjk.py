"""Compiled (numba) GJK distance between two convex shapes (Gilbert-Johnson-Keerthi 1988,
with the closest-point-on-simplex tests of Ericson, *Real-Time Collision Detection*,
2005, ch. 5), and the support mappings of the shape kinds of :mod:`rwoa.robot._kernel_layout`.

GJK works on a shape's *core*: a point for a sphere, a segment for a capsule, the shape
itself for cylinders, boxes, ellipsoids and convex hulls. A sphere or capsule is its core
grown by its radius (``INFLATION``), so its signed distance is the core's distance minus
the radius, exact also in penetration as long as the core itself stays outside. GJK
stops when the duality gap ``|v| - v.w/|v|`` (an upper bound on the distance error) is
below ``GJK_TOLERANCE``, as the coal queries are configured
(:func:`rwoa.robot.shapes.configure_request`).

Convex hulls carry their vertex adjacency (:func:`rwoa.robot.shapes.hull_of`): the
support point is found by hill climbing on the hull's edge graph from the last support
vertex (a vertex no neighbour beats is a global maximum of a linear function on a convex
polytope). ``graph[v]:graph[v + 1]`` are the positions in ``graph`` of vertex v's
neighbours (CSR offsets into the array itself, then global neighbour indices).
"""

from __future__ import annotations

import math

import numpy as np

from rwoa._numba import drop_stale_cache
from rwoa._numba import inlined as _inlined
from rwoa._numba import jit as _jit
from rwoa.robot import _kernel_layout
from rwoa.robot._kernel_layout import (
    BOX,
    CAPSULE,
    CONVEX,
    CYLINDER,
    ELLIPSOID,
    FIRST_VERTEX,
    HALF_LENGTH,
    KIND,
    SIZE,
)

GJK_TOLERANCE = 1e-9  # [m] duality gap at which GJK stops (as the coal path's)
GJK_MAX_ITERATIONS = 200
CORE_CONTACT = 1e-9  # [m] a core this close to an obstacle is treated as overlapping


# --- support mappings ----------------------------------------------------------------
# The helpers below take scalars, not arrays: numba passes an array to a function with
# reference counting (atomic operations), which cost more than the arithmetic here.
@_inlined
def _climb(
    vertices: np.ndarray, graph: np.ndarray, first: int, start: int,
    d0: float, d1: float, d2: float,
) -> int:  # fmt: skip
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
def _local_support(
    kind: int, half_length: float, size0: float, size1: float, size2: float,
    l0: float, l1: float, l2: float,
) -> tuple[float, float, float]:  # fmt: skip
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
def _segment(
    ax: float, ay: float, az: float, bx: float, by: float, bz: float
) -> tuple[int, int, int, float, float, float]:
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
def _triangle(
    ax: float, ay: float, az: float, bx: float, by: float, bz: float,
    cx: float, cy: float, cz: float,
) -> tuple[int, int, int, int, float, float, float, float]:  # fmt: skip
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
    shape_a: np.ndarray, rotation_a: np.ndarray, position_a: np.ndarray,
    vertices_a: np.ndarray, graph_a: np.ndarray, hint_a: int,
    shape_b: np.ndarray, rotation_b: np.ndarray, position_b: np.ndarray,
    vertices_b: np.ndarray, graph_b: np.ndarray, hint_b: int,
    out: np.ndarray, simplex: np.ndarray,
) -> tuple[float, bool, int, int]:  # pragma: no cover - compiled  # fmt: skip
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


drop_stale_cache(__file__, gjk, (_kernel_layout,))
