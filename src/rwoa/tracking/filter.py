"""Constant-velocity Kalman filters: the pure math behind :mod:`rwoa.tracking.tracker`.

One filter shape for both halves of a track: a 6-D state ``[p (3,); v (3,)]`` whose
``p`` is the position [m] (or, for the orientation, the world-frame rotation error
[rad] of an error-state filter) and ``v`` its rate [m/s] (or the angular velocity
[rad/s]). The motion model is white-noise acceleration (the standard discrete
constant-velocity model):

    x(t + h) = F x(t),  F = [[I, h I], [0, I]],
    Q(h) = s^2 [[h^3/3 I, h^2/2 I], [h^2/2 I, h I]],   s: acceleration noise density.

Measurements are ``z = H x + e``, ``e ~ N(0, R)``, with ``H = [I 0]`` (pose only) or
``H = I`` (pose and rate): ``H`` is the first ``k`` rows of ``I (6, 6)``, ``k`` the size
of the innovation. Shapes are written beside the arrays.

The ``*_into`` functions are the arithmetic, in loops over small arrays that numba
compiles (one source: the tracker's kernels, :mod:`rwoa.tracking._kernels`, call these
compiled functions); :func:`predict`, :func:`update` and :func:`initial` call them on
:class:`Gaussian` s. The brute-force numpy version they are tested against (``F P F^T``
with matrix products, ``np.linalg.solve``, ``np.linalg.eigvalsh``) is
``tests/tracking_reference.py``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from rwoa._numba import inlined


class Gaussian(NamedTuple):
    """A state estimate: ``mean`` (6,) and ``covariance`` (6, 6)."""

    mean: np.ndarray
    covariance: np.ndarray


@inlined
def process_noise_into(
    h: float, acceleration_noise: float, out: np.ndarray
) -> None:  # pragma: no cover - compiled
    """``Q(h)`` (6, 6) into ``out``, of white acceleration of density
    ``acceleration_noise`` [unit/s^2 per sqrt(Hz)]; a negative step uses ``|h|`` (noise
    never shrinks)."""
    h = abs(h)
    s2 = acceleration_noise * acceleration_noise
    position, cross, rate = s2 * h**3 / 3.0, s2 * h**2 / 2.0, s2 * h
    out[:, :] = 0.0
    for i in range(3):
        out[i, i] = position
        out[i, i + 3] = out[i + 3, i] = cross
        out[i + 3, i + 3] = rate


@inlined
def predict_into(
    mean: np.ndarray,
    covariance: np.ndarray,
    h: float,
    acceleration_noise: float,
    mean_out: np.ndarray,
    covariance_out: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """The estimate ``h`` [s] later (or earlier, for ``h < 0``: the mean goes back, the
    covariance still grows): ``F x`` into ``mean_out`` (6,) and ``(F P) F^T + Q(h)``,
    symmetrized, into ``covariance_out`` (6, 6). The outputs may not alias the inputs.

    ``F P`` adds ``h`` times row ``i + 3`` to rows ``i < 3``, ``(F P) F^T`` ``h`` times
    column ``j + 3`` to columns ``j < 3``: element by element, block by block (3, 3),
    without a temporary.
    """
    s2 = acceleration_noise * acceleration_noise
    g = abs(h)  # noise never shrinks
    position, cross, rate = s2 * g**3 / 3.0, s2 * g**2 / 2.0, s2 * g
    # the blocks' loops hold no branches: numba then prunes the reference counts of an
    # inlined call's arrays, which a branch inside it keeps (measured with 9 arrays: 73 ns
    # a call with a branch, 8 ns without)
    for i in range(3):
        for j in range(3):
            u, v = i + 3, j + 3
            fp = covariance[i, j] + h * covariance[u, j]  # (F P)[i, j]
            covariance_out[i, j] = fp + h * (covariance[i, v] + h * covariance[u, v])
            covariance_out[i, v] = covariance[i, v] + h * covariance[u, v]
            covariance_out[u, j] = covariance[u, j] + h * covariance[u, v]
            covariance_out[u, v] = covariance[u, v]
        covariance_out[i, i] += position
        covariance_out[i, i + 3] += cross
        covariance_out[i + 3, i] += cross
        covariance_out[i + 3, i + 3] += rate
    _symmetrize(covariance_out)
    for i in range(3):
        mean_out[i] = mean[i] + h * mean[i + 3]
        mean_out[i + 3] = mean[i + 3]


@inlined
def update_into(
    mean: np.ndarray,
    covariance: np.ndarray,
    innovation: np.ndarray,
    noise: np.ndarray,
    mean_out: np.ndarray,
    covariance_out: np.ndarray,
    work: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """The Kalman update for an innovation ``z - H x`` (k,) with noise ``R`` (k, k),
    ``k = 3`` (pose only) or ``6`` (pose and rate), into ``mean_out`` (6,) and
    ``covariance_out`` (6, 6) (which may not alias the inputs); ``work`` (3, 6, 6) is
    overwritten (no allocation in the control cycle).

    ``S = H P H^T + R``, ``K = P H^T S^-1`` (by Gaussian elimination with partial
    pivoting, as ``np.linalg.solve``), the Joseph form
    ``(I - K H) P (I - K H)^T + K R K^T`` so that the covariance stays symmetric positive
    semi-definite (its upper triangle, mirrored). ``I - K H`` is ``I`` less ``K`` in its
    first ``k`` columns.
    """
    k = innovation.shape[0]
    # work[_S, :k, :k] = H P H^T + R, work[_GAIN, :k] = K^T = S^-1 H P; indexed in place
    # rather than through views of work (each view is a reference count taken and
    # dropped, which numba does not always prune: 20 % of the fusion once)
    for i in range(k):
        for j in range(k):
            work[_S, i, j] = covariance[i, j] + noise[i, j]
        for j in range(6):
            work[_GAIN, i, j] = covariance[i, j]
    _solve_in_place(work, k)
    for i in range(6):
        value = mean[i]
        for j in range(k):
            value += work[_GAIN, j, i] * innovation[j]
        mean_out[i] = value
    # work[_S] = A P for A = I - K H (S is spent), work[_KR, :, :k] = K R. The sums run
    # over m in the outer loop and over the independent outputs j in the inner one, each
    # output's sum in the order of a dot product's.
    for i in range(6):
        for j in range(6):  # A P = P - K P[:k]
            work[_S, i, j] = covariance[i, j]
        for m in range(k):
            factor = work[_GAIN, m, i]
            for j in range(6):
                work[_S, i, j] -= factor * covariance[m, j]
        for j in range(k):
            work[_KR, i, j] = 0.0
        for m in range(k):
            factor = work[_GAIN, m, i]
            for j in range(k):
                work[_KR, i, j] += factor * noise[m, j]
    for i in range(6):  # the upper triangle, mirrored: the result is symmetric
        for j in range(i, 6):  # A P A^T = A P - (A P)[:, :k] K^T
            covariance_out[i, j] = work[_S, i, j]
        for m in range(k):
            factor = work[_S, i, m]
            for j in range(i, 6):
                covariance_out[i, j] -= factor * work[_GAIN, m, j]
        for m in range(k):  # + K R K^T
            factor = work[_KR, i, m]
            for j in range(i, 6):
                covariance_out[i, j] += factor * work[_GAIN, m, j]
        for j in range(i):
            covariance_out[i, j] = covariance_out[j, i]


_S, _GAIN, _KR = 0, 1, 2  # update_into's work matrices


@inlined
def initial_into(
    pose: np.ndarray,
    pose_covariance: np.ndarray,
    rate: np.ndarray,
    rate_sigma: float,
    mean_out: np.ndarray,
    covariance_out: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """A first estimate from one measurement: ``pose`` (3,) with ``pose_covariance``
    (3, 3), and a rate (3,) known to ``rate_sigma`` per axis, into ``mean_out`` (6,) and
    ``covariance_out`` (6, 6)."""
    covariance_out[:, :] = 0.0
    for i in range(3):
        mean_out[i] = pose[i]
        mean_out[i + 3] = rate[i]
        for j in range(3):
            covariance_out[i, j] = pose_covariance[i, j]
        covariance_out[i + 3, i + 3] = rate_sigma * rate_sigma


@inlined
def largest_sigma(covariance: np.ndarray) -> float:  # pragma: no cover - compiled
    """Square root of the largest eigenvalue of the symmetric (3, 3) block
    ``covariance[:3, :3]`` [unit] (0 if it is negative).

    The closed form of a symmetric 3x3 matrix's eigenvalues (Smith 1961): with
    ``q = tr / 3``, ``p = |A - q I|_F / sqrt(6)`` and ``r = det((A - q I) / p) / 2``, the
    largest is ``q + 2 p cos(acos(r) / 3)``; it is accurate to a few units in the last
    place of ``|A|``, also for the nearly isotropic covariances a track has (``p -> 0``).
    """
    a00, a11, a22 = covariance[0, 0], covariance[1, 1], covariance[2, 2]
    a01, a02, a12 = covariance[0, 1], covariance[0, 2], covariance[1, 2]
    off = a01 * a01 + a02 * a02 + a12 * a12
    if off == 0.0:
        largest = max(a00, a11, a22)
    else:
        q = (a00 + a11 + a22) / 3.0
        b00, b11, b22 = a00 - q, a11 - q, a22 - q
        p = math.sqrt((b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * off) / 6.0)
        b00, b11, b22, b01, b02, b12 = b00 / p, b11 / p, b22 / p, a01 / p, a02 / p, a12 / p
        determinant = (
            b00 * (b11 * b22 - b12 * b12)
            - b01 * (b01 * b22 - b12 * b02)
            + b02 * (b01 * b12 - b11 * b02)
        )
        r = min(max(0.5 * determinant, -1.0), 1.0)
        largest = q + 2.0 * p * math.cos(math.acos(r) / 3.0)
    return math.sqrt(max(largest, 0.0))


@inlined
def _symmetrize(matrix: np.ndarray) -> None:  # pragma: no cover - compiled
    """``matrix`` (n, n) <- ``(matrix + matrix^T) / 2``, in place."""
    n = matrix.shape[0]
    for i in range(n):
        for j in range(i + 1, n):
            value = 0.5 * (matrix[i, j] + matrix[j, i])
            matrix[i, j] = matrix[j, i] = value


@inlined
def _solve_in_place(work: np.ndarray, k: int) -> None:  # pragma: no cover - compiled
    """``work[_GAIN, :k]`` (k, 6) <- ``S^-1 work[_GAIN, :k]`` for the non-singular
    ``S = work[_S, :k, :k]``, by Gaussian elimination with partial pivoting (S is
    overwritten)."""
    a, b = _S, _GAIN
    for column in range(k):
        pivot = column
        for row in range(column + 1, k):
            if abs(work[a, row, column]) > abs(work[a, pivot, column]):
                pivot = row
        if pivot != column:
            for j in range(k):
                work[a, column, j], work[a, pivot, j] = work[a, pivot, j], work[a, column, j]
            for j in range(6):
                work[b, column, j], work[b, pivot, j] = work[b, pivot, j], work[b, column, j]
        reciprocal = 1.0 / work[a, column, column]  # as LAPACK's dgetf2 scales the column
        for row in range(column + 1, k):
            factor = work[a, row, column] * reciprocal
            for j in range(column, k):
                work[a, row, j] -= factor * work[a, column, j]
            for j in range(6):
                work[b, row, j] -= factor * work[b, column, j]
    for column in range(k - 1, -1, -1):
        for i in range(column + 1, k):
            factor = work[a, column, i]
            for j in range(6):
                work[b, column, j] -= factor * work[b, i, j]
        reciprocal = 1.0 / work[a, column, column]
        for j in range(6):
            work[b, column, j] *= reciprocal


def transition(h: float) -> np.ndarray:
    """``F`` (6, 6) of a step of ``h`` [s]."""
    matrix = np.eye(6)
    matrix[:3, 3:] = h * np.eye(3)
    return matrix


def process_noise(h: float, acceleration_noise: float) -> np.ndarray:
    """``Q(h)`` (6, 6) of white acceleration of density ``acceleration_noise`` [unit/s^2
    per sqrt(Hz)]; ``h >= 0`` [s] (a negative step uses ``|h|``: noise never shrinks)."""
    noise = np.empty((6, 6))
    process_noise_into(float(h), float(acceleration_noise), noise)
    return noise


def predict(state: Gaussian, h: float, acceleration_noise: float) -> Gaussian:
    """The estimate ``h`` [s] later (or earlier, for ``h < 0``: the mean goes back, the
    covariance still grows)."""
    mean, covariance = np.empty(6), np.empty((6, 6))
    predict_into(
        _float64(state.mean), _float64(state.covariance), float(h), float(acceleration_noise),
        mean, covariance,
    )  # fmt: skip
    return Gaussian(mean, covariance)


def update(state: Gaussian, innovation: np.ndarray, noise: np.ndarray, with_rate: bool) -> Gaussian:
    """The Kalman update for an innovation ``z - H x`` (3,) or (6,) with noise ``R``
    (3, 3) or (6, 6); ``with_rate`` selects ``H = I`` (pose and rate) over ``[I 0]``
    (Joseph form, so that the covariance stays symmetric positive semi-definite)."""
    k = 6 if with_rate else 3
    innovation, noise = _float64(innovation), _float64(noise)
    if innovation.shape != (k,) or noise.shape != (k, k):
        raise ValueError(f"an innovation ({k},) and a noise ({k}, {k}) for with_rate={with_rate}")
    mean, covariance = np.empty(6), np.empty((6, 6))
    update_into(
        _float64(state.mean), _float64(state.covariance), innovation, noise, mean, covariance,
        np.empty((3, 6, 6)),
    )  # fmt: skip
    return Gaussian(mean, covariance)


def initial(
    pose: np.ndarray, pose_covariance: np.ndarray, rate: np.ndarray, rate_sigma: float
) -> Gaussian:
    """A first estimate from one measurement: ``pose`` (3,) with ``pose_covariance``
    (3, 3), and a rate (3,) known to ``rate_sigma`` per axis."""
    mean, covariance = np.empty(6), np.empty((6, 6))
    initial_into(
        _float64(pose), _float64(pose_covariance), _float64(rate), float(rate_sigma),
        mean, covariance,
    )  # fmt: skip
    return Gaussian(mean, covariance)


def _float64(array: np.ndarray) -> np.ndarray:
    """A C-contiguous float64 array (one compiled specialization)."""
    return np.ascontiguousarray(array, dtype=np.float64)


__all__ = [
    "Gaussian",
    "initial",
    "initial_into",
    "largest_sigma",
    "predict",
    "predict_into",
    "process_noise",
    "process_noise_into",
    "transition",
    "update",
    "update_into",
]
