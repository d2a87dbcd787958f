"""Compiled (numba) kernels of the DS modulation at points (paper Eq 3, 5-6, 8-11).

They implement the rules of :mod:`rwoa.modulation` (see its docstring) with scalar math,
one obstacle at a time, and agree with its vectorized numpy reference to rounding
(``tests/test_modulation.py``). The numba tooling is :mod:`rwoa._numba`.

Every kernel takes the obstacles as one ``(N, ROW_SIZE)`` float64 array, a row per
obstacle in the order of the product of Eq 10, in the layout of :mod:`rwoa._layout`.
"""

from __future__ import annotations

import math

import numpy as np

from rwoa import _layout
from rwoa._layout import (
    ANGULAR_VELOCITY,
    CENTER,
    LINEAR_VELOCITY,
    POWERS,
    REACTIVITY,
    ROTATION,
    SCALED_AXES,
    SMOOTHING,
)
from rwoa._numba import drop_stale_cache, inlined, jit

GAMMA_MAX = 1e250  # Gamma is clamped here far away so that Eq 9 never meets inf / inf
_NORMAL_MIN = 1e-150  # unnormalized normals outside (_NORMAL_MIN, _NORMAL_MAX) are
_NORMAL_MAX = 1e150  # recomputed in log scale (or are the shortest axis at a center)

# rows of the (_WORK_ROWS, N) scratch array, one column per obstacle
_GAMMA = 0
_NORMAL = 1  # rows 1:4, the unit normal
_WEIGHT = 4
_RATIO = 5  # Eq 9 factors of one obstacle
_WORK_ROWS = 6


@inlined
def _obstacle_geometry(params, k, x0, x1, x2, work):
    """Eq 5-6 for obstacle ``k`` at x: stores Gamma (margin-scaled, clamped to GAMMA_MAX)
    and the unit normal in ``work[:, k]``; returns Gamma."""
    d0 = x0 - params[k, CENTER]
    d1 = x1 - params[k, CENTER + 1]
    d2 = x2 - params[k, CENTER + 2]
    inv0 = 1.0 / params[k, SCALED_AXES]
    inv1 = 1.0 / params[k, SCALED_AXES + 1]
    inv2 = 1.0 / params[k, SCALED_AXES + 2]
    r00, r01, r02 = params[k, ROTATION], params[k, ROTATION + 1], params[k, ROTATION + 2]
    r10, r11, r12 = params[k, ROTATION + 3], params[k, ROTATION + 4], params[k, ROTATION + 5]
    r20, r21, r22 = params[k, ROTATION + 6], params[k, ROTATION + 7], params[k, ROTATION + 8]
    # u = x~ / (eta a) = R^T (x - c) / (eta a), from x - c so that u = 0 at the center
    u0 = d0 * (r00 * inv0) + d1 * (r10 * inv0) + d2 * (r20 * inv0)
    u1 = d0 * (r01 * inv1) + d1 * (r11 * inv1) + d2 * (r21 * inv1)
    u2 = d0 * (r02 * inv2) + d1 * (r12 * inv2) + d2 * (r22 * inv2)
    p0 = params[k, POWERS]
    p1 = params[k, POWERS + 1]
    p2 = params[k, POWERS + 2]
    s0 = _raise_odd(u0, p0)  # u^(2p-1)
    s1 = _raise_odd(u1, p1)
    s2 = _raise_odd(u2, p2)
    gamma = min(s0 * u0 + s1 * u1 + s2 * u2, GAMMA_MAX)
    # Eq 6: R diag(2 p / (eta a)) u^(2p-1)
    c0 = (2.0 * p0) * inv0
    c1 = (2.0 * p1) * inv1
    c2 = (2.0 * p2) * inv2
    n0 = (r00 * c0) * s0 + (r01 * c1) * s1 + (r02 * c2) * s2
    n1 = (r10 * c0) * s0 + (r11 * c1) * s1 + (r12 * c2) * s2
    n2 = (r20 * c0) * s0 + (r21 * c1) * s1 + (r22 * c2) * s2
    length = math.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
    if length > _NORMAL_MIN and length < _NORMAL_MAX:
        n0 /= length
        n1 /= length
        n2 /= length
    else:  # under- or overflow: log |d Gamma / d x~_j| = log(2 p / (eta a)) + (2p-1) log|u|
        a0, a1, a2 = params[k, SCALED_AXES], params[k, SCALED_AXES + 1], params[k, SCALED_AXES + 2]
        g0 = math.log(2.0 * p0 / a0) + (2.0 * p0 - 1.0) * math.log(abs(u0))
        g1 = math.log(2.0 * p1 / a1) + (2.0 * p1 - 1.0) * math.log(abs(u1))
        g2 = math.log(2.0 * p2 / a2) + (2.0 * p2 - 1.0) * math.log(abs(u2))
        top = max(g0, g1, g2)
        if math.isfinite(top):
            l0 = _sign(u0) * math.exp(g0 - top)
            l1 = _sign(u1) * math.exp(g1 - top)
            l2 = _sign(u2) * math.exp(g2 - top)
        else:  # at the center: the shortest margin-scaled axis, the first on ties
            l0 = l1 = l2 = 0.0
            if a0 <= a1 and a0 <= a2:
                l0 = 1.0
            elif a1 <= a2:
                l1 = 1.0
            else:
                l2 = 1.0
        n0 = r00 * l0 + r01 * l1 + r02 * l2
        n1 = r10 * l0 + r11 * l1 + r12 * l2
        n2 = r20 * l0 + r21 * l1 + r22 * l2
        length = math.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
        n0 /= length
        n1 /= length
        n2 /= length
    work[_GAMMA, k] = gamma
    work[_NORMAL, k] = n0
    work[_NORMAL + 1, k] = n1
    work[_NORMAL + 2, k] = n2
    return gamma


