"""The modulation of Eq 3-11, written once and compiled (numba).

Every public function of :mod:`rwoa.modulation` runs on the functions below (the rules
are in that package's docstring). They use scalar math, one obstacle at a time, and
take the obstacles as one ``(N, ROW_SIZE)`` float64 array, a row per obstacle in the
order of the product of Eq 10, in the layout of :mod:`rwoa._layout`. The numba
tooling is :mod:`rwoa._numba`.

The helpers are inlined into the entry points (``modulate_point`` for one point, the
others for arrays of points or values) and keep per-obstacle values in a
``(WORK_ROWS, N)`` scratch array, one column per obstacle.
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

# rows of the (WORK_ROWS, N) scratch array
GAMMA = 0  # Gamma_k with margin, clamped to GAMMA_MAX (Eq 5, 8)
NORMAL = 1  # rows 1:4, the unit normal (Eq 6)
WEIGHT = 4  # omega_k (Eq 9)
RADIAL = 5  # lambda_r (Eq 8)
TANGENTIAL = 6  # lambda_t (Eq 8)
APPROACHING = 7  # 1.0 where n_k^T (f - s) < 0, else 0.0 (tail effect, Eq 8)
_RATIO = 8  # scratch: the Eq 9 factors of one obstacle
WORK_ROWS = 9


# --- Eq 5-6 -----------------------------------------------------------------------------


@inlined
def _raise_odd(u: float, power: float) -> float:
    """``u^(2p-1)`` by multiplication (a float power costs far more)."""
    if power == 1.0:
        return u
    square = u * u
    raised = square
    for _ in range(int(power) - 2):
        raised = raised * square
    return u * raised


@inlined
def _sign(value: float) -> float:
    if value > 0.0:
        return 1.0
    if value < 0.0:
        return -1.0
    return 0.0


@inlined
def _gamma_and_normal(
    rows: np.ndarray, k: int, x0: float, x1: float, x2: float
) -> tuple[float, float, float, float]:
    """Eq 5-6 for obstacle ``k`` at x -> (Gamma, n): Gamma with margin, clamped to
    GAMMA_MAX, and the unit normal.

    Where the gradient under- or overflows it is recomputed in log scale; at the exact
    center it is the shortest margin-scaled axis, the first on ties.
    """
    d0 = x0 - rows[k, CENTER]
    d1 = x1 - rows[k, CENTER + 1]
    d2 = x2 - rows[k, CENTER + 2]
    inv0 = 1.0 / rows[k, SCALED_AXES]
    inv1 = 1.0 / rows[k, SCALED_AXES + 1]
    inv2 = 1.0 / rows[k, SCALED_AXES + 2]
    r00, r01, r02 = rows[k, ROTATION], rows[k, ROTATION + 1], rows[k, ROTATION + 2]
    r10, r11, r12 = rows[k, ROTATION + 3], rows[k, ROTATION + 4], rows[k, ROTATION + 5]
    r20, r21, r22 = rows[k, ROTATION + 6], rows[k, ROTATION + 7], rows[k, ROTATION + 8]
    # u = x~ / (eta a) = R^T (x - c) / (eta a), from x - c so that u = 0 at the center
    u0 = d0 * (r00 * inv0) + d1 * (r10 * inv0) + d2 * (r20 * inv0)
    u1 = d0 * (r01 * inv1) + d1 * (r11 * inv1) + d2 * (r21 * inv1)
    u2 = d0 * (r02 * inv2) + d1 * (r12 * inv2) + d2 * (r22 * inv2)
    p0 = rows[k, POWERS]
    p1 = rows[k, POWERS + 1]
    p2 = rows[k, POWERS + 2]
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
        return gamma, n0 / length, n1 / length, n2 / length
    # under- or overflow: log |d Gamma / d x~_j| = log(2 p / (eta a)) + (2p-1) log|u|
    a0, a1, a2 = rows[k, SCALED_AXES], rows[k, SCALED_AXES + 1], rows[k, SCALED_AXES + 2]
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
    return gamma, n0 / length, n1 / length, n2 / length


@inlined
def _geometry(rows: np.ndarray, x0: float, x1: float, x2: float, work: np.ndarray) -> int:
    """Eq 5-6 for every obstacle into ``work[GAMMA]`` and ``work[NORMAL:NORMAL + 3]``;
    returns the obstacle with the smallest Gamma (the first on ties; -1 for N = 0)."""
    deepest = -1
    smallest = np.inf
    for k in range(rows.shape[0]):
        gamma, n0, n1, n2 = _gamma_and_normal(rows, k, x0, x1, x2)
        work[GAMMA, k] = gamma
        work[NORMAL, k] = n0
        work[NORMAL + 1, k] = n1
        work[NORMAL + 2, k] = n2
        if gamma < smallest:
            smallest = gamma
            deepest = k
    return deepest


# --- Eq 9 -------------------------------------------------------------------------------


@inlined
def _eq9(work: np.ndarray, n: int) -> None:
    """Eq 9 outside every margin: ``omega_k = prod_{i != k} g_i / (g_k + g_i)`` with
    ``g = Gamma - 1 > 0``, into ``work[WEIGHT]``; one division per pair."""
    for k in range(n):
        work[WEIGHT, k] = 1.0
    for k in range(n):
        excess = work[GAMMA, k] - 1.0
        for i in range(k + 1, n):  # independent iterations: vectorized
            other = work[GAMMA, i] - 1.0
            scale = 1.0 / (excess + other)
            work[_RATIO, i] = other * scale
            work[WEIGHT, i] *= excess * scale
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
        work[WEIGHT, k] *= (p0 * p1) * (p2 * p3)


@inlined
def _weights(work: np.ndarray, n: int, deepest: int) -> bool:
    """Eq 9 from ``work[GAMMA]`` into ``work[WEIGHT]``: 1 for a single obstacle; on or
    inside a margin the ``deepest`` obstacle (-1 for none) gets 1, the others 0.
    Returns whether the point is on or inside a margin."""
    inside = deepest >= 0 and work[GAMMA, deepest] <= 1.0
    if n == 1:
        work[WEIGHT, 0] = 1.0
    elif inside:
        for k in range(n):
            work[WEIGHT, k] = 0.0
        work[WEIGHT, deepest] = 1.0
    else:
        _eq9(work, n)
    return inside


# --- Eq 11 ------------------------------------------------------------------------------


@inlined
def _shift(
    rows: np.ndarray, work: np.ndarray, x0: float, x1: float, x2: float
) -> tuple[float, float, float]:
    """Eq 11 at x: ``sum_k F_k (v_k + w_k x (x - c_k))`` with
    ``F_k = omega_k exp(-(max(Gamma_k, 1) - 1) / rho_k)``, as
    ``F v + (F w) x x - F (w x c)``. Exactly 0 when nothing moves."""
    moving = False
    fv0 = fv1 = fv2 = fw0 = fw1 = fw2 = fc0 = fc1 = fc2 = 0.0
    for k in range(rows.shape[0]):
        vx = rows[k, LINEAR_VELOCITY]
        vy = rows[k, LINEAR_VELOCITY + 1]
        vz = rows[k, LINEAR_VELOCITY + 2]
        wx = rows[k, ANGULAR_VELOCITY]
        wy = rows[k, ANGULAR_VELOCITY + 1]
        wz = rows[k, ANGULAR_VELOCITY + 2]
        if vx == 0.0 and vy == 0.0 and vz == 0.0 and wx == 0.0 and wy == 0.0 and wz == 0.0:
            continue
        moving = True
        excess = max(work[GAMMA, k], 1.0) - 1.0
        factor = work[WEIGHT, k] * math.exp(excess * (-1.0 / rows[k, SMOOTHING]))
        if factor == 0.0:
            continue
        cx, cy, cz = rows[k, CENTER], rows[k, CENTER + 1], rows[k, CENTER + 2]
        fv0 += factor * vx
        fv1 += factor * vy
        fv2 += factor * vz
        fw0 += factor * wx
        fw1 += factor * wy
        fw2 += factor * wz
        fc0 += factor * (wy * cz - wz * cy)
        fc1 += factor * (wz * cx - wx * cz)
        fc2 += factor * (wx * cy - wy * cx)
    if not moving:
        return 0.0, 0.0, 0.0
    return (
        fv0 + (fw1 * x2 - fw2 * x1) - fc0,
        fv1 + (fw2 * x0 - fw0 * x2) - fc1,
        fv2 + (fw0 * x1 - fw1 * x0) - fc2,
    )


# --- Eq 8, 10 ---------------------------------------------------------------------------


@inlined
def _eigenvalues(
    gamma: float, weight: float, reactivity: float, approaching: bool
) -> tuple[float, float]:
    """Eq 8 as in [14] -> (lambda_r, lambda_t): ``1 - a`` (``1`` when not approaching,
    the tail effect) and ``1 + a``, ``a = omega / max(Gamma, 1)^(1/sigma)``."""
    clamped = max(gamma, 1.0)
    if reactivity == 1.0:
        offset = weight / clamped
    else:
        offset = weight * clamped ** (-1.0 / reactivity)
    if approaching:
        return 1.0 - offset, 1.0 + offset
    return 1.0, 1.0 + offset


@inlined
def _modulate(
    rows: np.ndarray, work: np.ndarray, u0: float, u1: float, u2: float
) -> tuple[float, float, float]:
    """Eq 8, 10: ``M_1 (M_2 (... (M_N u)))`` with
    ``M_k v = lambda_t v + (lambda_r - lambda_t) (n . v) n``, the tail effect tested on
    ``u``; stores each M_k's eigenvalues (obstacles of weight 0, ``M_k = I``, skipped)."""
    v0, v1, v2 = u0, u1, u2
    for k in range(rows.shape[0] - 1, -1, -1):
        weight = work[WEIGHT, k]
        if weight == 0.0:
            continue
        n0, n1, n2 = work[NORMAL, k], work[NORMAL + 1, k], work[NORMAL + 2, k]
        approaching = n0 * u0 + n1 * u1 + n2 * u2 < 0.0
        radial, tangential = _eigenvalues(work[GAMMA, k], weight, rows[k, REACTIVITY], approaching)
        work[RADIAL, k] = radial
        work[TANGENTIAL, k] = tangential
        work[APPROACHING, k] = 1.0 if approaching else 0.0
        along = (radial - tangential) * (n0 * v0 + n1 * v1 + n2 * v2)
        v0 = tangential * v0 + along * n0
        v1 = tangential * v1 + along * n1
        v2 = tangential * v2 + along * n2
    return v0, v1, v2


