"""SEDS parameterization and objectives: the flat vector ``theta`` and its gradients.

Every ``theta`` is a valid, stable SEDS model (the constraints hold by construction;
see :mod:`rwoa.ds.seds` and ``docs/ds-learning.md``). :func:`objective_and_gradient` gives the
likelihood or MSE objective and its exact gradient for L-BFGS-B
(:func:`rwoa.ds.seds_fit.fit_seds`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from rwoa.ds.seds import OBJECTIVES
from rwoa.errors import InvalidInput

_LOG_2PI = float(np.log(2.0 * np.pi))


@dataclass(frozen=True)
class ParameterLayout:
    """How the flat vector ``theta`` packs the SEDS parameters of K components in d dims.

    Order: logits w (K), means (K, d), Sigma factors (K, d(d+1)/2), B factors
    (K, d(d+1)/2), S entries (K, d(d-1)/2), then, when ``with_velocity_covariances``,
    Q factors (K, d(d+1)/2). Factor entries follow ``np.tril_indices(d)``; the diagonal
    of the Sigma and Q factors is stored as its logarithm.
    """

    n_components: int
    dimension: int
    with_velocity_covariances: bool
    stability_margin: float
    """``eps`` in normalized units: ``A_k + A_k^T <= -2 eps I``."""
    covariance_floor: float
    """``r`` in normalized units: added to ``L L^T`` and ``C C^T``."""

    @property
    def n_triangular(self) -> int:
        return self.dimension * (self.dimension + 1) // 2

    @property
    def n_skew(self) -> int:
        return self.dimension * (self.dimension - 1) // 2

    @property
    def size(self) -> int:
        k, d = self.n_components, self.dimension
        blocks = 1 + d + 2 * self.n_triangular + self.n_skew
        blocks += self.n_triangular if self.with_velocity_covariances else 0
        return k * blocks

    def split(self, theta: np.ndarray) -> list[np.ndarray]:
        k, d = self.n_components, self.dimension
        sizes = [1, d, self.n_triangular, self.n_triangular, self.n_skew]
        if self.with_velocity_covariances:
            sizes.append(self.n_triangular)
        bounds = np.cumsum([0] + [k * s for s in sizes])
        return [
            theta[a:b].reshape(k, s) for a, b, s in zip(bounds[:-1], bounds[1:], sizes, strict=True)
        ]


class Parameters(NamedTuple):
    """SEDS parameters in normalized units, unpacked from ``theta``."""

    logits: np.ndarray  # (K,)
    means: np.ndarray  # (K, d)
    position_factors: np.ndarray  # (K, d, d) lower, positive diagonal: Sigma = L L^T + r I
    symmetric_factors: np.ndarray  # (K, d, d) lower: -(B B^T + eps I) is A's symmetric part
    skew: np.ndarray  # (K, d, d) strictly upper: S - S^T is A's skew part
    velocity_factors: np.ndarray | None  # (K, d, d) lower, positive diagonal: Q = C C^T + r I

    def matrices(self, layout: ParameterLayout) -> np.ndarray:
        """``A_k`` (K, d, d)."""
        b = self.symmetric_factors
        identity = np.eye(layout.dimension)
        return -(b @ np.swapaxes(b, 1, 2) + layout.stability_margin * identity) + (
            self.skew - np.swapaxes(self.skew, 1, 2)
        )


def unpack(theta: np.ndarray, layout: ParameterLayout) -> Parameters:
    """``theta`` (layout.size,) -> :class:`Parameters`."""
    k, d = layout.n_components, layout.dimension
    blocks = layout.split(theta)
    rows, cols = np.tril_indices(d)
    upper_rows, upper_cols = np.triu_indices(d, 1)
    diagonal = rows == cols

    def factor(entries: np.ndarray, log_diagonal: bool) -> np.ndarray:
        values = np.where(diagonal, np.exp(entries), entries) if log_diagonal else entries
        out = np.zeros((k, d, d))
        out[:, rows, cols] = values
        return out

    skew = np.zeros((k, d, d))
    skew[:, upper_rows, upper_cols] = blocks[4]
    return Parameters(
        logits=blocks[0][:, 0],
        means=blocks[1],
        position_factors=factor(blocks[2], log_diagonal=True),
        symmetric_factors=factor(blocks[3], log_diagonal=False),
        skew=skew,
        velocity_factors=factor(blocks[5], True) if layout.with_velocity_covariances else None,
    )


def pack(parameters: Parameters, layout: ParameterLayout) -> np.ndarray:
    """Inverse of :func:`unpack`."""
    d = layout.dimension
    rows, cols = np.tril_indices(d)
    upper_rows, upper_cols = np.triu_indices(d, 1)
    diagonal = rows == cols

    def entries(factor: np.ndarray, log_diagonal: bool) -> np.ndarray:
        values = factor[:, rows, cols]
        return np.where(diagonal, np.log(np.abs(values)), values) if log_diagonal else values

    blocks = [
        parameters.logits[:, None],
        parameters.means,
        entries(parameters.position_factors, True),
        entries(parameters.symmetric_factors, False),
        parameters.skew[:, upper_rows, upper_cols],
    ]
    if parameters.velocity_factors is not None:
        blocks.append(entries(parameters.velocity_factors, True))
    return np.concatenate([block.ravel() for block in blocks])


def _factor_gradient(
    factors: np.ndarray, covariance_gradient: np.ndarray, log_diagonal: bool
) -> np.ndarray:
    """Chain ``dJ/dSigma`` (K, d, d, symmetric) through ``Sigma = L L^T`` to factor entries."""
    d = factors.shape[-1]
    rows, cols = np.tril_indices(d)
    gradient = (2.0 * covariance_gradient @ factors)[:, rows, cols]  # (K, d(d+1)/2)
    if log_diagonal:
        gradient = np.where(rows == cols, gradient * factors[:, rows, cols], gradient)
    return gradient


def log_sum_exp(values: np.ndarray, axis: int) -> np.ndarray:
    """``log sum exp`` along ``axis`` (kept as a length-1 axis), finite for finite input."""
    top = values.max(axis=axis, keepdims=True)
    return top + np.log(np.exp(values - top).sum(axis=axis, keepdims=True))


def _gaussian_terms(
    residuals: np.ndarray, factors: np.ndarray, floor: float
) -> tuple[np.ndarray, np.ndarray]:
    """Gaussian log-densities of ``residuals`` (K, N, d) under ``Sigma = L L^T + floor I``.

    Returns ``log N`` (K, N) and the precisions ``Sigma^-1`` (K, d, d).
    """
    d = factors.shape[-1]
    covariances = factors @ np.swapaxes(factors, 1, 2) + floor * np.eye(d)
    cholesky = np.linalg.cholesky(covariances)
    inverse = np.linalg.inv(cholesky)  # (K, d, d)
    whitened = residuals @ np.swapaxes(inverse, 1, 2)  # (K, N, d)
    log_determinants = 2.0 * np.log(np.diagonal(cholesky, axis1=1, axis2=2)).sum(axis=1)
    log_density = -0.5 * ((whitened * whitened).sum(axis=-1) + log_determinants[:, None])
    log_density -= 0.5 * d * _LOG_2PI
    return log_density, np.swapaxes(inverse, 1, 2) @ inverse


def _gaussian_gradients(
    weights: np.ndarray, residuals: np.ndarray, precisions: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``dJ/dmean`` (K, d) and ``dJ/dSigma`` (K, d, d) given ``weights = dJ/dlog N`` (K, N).

    ``log N = -(log|Sigma| + e^T Sigma^-1 e) / 2 + const`` with ``e = residuals`` (K, N, d):
    ``dlog N/dmean = Sigma^-1 e``, ``dlog N/dSigma = (Sigma^-1 e e^T Sigma^-1 - Sigma^-1) / 2``.
    """
    weighted = weights[:, :, None] * residuals  # (K, N, d)
    mean_gradient = (precisions @ weighted.sum(axis=1)[:, :, None])[:, :, 0]
    scatter = np.swapaxes(weighted, 1, 2) @ residuals  # (K, d, d)
    total = weights.sum(axis=1)[:, None, None]  # (K, 1, 1)
    covariance_gradient = 0.5 * (precisions @ scatter @ precisions - total * precisions)
    return mean_gradient, covariance_gradient