@inlined
def _raise_odd(u, power):
    """``u^(2p-1)`` by multiplication, as the reference does."""
    if power == 1.0:
        return u
    square = u * u
    raised = square
    for _ in range(int(power) - 2):
        raised = raised * square
    return u * raised


@inlined
def _sign(value):
    if value > 0.0:
        return 1.0
    if value < 0.0:
        return -1.0
    return 0.0


@inlined
def _eq9(work, n):
    """Eq 9 outside every margin: ``omega_k = prod_{i != k} g_i / (g_k + g_i)`` with
    ``g = Gamma - 1 > 0``, into ``work[_WEIGHT]``; one division per pair."""
    for k in range(n):
        work[_WEIGHT, k] = 1.0
    for k in range(n):
        excess = work[_GAMMA, k] - 1.0
        for i in range(k + 1, n):  # independent iterations: vectorized
            other = work[_GAMMA, i] - 1.0
            scale = 1.0 / (excess + other)
            work[_RATIO, i] = other * scale
            work[_WEIGHT, i] *= excess * scale
        # the product of the factors i > k in four chains (a single chain waits on
        # every multiplication); all factors are in (0, 1), so nothing overflows
        p0 = p1 = p2 = p3 = 1.0
        i = k + 1
        while i + 3 < n:
            p0 *= work[_RATIO, i]
            p1 *= work[_RATIO, i + 1]
            p2 *= work[_RATIO, i + 2]
            p3 *= work[_RATIO, i + 3]
            i += 4
        while i < n:
            p0 *= work[_RATIO, i]
            i += 1
        work[_WEIGHT, k] *= (p0 * p1) * (p2 * p3)