# --- Eq 3 -------------------------------------------------------------------------------


@inlined
def _evaluate(
    x0: float,
    x1: float,
    x2: float,
    f0: float,
    f1: float,
    f2: float,
    rows: np.ndarray,
    escape_speed: float,
    work: np.ndarray,
) -> tuple[float, float, float, float, float, float, float, float, float]:
    """Eq 3 at one point, N >= 0 -> (velocity, shift, escape), 9 floats; every
    per-obstacle term in ``work``.

    Inside a margin the escape velocity ``delta max(|u|, escape_speed) n`` of the deepest
    obstacle is added, ``delta = 1 - Gamma^(1/sigma)``.
    """
    if not (
        math.isfinite(x0)
        and math.isfinite(x1)
        and math.isfinite(x2)
        and math.isfinite(f0)
        and math.isfinite(f1)
        and math.isfinite(f2)
    ):
        raise ValueError("x and f_x must be finite")
    deepest = _geometry(rows, x0, x1, x2, work)  # Eq 5-6
    inside = _weights(work, rows.shape[0], deepest)  # Eq 9
    s0, s1, s2 = _shift(rows, work, x0, x1, x2)  # Eq 11
    u0 = f0 - s0  # the velocity being modulated
    u1 = f1 - s1
    u2 = f2 - s2
    v0, v1, v2 = _modulate(rows, work, u0, u1, u2)  # Eq 8, 10
    v0 += s0
    v1 += s1
    v2 += s2
    e0 = e1 = e2 = 0.0
    if inside:  # the escape velocity
        depth = 1.0 - work[GAMMA, deepest] ** (1.0 / rows[deepest, REACTIVITY])
        speed = max(math.sqrt(u0 * u0 + u1 * u1 + u2 * u2), escape_speed)
        push = depth * speed
        e0 = push * work[NORMAL, deepest]
        e1 = push * work[NORMAL + 1, deepest]
        e2 = push * work[NORMAL + 2, deepest]
        v0 += e0
        v1 += e1
        v2 += e2
    return v0, v1, v2, s0, s1, s2, e0, e1, e2