def objective_and_gradient(
    theta: np.ndarray,
    layout: ParameterLayout,
    positions: np.ndarray,
    velocities: np.ndarray,
    objective: str,
) -> tuple[float, np.ndarray]:
    """SEDS objective ``J(theta)`` and ``dJ/dtheta`` on normalized data.

    ``positions`` (N, d) are relative to ``x*``; ``velocities`` (N, d).
    ``"likelihood"``: ``J = -(1/N) sum_n log sum_k pi_k N(x_n; mu_k, Sigma_k)
    N(x_dot_n; A_k x_n, Q_k)``, the joint likelihood of the constrained GMM (SEDS's
    likelihood objective). ``"mse"``: ``J = (1/2N) sum_n |f(x_n) - x_dot_n|^2`` (SEDS's
    mean-square-error objective).
    """
    if objective not in OBJECTIVES:
        raise InvalidInput("objective", objective, f"one of {OBJECTIVES}")
    if layout.with_velocity_covariances != (objective == "likelihood"):
        raise InvalidInput(
            "layout.with_velocity_covariances",
            layout.with_velocity_covariances,
            "True for the likelihood objective and False for mse",
        )
    p = unpack(theta, layout)
    n = positions.shape[0]
    matrices = p.matrices(layout)  # (K, d, d)
    log_priors = p.logits - log_sum_exp(p.logits, axis=0)  # (K,)
    position_residuals = positions - p.means[:, None, :]  # (K, N, d)
    log_position, position_precisions = _gaussian_terms(
        position_residuals, p.position_factors, layout.covariance_floor
    )
    predictions = positions @ np.swapaxes(matrices, 1, 2)  # (K, N, d): A_k x_n
    log_h = log_priors[:, None] + log_position  # (K, N)

    velocity_blocks = []  # gradient of the Q factors (likelihood only)
    if p.velocity_factors is not None:  # the likelihood objective
        velocity_residuals = velocities - predictions  # (K, N, d): u = x_dot - A x
        log_velocity, velocity_precisions = _gaussian_terms(
            velocity_residuals, p.velocity_factors, layout.covariance_floor
        )
        log_joint = log_h + log_velocity  # (K, N)
        log_total = log_sum_exp(log_joint, axis=0)  # (1, N)
        value = -float(log_total.mean())
        weights = -np.exp(log_joint - log_total) / n  # dJ/dlog_joint (K, N)
        # dlog N(u; 0, Q)/dA = Q^-1 u x^T
        weighted = weights[:, :, None] * velocity_residuals  # (K, N, d)
        matrix_gradient = velocity_precisions @ (np.swapaxes(weighted, 1, 2) @ positions)
        _, velocity_covariance_gradient = _gaussian_gradients(
            weights, velocity_residuals, velocity_precisions
        )
        velocity_blocks.append(
            _factor_gradient(p.velocity_factors, velocity_covariance_gradient, log_diagonal=True)
        )
    else:  # the mse objective
        h = np.exp(log_h - log_sum_exp(log_h, axis=0))  # (K, N)
        errors = (h[:, :, None] * predictions).sum(axis=0) - velocities  # (N, d)
        value = 0.5 * float((errors * errors).sum()) / n
        residuals = errors / n  # dJ/df(x_n) (N, d)
        matrix_gradient = (h[:, :, None] * residuals).swapaxes(1, 2) @ positions  # (K, d, d)
        g = (predictions * residuals).sum(axis=-1)  # (K, N): dJ/dh_kn
        weights = h * (g - (h * g).sum(axis=0))  # dJ/dlog_h (K, N)

    mean_gradient, position_covariance_gradient = _gaussian_gradients(
        weights, position_residuals, position_precisions
    )
    logit_gradient = weights.sum(axis=1) - np.exp(log_priors) * weights.sum()
    b = p.symmetric_factors
    rows, cols = np.tril_indices(layout.dimension)
    upper_rows, upper_cols = np.triu_indices(layout.dimension, 1)
    symmetric_gradient = -(matrix_gradient + np.swapaxes(matrix_gradient, 1, 2)) @ b
    skew_gradient = matrix_gradient - np.swapaxes(matrix_gradient, 1, 2)
    blocks = [
        logit_gradient[:, None],
        mean_gradient,
        _factor_gradient(p.position_factors, position_covariance_gradient, log_diagonal=True),
        symmetric_gradient[:, rows, cols],
        skew_gradient[:, upper_rows, upper_cols],
        *velocity_blocks,
    ]
    return value, np.concatenate([block.ravel() for block in blocks])


__all__ = [
    "ParameterLayout",
    "Parameters",
    "log_sum_exp",
    "objective_and_gradient",
    "pack",
    "unpack",
]