@inlined
def _velocity(x0, x1, x2, f0, f1, f2, params, escape_speed, work):
    """Eq 3 at one point -> (3 floats). ``work``: (_WORK_ROWS, N) scratch."""
    n = params.shape[0]
    if not (
        math.isfinite(x0)
        and math.isfinite(x1)
        and math.isfinite(x2)
        and math.isfinite(f0)
        and math.isfinite(f1)
        and math.isfinite(f2)
    ):
        raise ValueError("x and f_x must be finite")
    # Eq 5-6
    deepest = -1
    smallest = np.inf
    any_moving = False
    for k in range(n):
        gamma = _obstacle_geometry(params, k, x0, x1, x2, work)
        if gamma < smallest:
            smallest = gamma
            deepest = k
        for j in range(LINEAR_VELOCITY, ANGULAR_VELOCITY + 3):
            if params[k, j] != 0.0:
                any_moving = True
    inside = smallest <= 1.0
    # Eq 9; on or inside a margin the deepest obstacle (first on ties) gets 1, the others 0
    if n == 1:
        work[_WEIGHT, 0] = 1.0
    elif inside:
        for k in range(n):
            work[_WEIGHT, k] = 0.0
        work[_WEIGHT, deepest] = 1.0
    else:
        _eq9(work, n)
    # Eq 11: s = F v + (F w) x x - F (w x c), F_k = omega_k exp(-(max(Gamma_k, 1) - 1) / rho_k)
    s0 = s1 = s2 = 0.0
    if any_moving:
        fv0 = fv1 = fv2 = fw0 = fw1 = fw2 = fc0 = fc1 = fc2 = 0.0
        for k in range(n):
            vx = params[k, LINEAR_VELOCITY]
            vy = params[k, LINEAR_VELOCITY + 1]
            vz = params[k, LINEAR_VELOCITY + 2]
            wx = params[k, ANGULAR_VELOCITY]
            wy = params[k, ANGULAR_VELOCITY + 1]
            wz = params[k, ANGULAR_VELOCITY + 2]
            if vx == 0.0 and vy == 0.0 and vz == 0.0 and wx == 0.0 and wy == 0.0 and wz == 0.0:
                continue
            excess = max(work[_GAMMA, k], 1.0) - 1.0
            factor = work[_WEIGHT, k] * math.exp(excess * (-1.0 / params[k, SMOOTHING]))
            if factor == 0.0:
                continue
            cx, cy, cz = params[k, CENTER], params[k, CENTER + 1], params[k, CENTER + 2]
            fv0 += factor * vx
            fv1 += factor * vy
            fv2 += factor * vz
            fw0 += factor * wx
            fw1 += factor * wy
            fw2 += factor * wz
            fc0 += factor * (wy * cz - wz * cy)
            fc1 += factor * (wz * cx - wx * cz)
            fc2 += factor * (wx * cy - wy * cx)
        s0 = fv0 + (fw1 * x2 - fw2 * x1) - fc0
        s1 = fv1 + (fw2 * x0 - fw0 * x2) - fc1
        s2 = fv2 + (fw0 * x1 - fw1 * x0) - fc2
    u0 = f0 - s0  # the velocity being modulated
    u1 = f1 - s1
    u2 = f2 - s2
    # Eq 8, 10: M_1 (M_2 (... (M_N u))), M_k v = lambda_t v + (lambda_r - lambda_t) (n . v) n
    v0, v1, v2 = u0, u1, u2
    for k in range(n - 1, -1, -1):
        weight = work[_WEIGHT, k]
        if weight == 0.0:  # M_k = I
            continue
        n0, n1, n2 = work[_NORMAL, k], work[_NORMAL + 1, k], work[_NORMAL + 2, k]
        clamped = max(work[_GAMMA, k], 1.0)
        reactivity = params[k, REACTIVITY]
        if reactivity == 1.0:
            offset = weight / clamped  # a of Eq 8
        else:
            offset = weight * clamped ** (-1.0 / reactivity)
        tangential = 1.0 + offset
        if n0 * u0 + n1 * u1 + n2 * u2 < 0.0:  # approaching: lambda_r = 1 - a
            coefficient = (1.0 - offset) - tangential
        else:  # tail effect: lambda_r = 1
            coefficient = 1.0 - tangential
        along = coefficient * (n0 * v0 + n1 * v1 + n2 * v2)
        v0 = tangential * v0 + along * n0
        v1 = tangential * v1 + along * n1
        v2 = tangential * v2 + along * n2
    v0 += s0
    v1 += s1
    v2 += s2
    if inside:  # escape velocity delta max(|u|, escape_speed) n of the deepest obstacle
        depth = 1.0 - work[_GAMMA, deepest] ** (1.0 / params[deepest, REACTIVITY])
        speed = max(math.sqrt(u0 * u0 + u1 * u1 + u2 * u2), escape_speed)
        push = depth * speed
        v0 += push * work[_NORMAL, deepest]
        v1 += push * work[_NORMAL + 1, deepest]
        v2 += push * work[_NORMAL + 2, deepest]
    return v0, v1, v2


@jit
def _modulate_rows(x, f, params, escape_speed, out):
    """Eq 3 at the rows of x (P, 3) with f (P, 3) into out (P, 3): the one compiled copy
    of the math, shared by both entry points."""
    work = np.empty((_WORK_ROWS, params.shape[0]))
    for p in range(x.shape[0]):
        v0, v1, v2 = _velocity(
            x[p, 0], x[p, 1], x[p, 2], f[p, 0], f[p, 1], f[p, 2], params, escape_speed, work
        )
        out[p, 0] = v0
        out[p, 1] = v1
        out[p, 2] = v2


@jit
def modulate_point(x, f, params, escape_speed):
    """Eq 3 at one point: x (3,) [m], f (3,) [m/s], params (N, ROW_SIZE) -> (3,) [m/s].

    Raises ValueError when x or f is not finite.
    """
    out = np.empty(3)
    _modulate_rows(x.reshape(1, 3), f.reshape(1, 3), params, escape_speed, out.reshape(1, 3))
    return out


@jit
def modulate_points(x, f, params, escape_speed):
    """Eq 3 at P points: x (P, 3) [m], f (P, 3) [m/s], params (N, ROW_SIZE) -> (P, 3).

    Raises ValueError when x or f is not finite.
    """
    out = np.empty((x.shape[0], 3))
    _modulate_rows(x, f, params, escape_speed, out)
    return out


drop_stale_cache(__file__, modulate_point, (_layout,))