# --- entry points -----------------------------------------------------------------------


@jit
def _modulate_rows(
    x: np.ndarray, f: np.ndarray, rows: np.ndarray, escape_speed: float, out: np.ndarray
) -> None:
    """Eq 3 at the rows of x (P, 3) with f (P, 3) into out (P, 3): the one compiled copy
    of Eq 3, shared by both velocity entry points."""
    work = np.empty((WORK_ROWS, rows.shape[0]))
    for p in range(x.shape[0]):
        v0, v1, v2, _, _, _, _, _, _ = _evaluate(
            x[p, 0], x[p, 1], x[p, 2], f[p, 0], f[p, 1], f[p, 2], rows, escape_speed, work
        )
        out[p, 0] = v0
        out[p, 1] = v1
        out[p, 2] = v2


@jit
def modulate_point(
    x: np.ndarray, f: np.ndarray, rows: np.ndarray, escape_speed: float
) -> np.ndarray:
    """Eq 3 at one point: x (3,) [m], f (3,) [m/s], rows (N, ROW_SIZE) -> (3,) [m/s].

    Raises ValueError when x or f is not finite.
    """
    out = np.empty(3)
    _modulate_rows(x.reshape(1, 3), f.reshape(1, 3), rows, escape_speed, out.reshape(1, 3))
    return out


