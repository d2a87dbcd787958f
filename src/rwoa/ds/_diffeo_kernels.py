"""Compiled (numba) evaluation of a diffeomorphic DS (:mod:`rwoa.ds.diffeo`).

The diffeomorphism is a composition of K local translations (Perrin & Schlehuber-Caissier,
"Fast diffeomorphic matching to learn globally asymptotically stable nonlinear dynamical
systems", Systems & Control Letters 96, 2016):

    psi_i(z) = z + k_i(z) v_i,   k_i(z) = exp(-rho_i^2 |z - c_i|^2),
    phi = psi_{K-1} o ... o psi_0.

Each layer's Jacobian is ``I + v_i a_i^T`` with ``a_i = grad k_i``; its inverse is
Sherman-Morrison's ``I - v_i a_i^T / (1 + a_i . v_i)``. So ``J_phi(x)^-1 w`` needs no
matrix and no inverse of ``phi``: one forward pass stores every ``a_i``, one backward pass
applies the K rank-one inverses to ``w`` (O(K d)).

The velocity is ``f(x) = J_phi(x)^-1 (-s(r) A (phi(x) - y*) / sqrt(|A (phi(x) - y*)|^2 + r0^2))``
with ``r = |phi(x) - y*|``, ``A`` the latent gain (d, d), ``s`` the piecewise-linear speed
profile (knots, speeds), and the result scaled down to at most ``max_speed`` (a positive
factor: the same paths).
"""

from __future__ import annotations

import math

import numpy as np

from rwoa._numba import inlined as _inlined
from rwoa._numba import jit as _jit

NEGLIGIBLE_EXPONENT = 40.0
"""A layer whose ``rho^2 |z - c|^2`` exceeds this is skipped: its move and gradient are
below ``exp(-40) = 4e-18`` of its displacement, under the rounding of the coordinates
(bench_ds.py, 3-D GShape, 1000 narrow layers: 71 -> 43 us a call, on a loaded machine)."""


@_inlined
def _forward(
    y: np.ndarray,
    centers: np.ndarray,
    displacements: np.ndarray,
    rho2: np.ndarray,
    gradients: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """``y <- phi(y)`` in place; ``gradients[i] = a_i`` (K, d), each at layer i's input."""
    d = y.shape[0]
    for i in range(centers.shape[0]):
        squared = 0.0
        for j in range(d):
            delta = y[j] - centers[i, j]
            squared += delta * delta
        exponent = rho2[i] * squared
        if exponent > NEGLIGIBLE_EXPONENT:
            for j in range(d):
                gradients[i, j] = 0.0
            continue
        kernel = math.exp(-exponent)
        factor = -2.0 * rho2[i] * kernel
        for j in range(d):
            gradients[i, j] = factor * (y[j] - centers[i, j])
        for j in range(d):
            y[j] += kernel * displacements[i, j]


@_jit
def transform(
    x: np.ndarray, centers: np.ndarray, displacements: np.ndarray, rho2: np.ndarray
) -> np.ndarray:  # pragma: no cover - compiled
    """``phi(x)`` (N, d) of points ``x`` (N, d)."""
    out = x.copy()
    gradients = np.empty(centers.shape)
    for n in range(x.shape[0]):
        _forward(out[n], centers, displacements, rho2, gradients)
    return out


@_jit
def velocities(
    x: np.ndarray,
    centers: np.ndarray,
    displacements: np.ndarray,
    rho2: np.ndarray,
    target_image: np.ndarray,
    knots: np.ndarray,
    speeds: np.ndarray,
    smoothing: float,
    max_speed: float,
    latent_gain: np.ndarray,
    out: np.ndarray,
) -> bool:  # pragma: no cover - compiled
    """``out`` (N, d) <- ``f(x)`` at points ``x`` (N, d) (module doc); False (and ``out``
    not filled) if some coordinate of ``x`` is not finite."""
    count, d = x.shape
    for n in range(count):
        for j in range(d):
            if not math.isfinite(x[n, j]):
                return False
    layers = centers.shape[0]
    gradients = np.empty(centers.shape)
    y = np.empty(d)
    w = np.empty(d)
    for n in range(count):
        for j in range(d):
            y[j] = x[n, j]
        _forward(y, centers, displacements, rho2, gradients)
        squared = 0.0
        for j in range(d):
            y[j] -= target_image[j]
            squared += y[j] * y[j]
        distance = math.sqrt(squared)
        pulled = 0.0  # |A y|^2
        for i in range(d):
            w[i] = 0.0
            for j in range(d):
                w[i] += latent_gain[i, j] * y[j]
            pulled += w[i] * w[i]
        gain = np.interp(distance, knots, speeds) / math.sqrt(pulled + smoothing * smoothing)
        for j in range(d):
            y[j] = -gain * w[j]
        for i in range(layers - 1, -1, -1):
            along = 0.0
            own = 0.0
            for j in range(d):
                along += gradients[i, j] * y[j]
                own += gradients[i, j] * displacements[i, j]
            scale = along / (1.0 + own)
            for j in range(d):
                y[j] -= scale * displacements[i, j]
        speed = 0.0
        for j in range(d):
            speed += y[j] * y[j]
        speed = math.sqrt(speed)
        cap = max_speed / speed if speed > max_speed else 1.0
        for j in range(d):
            out[n, j] = cap * y[j]
    return True