@jit
def modulate_points(
    x: np.ndarray, f: np.ndarray, rows: np.ndarray, escape_speed: float
) -> np.ndarray:
    """Eq 3 at P points: x (P, 3) [m], f (P, 3) [m/s], rows (N, ROW_SIZE) -> (P, 3).

    Raises ValueError when x or f is not finite.
    """
    out = np.empty((x.shape[0], 3))
    _modulate_rows(x, f, rows, escape_speed, out)
    return out


@jit
def terms(
    x: np.ndarray, f: np.ndarray, rows: np.ndarray, escape_speed: float
) -> tuple[np.ndarray, np.ndarray]:
    """Every term of Eq 3 at one point, N >= 1 -> (work (WORK_ROWS, N), vectors (3, 3)):
    the per-obstacle terms in the rows GAMMA ... APPROACHING, and the rows velocity,
    shift, escape. The obstacles that ``modulate_point`` skips (weight 0, M_k = I) get
    their eigenvalues here, from the same Eq 8."""
    work = np.empty((WORK_ROWS, rows.shape[0]))
    work[RADIAL:, :] = np.nan
    v0, v1, v2, s0, s1, s2, e0, e1, e2 = _evaluate(
        x[0], x[1], x[2], f[0], f[1], f[2], rows, escape_speed, work
    )
    u0, u1, u2 = f[0] - s0, f[1] - s1, f[2] - s2
    for k in range(rows.shape[0]):
        if work[WEIGHT, k] == 0.0:
            n0, n1, n2 = work[NORMAL, k], work[NORMAL + 1, k], work[NORMAL + 2, k]
            approaching = n0 * u0 + n1 * u1 + n2 * u2 < 0.0
            radial, tangential = _eigenvalues(work[GAMMA, k], 0.0, rows[k, REACTIVITY], approaching)
            work[RADIAL, k] = radial
            work[TANGENTIAL, k] = tangential
            work[APPROACHING, k] = 1.0 if approaching else 0.0
    vectors = np.empty((3, 3))
    vectors[0, 0], vectors[0, 1], vectors[0, 2] = v0, v1, v2
    vectors[1, 0], vectors[1, 1], vectors[1, 2] = s0, s1, s2
    vectors[2, 0], vectors[2, 1], vectors[2, 2] = e0, e1, e2
    return work, vectors


@jit
def shifts(x: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Eq 11 at P points x (P, 3), N >= 1 -> (P, 3) [m/s]."""
    out = np.empty((x.shape[0], 3))
    work = np.empty((WORK_ROWS, rows.shape[0]))
    for p in range(x.shape[0]):
        deepest = _geometry(rows, x[p, 0], x[p, 1], x[p, 2], work)
        _weights(work, rows.shape[0], deepest)
        out[p, 0], out[p, 1], out[p, 2] = _shift(rows, work, x[p, 0], x[p, 1], x[p, 2])
    return out


@jit
def weights(gammas: np.ndarray) -> np.ndarray:
    """Eq 9 for each row of ``gammas`` (P, N), N >= 1, values >= 0 -> (P, N)."""
    count, n = gammas.shape
    out = np.empty((count, n))
    work = np.empty((WORK_ROWS, n))
    for p in range(count):
        deepest = 0
        for k in range(n):
            work[GAMMA, k] = min(gammas[p, k], GAMMA_MAX)
            if work[GAMMA, k] < work[GAMMA, deepest]:
                deepest = k
        _weights(work, n, deepest)
        for k in range(n):
            out[p, k] = work[WEIGHT, k]
    return out


@jit
def eigenvalues(
    gamma: np.ndarray, weight: np.ndarray, reactivity: np.ndarray, approaching: np.ndarray
) -> np.ndarray:
    """Eq 8 for flat arrays of equal length (M,) -> (2, M): lambda_r, lambda_t."""
    out = np.empty((2, gamma.shape[0]))
    for m in range(gamma.shape[0]):
        out[0, m], out[1, m] = _eigenvalues(gamma[m], weight[m], reactivity[m], approaching[m])
    return out


drop_stale_cache(__file__, modulate_point, (_layout,))
