"""SEDS: a stable DS learned from demonstrations (Khansari-Zadeh & Billard, T-RO 2011).

The model is a Gaussian mixture over ``(x, x_dot)`` regressed by Gaussian mixture regression (GMR):

    x_dot = f(x) = sum_k h_k(x) A_k (x - x*),
    h_k(x) = pi_k N(x; mu_k, Sigma_k) / sum_j pi_j N(x; mu_j, Sigma_j),

with, for every component ``k``, ``A_k + A_k^T`` negative definite and ``b_k = -A_k x*``
(SEDS Theorem 1). Then ``V(x) = |x - x*|^2 / 2`` is a Lyapunov function on all of R^d:
``dV/dt = sum_k h_k (x - x*)^T A_k (x - x*) < 0`` for ``x != x*``, whatever the
responsibilities, so ``x*`` is globally asymptotically stable.

Fitting (``fit_seds``) starts from EM (scikit-learn) on ``(x, x_dot)`` and minimizes
either SEDS objective with L-BFGS-B over a parameterization in which the constraints
hold by construction (see ``docs/seds.md``):

    priors            pi = softmax(w)                                   w (K,)
    position means    mu_k free                                         (K, d)
    position cov.     Sigma_k = L_k L_k^T + r I, L_k lower, log-diag    (K, d, d)
    dynamics          A_k = -(B_k B_k^T + eps I) + (S_k - S_k^T),
                      B_k lower triangular, S_k strictly upper          (K, d, d)
    velocity means    mu_dot_k = A_k (mu_k - x*)        (so b_k = -A_k x*)
    cross cov.        Sigma_dot_x_k = A_k Sigma_k       (so Sigma_dot_x Sigma^-1 = A_k)
    conditional cov.  Q_k = C_k C_k^T + r I  (velocity given position), (K, d, d)
                      Sigma_dot_dot_k = A_k Sigma_k A_k^T + Q_k

Every point in parameter space is a valid, stable model; no constraint solver is needed.
The fit works in normalized units (positions divided by their RMS distance to ``x*``,
velocities by their RMS norm); both are isotropic scalings, which keep the constraints.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, NamedTuple

import numpy as np

from rwoa._validate import finite_array, positive_scalar
from rwoa.ds.demos import estimate_velocities
from rwoa.errors import InvalidInput

OBJECTIVES = ("likelihood", "mse")
FORMAT_VERSION = 1

_LOG_2PI = float(np.log(2.0 * np.pi))
_WHITENED_CAP = 1e150  # keeps log-responsibilities finite far from all data


# --------------------------------------------------------------------------------------
# The model
# --------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class SEDS:
    """A SEDS model: ``f(x) = sum_k h_k(x) A_k (x - x*)`` (GMR of a stable GMM).

    Build one with :func:`fit_seds` or :meth:`SEDS.load`; constructing it directly checks
    the stability conditions and raises :class:`InvalidInput` if they fail.
    """

    attractor: np.ndarray
    """``x*`` (d,) [m]: the target, ``f(x*) = 0``."""
    priors: np.ndarray
    """``pi_k`` (K,): mixing weights, > 0, summing to 1."""
    position_means: np.ndarray
    """``mu_k`` (K, d) [m]: component means of ``x`` (world frame, not relative to x*)."""
    position_covariances: np.ndarray
    """``Sigma_k`` (K, d, d) [m^2]: symmetric positive-definite covariances of ``x``."""
    matrices: np.ndarray
    """``A_k`` (K, d, d) [1/s]: ``A_k + A_k^T`` negative definite (SEDS Theorem 1)."""
    velocity_covariances: np.ndarray
    """``Q_k`` (K, d, d) [m^2/s^2]: covariance of ``x_dot`` given ``x`` in component k."""
    objective: str = "likelihood"
    """The objective the model was fitted with: ``"likelihood"`` or ``"mse"``."""
    metadata: Mapping[str, Any] = field(default_factory=dict)
    """JSON-serializable facts about the fit (data size, losses, seed, ...)."""

    # derived in __post_init__ for a fast __call__ (see the comment there)
    _projection: np.ndarray = field(init=False, repr=False)  # (d, K d + K (d+1))
    _offsets: np.ndarray = field(init=False, repr=False)  # (K d + K (d+1),)
    _half_block_sums: np.ndarray = field(init=False, repr=False)  # (K d, K)
    _log_weights: np.ndarray = field(init=False, repr=False)  # (K,)

    def __post_init__(self) -> None:
        attractor = finite_array("attractor", self.attractor)
        if attractor.ndim != 1 or attractor.size == 0:
            raise InvalidInput("attractor", self.attractor, "a non-empty vector (d,)")
        d = attractor.size
        priors = finite_array("priors", self.priors)
        if priors.ndim != 1 or priors.size == 0:
            raise InvalidInput("priors", self.priors, "a non-empty vector (K,)")
        k = priors.size
        if np.any(priors <= 0) or abs(priors.sum() - 1.0) > 1e-9:
            raise InvalidInput("priors", self.priors, "values > 0 that sum to 1")
        means = finite_array("position_means", self.position_means, (k, d))
        covariances = finite_array("position_covariances", self.position_covariances, (k, d, d))
        matrices = finite_array("matrices", self.matrices, (k, d, d))
        velocity_covariances = finite_array(
            "velocity_covariances", self.velocity_covariances, (k, d, d)
        )
        factors = _cholesky_or_raise("position_covariances", covariances)
        _cholesky_or_raise("velocity_covariances", velocity_covariances)
        symmetric_eigenvalues = np.linalg.eigvalsh(matrices + np.swapaxes(matrices, 1, 2))
        if np.any(symmetric_eigenvalues.max(axis=-1) >= 0):
            raise InvalidInput(
                "matrices",
                f"max eigenvalue of A_k + A_k^T = {symmetric_eigenvalues.max():.3g}",
                "A_k + A_k^T negative definite for every component (SEDS Theorem 1)",
            )
        if self.objective not in OBJECTIVES:
            raise InvalidInput("objective", self.objective, f"one of {OBJECTIVES}")
        try:
            metadata = json.loads(json.dumps(dict(self.metadata)))
        except (TypeError, ValueError) as exc:
            raise InvalidInput("metadata", self.metadata, "a JSON-serializable mapping") from exc

        # Precomputed for __call__: one product x @ projection - offsets gives, per component,
        # W_k (x - mu_k) with W_k = L_k^-1 (whitened; |.|^2 is the Mahalanobis distance),
        # then per component [A_k (x - x*), 1] (the 1 sums the responsibilities in the same
        # product that mixes the velocities).
        inverse_factors = np.linalg.inv(factors)  # (K, d, d)
        log_determinants = 2.0 * np.log(np.diagonal(factors, axis1=1, axis2=2)).sum(axis=1)
        velocity_blocks = np.concatenate([matrices, np.zeros((k, 1, d))], axis=1)  # (K, d+1, d)
        projection = np.concatenate(
            [inverse_factors.reshape(k * d, d).T, velocity_blocks.reshape(k * (d + 1), d).T],
            axis=1,
        )  # (d, K d + K (d+1))
        velocity_offsets = np.concatenate(
            [matrices @ attractor, -np.ones((k, 1))], axis=1
        )  # (K, d+1)
        offsets = np.concatenate(
            [(inverse_factors @ means[:, :, None]).reshape(k * d), velocity_offsets.ravel()]
        )
        block_sums = np.kron(np.eye(k), np.ones((d, 1)))  # (K d, K): sums each block of d
        for name, value in (
            ("attractor", attractor),
            ("priors", priors),
            ("position_means", means),
            ("position_covariances", covariances),
            ("matrices", matrices),
            ("velocity_covariances", velocity_covariances),
            ("metadata", MappingProxyType(metadata)),
            ("_projection", np.ascontiguousarray(projection)),
            ("_offsets", offsets),
            ("_half_block_sums", -0.5 * block_sums),
            ("_log_weights", np.log(priors) - 0.5 * log_determinants),
        ):
            object.__setattr__(self, name, value)

    @property
    def dimension(self) -> int:
        """``d``: the dimension of positions."""
        return self.attractor.size

    @property
    def n_components(self) -> int:
        """``K``: the number of Gaussian components."""
        return self.priors.size

    @property
    def means(self) -> np.ndarray:
        """Joint means ``[mu_k, A_k (mu_k - x*)]`` (K, 2d) [m, m/s] of the GMM over (x, x_dot)."""
        relative_means = self.position_means - self.attractor  # (K, d)
        velocity_means = np.einsum("kij,kj->ki", self.matrices, relative_means)
        return np.concatenate([self.position_means, velocity_means], axis=1)

    @property
    def covariances(self) -> np.ndarray:
        """Joint covariances (K, 2d, 2d) of the GMM over (x, x_dot)."""
        cross = self.matrices @ self.position_covariances  # (K, d, d): Sigma_dot_x
        velocity = cross @ np.swapaxes(self.matrices, 1, 2) + self.velocity_covariances
        top = np.concatenate([self.position_covariances, np.swapaxes(cross, 1, 2)], axis=2)
        bottom = np.concatenate([cross, velocity], axis=2)
        return np.concatenate([top, bottom], axis=1)

    @property
    def contraction_rate(self) -> float:
        """Guaranteed rate [1/s]: ``min_k -lambda_max((A_k + A_k^T) / 2)``.

        Along any solution ``d|x - x*|/dt <= -rate |x - x*|`` (V = |x - x*|^2 / 2).
        """
        symmetric = 0.5 * (self.matrices + np.swapaxes(self.matrices, 1, 2))
        return float(-np.linalg.eigvalsh(symmetric).max())

    def responsibilities(self, x: np.ndarray) -> np.ndarray:
        """``h_k(x)`` (..., K) for positions ``x`` (..., d) [m]."""
        projected = self._positions(x) @ self._projection - self._offsets
        h = self._unnormalized_responsibilities(projected)
        return h / h.sum(axis=-1, keepdims=True)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Velocity ``x_dot`` (..., d) [m/s] at positions ``x`` (..., d) [m], by GMR."""
        x = self._positions(x)
        projected = x @ self._projection - self._offsets  # (..., K d + K (d+1))
        h = self._unnormalized_responsibilities(projected)  # (..., K)
        k, d = self.priors.size, x.shape[-1]
        blocks = projected[..., k * d :].reshape(x.shape[:-1] + (k, d + 1))  # [A_k z, 1]
        mixed = (h[..., None, :] @ blocks)[..., 0, :]  # (..., d+1): [sum h A z, sum h]
        return mixed[..., :d] / mixed[..., d:]

    def _positions(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if x.shape[-1:] != self.attractor.shape:
            raise InvalidInput("x", x, f"points of shape (..., {self.attractor.size})")
        if not np.isfinite(x).all():
            raise InvalidInput("x", x, "finite values (no NaN or inf)")
        return x

    def _unnormalized_responsibilities(self, projected: np.ndarray) -> np.ndarray:
        """``h_k`` up to a positive factor per point, by log-sum-exp (max weight is 1)."""
        whitened = projected[..., : self._half_block_sums.shape[0]]  # (..., K d)
        whitened = np.minimum(np.abs(whitened), _WHITENED_CAP)  # squares cannot overflow
        log_h = (whitened * whitened) @ self._half_block_sums + self._log_weights  # (..., K)
        return np.exp(log_h - np.maximum.reduce(log_h, axis=-1, keepdims=True))

    def save(self, path: str | Path) -> Path:
        """Write the model to ``path`` (``.npz``, no pickles); returns the path written."""
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_name(path.name + ".npz")
        np.savez(
            path,
            format_version=np.array(FORMAT_VERSION),
            d=np.array(self.dimension),
            attractor=self.attractor,
            priors=self.priors,
            position_means=self.position_means,
            position_covariances=self.position_covariances,
            matrices=self.matrices,
            velocity_covariances=self.velocity_covariances,
            means=self.means,
            covariances=self.covariances,
            objective=np.array(self.objective),
            metadata=np.array(json.dumps(dict(self.metadata))),
        )
        return path

    @classmethod
    def load(cls, path: str | Path) -> SEDS:
        """Read a model written by :meth:`save`; checks the stability conditions again."""
        try:
            archive = np.load(path, allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise InvalidInput("path", str(path), "a readable .npz written by SEDS.save") from exc
        with archive:
            required = (
                "format_version",
                "attractor",
                "priors",
                "position_means",
                "position_covariances",
                "matrices",
                "velocity_covariances",
                "objective",
                "metadata",
            )
            missing = [name for name in required if name not in archive.files]
            if missing:
                raise InvalidInput("path", str(path), f"an SEDS archive; missing {missing}")
            version = int(archive["format_version"])
            if version != FORMAT_VERSION:
                raise InvalidInput("format_version", version, f"{FORMAT_VERSION}")
            return cls(
                attractor=archive["attractor"],
                priors=archive["priors"],
                position_means=archive["position_means"],
                position_covariances=archive["position_covariances"],
                matrices=archive["matrices"],
                velocity_covariances=archive["velocity_covariances"],
                objective=str(archive["objective"]),
                metadata=json.loads(str(archive["metadata"])),
            )


def load_seds(path: str | Path) -> SEDS:
    """Read a model written by :meth:`SEDS.save`."""
    return SEDS.load(path)


def _cholesky_or_raise(field_name: str, covariances: np.ndarray) -> np.ndarray:
    if not np.allclose(covariances, np.swapaxes(covariances, 1, 2), rtol=1e-9, atol=1e-12):
        raise InvalidInput(field_name, "non-symmetric matrix", "symmetric positive definite")
    try:
        return np.linalg.cholesky(covariances)
    except np.linalg.LinAlgError as exc:
        raise InvalidInput(
            field_name, "not positive definite", "symmetric positive definite"
        ) from exc


# --------------------------------------------------------------------------------------
# Parameterization (constraints hold by construction)
# --------------------------------------------------------------------------------------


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


def _log_sum_exp(values: np.ndarray, axis: int) -> np.ndarray:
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
    log_priors = p.logits - _log_sum_exp(p.logits, axis=0)  # (K,)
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
        log_total = _log_sum_exp(log_joint, axis=0)  # (1, N)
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
        h = np.exp(log_h - _log_sum_exp(log_h, axis=0))  # (K, N)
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


# --------------------------------------------------------------------------------------
# Fitting
# --------------------------------------------------------------------------------------


class TrainingData(NamedTuple):
    """Validated demonstrations stacked for fitting."""

    attractor: np.ndarray  # (d,) [m]: mean of the trajectories' end points
    positions: np.ndarray  # (N, d) [m]: relative to the attractor
    velocities: np.ndarray  # (N, d) [m/s]


def training_data(
    trajectories: Sequence[np.ndarray],
    dt: float,
    velocities: Sequence[np.ndarray] | None = None,
    target_tolerance: float = 0.05,
    max_samples: int | None = 2000,
) -> TrainingData:
    """Check demonstrations and stack them (velocities by smoothed differentiation if absent).

    Every trajectory must end within ``target_tolerance`` times the demonstrations' extent
    (the largest distance of a sample to the mean end point) of the mean end point.
    With more than ``max_samples`` samples in all, each trajectory is subsampled evenly.
    """
    dt = positive_scalar("dt", dt)
    arrays = _trajectory_list("trajectories", trajectories)
    d = arrays[0].shape[1]
    if velocities is None:
        velocity_arrays = [estimate_velocities(a, dt) for a in arrays]
    else:
        velocity_arrays = _trajectory_list("velocities", velocities, minimum_length=1)
        if len(velocity_arrays) != len(arrays):
            raise InvalidInput(
                "velocities",
                f"{len(velocity_arrays)} arrays",
                f"{len(arrays)} arrays, one per trajectory",
            )
        for i, (a, v) in enumerate(zip(arrays, velocity_arrays, strict=True)):
            if v.shape != a.shape:
                raise InvalidInput(f"velocities[{i}]", v.shape, f"the trajectory's shape {a.shape}")
    tolerance = positive_scalar("target_tolerance", target_tolerance)
    ends = np.stack([a[-1] for a in arrays])  # (n, d)
    attractor = ends.mean(axis=0)
    extent = max(float(np.linalg.norm(a - attractor, axis=1).max()) for a in arrays)
    end_distances = np.linalg.norm(ends - attractor, axis=1)
    if extent == 0.0 or end_distances.max() > tolerance * extent:
        worst = int(end_distances.argmax())
        raise InvalidInput(
            "trajectories",
            f"trajectory {worst} ends {end_distances[worst]:.3g} from the mean end point "
            f"(extent {extent:.3g})",
            f"trajectories ending at a common target (within {tolerance:g} x extent)",
        )
    total = sum(a.shape[0] for a in arrays)
    if max_samples is not None and total > max_samples:
        fraction = max_samples / total
        keep = [
            np.unique(np.linspace(0, a.shape[0] - 1, max(2, round(a.shape[0] * fraction))).round())
            for a in arrays
        ]
        arrays = [a[idx.astype(int)] for a, idx in zip(arrays, keep, strict=True)]
        velocity_arrays = [v[idx.astype(int)] for v, idx in zip(velocity_arrays, keep, strict=True)]
    positions = np.concatenate(arrays) - attractor
    return TrainingData(attractor, positions.reshape(-1, d), np.concatenate(velocity_arrays))


def _trajectory_list(
    name: str, trajectories: Sequence[np.ndarray], minimum_length: int = 2
) -> list[np.ndarray]:
    if isinstance(trajectories, np.ndarray) and trajectories.dtype != object:
        trajectories = list(trajectories) if trajectories.ndim == 3 else [trajectories]
    try:
        items = list(trajectories)
    except TypeError as exc:
        raise InvalidInput(name, trajectories, "a list of (T_i, d) arrays") from exc
    if not items:
        raise InvalidInput(name, items, "at least one (T_i, d) array")
    arrays: list[np.ndarray] = []
    for i, item in enumerate(items):
        array = finite_array(f"{name}[{i}]", item)
        if array.ndim != 2 or array.shape[1] == 0:
            raise InvalidInput(f"{name}[{i}]", array.shape, "an array of shape (T_i, d)")
        if array.shape[0] < minimum_length:
            raise InvalidInput(
                f"{name}[{i}]", f"{array.shape[0]} sample(s)", f"at least {minimum_length} samples"
            )
        if arrays and array.shape[1] != arrays[0].shape[1]:
            raise InvalidInput(
                f"{name}[{i}]", f"dimension {array.shape[1]}", f"dimension {arrays[0].shape[1]}"
            )
        arrays.append(array)
    return arrays


def fit_seds(
    trajectories: Sequence[np.ndarray],
    dt: float,
    n_components: int,
    objective: str = "likelihood",
    *,
    velocities: Sequence[np.ndarray] | None = None,
    seed: int = 0,
    max_iterations: int = 1000,
    stability_margin: float = 0.05,
    covariance_floor: float = 1e-4,
    target_tolerance: float = 0.05,
    max_samples: int | None = 2000,
) -> SEDS:
    """Learn a globally stable DS from demonstrations with SEDS.

    Args:
        trajectories: positions (T_i, d) [m] of each demonstration, ending at the target.
        dt: sampling period [s] (used to differentiate positions when ``velocities`` is None).
        n_components: K, the number of Gaussians (>= 1).
        objective: ``"likelihood"`` or ``"mse"`` (the two SEDS objectives).
        velocities: optional velocities (T_i, d) [m/s], one array per trajectory.
        seed: seeds EM's initialization; the fit is deterministic given it.
        max_iterations: L-BFGS-B iteration limit.
        stability_margin: eps, in units of velocity RMS / position RMS [1/s]: every
            ``A_k + A_k^T <= -2 eps I`` in normalized units, so ``|x - x*|`` shrinks at
            least at the rate ``eps * velocity RMS / position RMS`` [1/s] (reported by
            :attr:`SEDS.contraction_rate`). Smaller values fit curved motions a little
            better but can leave regions where the flow is very slow.
        covariance_floor: r, added to every covariance, in normalized units (squared).
        target_tolerance: how far, relative to the data's extent, the end points may lie
            from their mean.
        max_samples: subsample evenly to at most this many samples (None: use all).

    Returns:
        The fitted :class:`SEDS`; its ``metadata`` holds the losses and optimizer result.
    """
    # imported here: slow to import, and only needed for fitting
    from scipy.optimize import minimize
    from sklearn.mixture import GaussianMixture

    if isinstance(n_components, bool) or not isinstance(n_components, int | np.integer):
        raise InvalidInput("n_components", n_components, "an integer >= 1")
    if n_components < 1:
        raise InvalidInput("n_components", n_components, "an integer >= 1")
    if objective not in OBJECTIVES:
        raise InvalidInput("objective", objective, f"one of {OBJECTIVES}")
    if isinstance(max_iterations, bool) or not isinstance(max_iterations, int | np.integer):
        raise InvalidInput("max_iterations", max_iterations, "an integer >= 0")
    if max_iterations < 0:
        raise InvalidInput("max_iterations", max_iterations, "an integer >= 0")
    margin = positive_scalar("stability_margin", stability_margin)
    floor = positive_scalar("covariance_floor", covariance_floor)
    data = training_data(trajectories, dt, velocities, target_tolerance, max_samples)
    n, d = data.positions.shape
    k = int(n_components)
    if n < k * (d + 1):
        raise InvalidInput(
            "n_components", k, f"at most {n // (d + 1)} for {n} samples in {d} dimensions"
        )

    position_scale = float(np.sqrt(np.mean(np.sum(data.positions**2, axis=1))))
    velocity_scale = float(np.sqrt(np.mean(np.sum(data.velocities**2, axis=1))))
    if velocity_scale == 0.0:
        raise InvalidInput("velocities", "all zero", "demonstrations that move")
    x = data.positions / position_scale  # (N, d)
    v = data.velocities / velocity_scale  # (N, d)

    mixture = GaussianMixture(
        n_components=k, covariance_type="full", reg_covar=2.0 * floor, random_state=seed
    )
    mixture.fit(np.concatenate([x, v], axis=1))
    gamma = mixture.predict_proba(np.concatenate([x, v], axis=1))  # (N, K)
    layout = ParameterLayout(k, d, objective == "likelihood", margin, floor)
    initial = _initial_parameters(mixture, gamma, x, v, layout)
    theta0 = pack(initial, layout)

    def fun(theta: np.ndarray) -> tuple[float, np.ndarray]:
        return objective_and_gradient(theta, layout, x, v, objective)

    initial_loss = fun(theta0)[0]
    result = minimize(
        fun, theta0, jac=True, method="L-BFGS-B", options={"maxiter": int(max_iterations)}
    )
    theta = result.x if np.isfinite(result.fun) and result.fun <= initial_loss else theta0
    fitted = unpack(theta, layout)

    identity = np.eye(d)
    position_covariances = fitted.position_factors @ np.swapaxes(fitted.position_factors, 1, 2)
    position_covariances = position_covariances + floor * identity
    matrices = fitted.matrices(layout)
    if fitted.velocity_factors is None:
        velocity_covariances = _residual_covariances(
            x, v, fitted.logits, fitted.means, position_covariances, matrices, floor
        )
    else:
        velocity_covariances = fitted.velocity_factors @ np.swapaxes(fitted.velocity_factors, 1, 2)
        velocity_covariances = velocity_covariances + floor * identity
    priors = np.exp(fitted.logits - _log_sum_exp(fitted.logits, axis=0))
    metadata = {
        "dt": float(dt),
        "n_trajectories": len(trajectories),
        "n_samples": int(n),
        "seed": int(seed),
        "position_scale": position_scale,
        "velocity_scale": velocity_scale,
        "stability_margin": margin,
        "covariance_floor": floor,
        "initial_loss": float(initial_loss),
        "final_loss": float(min(result.fun, initial_loss)),
        "iterations": int(result.nit),
        "optimizer_success": bool(result.success),
        "optimizer_message": str(result.message),
        "velocities_given": velocities is not None,
    }
    return SEDS(
        attractor=data.attractor,
        priors=priors / priors.sum(),
        position_means=data.attractor + position_scale * fitted.means,
        position_covariances=_symmetrized(position_scale**2 * position_covariances),
        matrices=(velocity_scale / position_scale) * matrices,
        velocity_covariances=_symmetrized(velocity_scale**2 * velocity_covariances),
        objective=objective,
        metadata=metadata,
    )


def _symmetrized(matrices: np.ndarray) -> np.ndarray:
    return 0.5 * (matrices + np.swapaxes(matrices, 1, 2))


def _initial_parameters(
    mixture: Any,
    gamma: np.ndarray,
    x: np.ndarray,
    v: np.ndarray,
    layout: ParameterLayout,
) -> Parameters:
    """Project EM's mixture onto the SEDS constraints.

    Positions blocks come from EM; each ``A_k`` is the responsibility-weighted least-squares
    fit of ``x_dot = A x`` (so ``b_k = 0`` in target coordinates), whose symmetric part is
    then clipped to eigenvalues <= -(eps + 0.01).
    """
    d = layout.dimension
    identity = np.eye(d)
    weights = gamma + 1e-12  # (N, K)
    xx = np.einsum("nk,ni,nj->kij", weights, x, x) + 1e-6 * identity
    vx = np.einsum("nk,ni,nj->kij", weights, v, x)
    least_squares = np.linalg.solve(xx, np.swapaxes(vx, 1, 2)).swapaxes(1, 2)  # vx xx^-1
    symmetric = _symmetrized(least_squares)
    skew_part = 0.5 * (least_squares - np.swapaxes(least_squares, 1, 2))
    eigenvalues, eigenvectors = np.linalg.eigh(symmetric)
    eigenvalues = np.minimum(eigenvalues, -(layout.stability_margin + 0.01))
    clipped = np.einsum("kij,kj,klj->kil", eigenvectors, eigenvalues, eigenvectors)
    symmetric_factors = np.linalg.cholesky(-clipped - layout.stability_margin * identity)

    position_covariances = mixture.covariances_[:, :d, :d] - layout.covariance_floor * identity
    position_factors = np.linalg.cholesky(_symmetrized(position_covariances))
    velocity_factors = None
    if layout.with_velocity_covariances:
        matrices = clipped + skew_part
        residuals = v[:, None, :] - np.einsum("kij,nj->nki", matrices, x)  # (N, K, d)
        scatter = np.einsum("nk,nki,nkj->kij", weights, residuals, residuals)
        # Q_k = scatter + 2 r I, so C C^T = Q_k - r I stays positive definite.
        counts = weights.sum(axis=0)[:, None, None]  # (K, 1, 1)
        covariances = scatter / counts + layout.covariance_floor * identity
        velocity_factors = np.linalg.cholesky(_symmetrized(covariances))
    return Parameters(
        logits=np.log(mixture.weights_),
        means=mixture.means_[:, :d].copy(),
        position_factors=position_factors,
        symmetric_factors=symmetric_factors,
        skew=np.triu(skew_part, 1),
        velocity_factors=velocity_factors,
    )


def _residual_covariances(
    x: np.ndarray,
    v: np.ndarray,
    logits: np.ndarray,
    means: np.ndarray,
    position_covariances: np.ndarray,
    matrices: np.ndarray,
    floor: float,
) -> np.ndarray:
    """``Q_k`` for the MSE objective (which does not fit it): h-weighted residual scatter."""
    d = x.shape[1]
    cholesky = np.linalg.cholesky(position_covariances)
    whitened = np.linalg.solve(cholesky[None], (x[:, None, :] - means)[..., None])[..., 0]
    log_h = logits - np.log(np.diagonal(cholesky, axis1=1, axis2=2)).sum(axis=1)
    log_h = log_h - 0.5 * np.einsum("nki,nki->nk", whitened, whitened)
    h = np.exp(log_h - _log_sum_exp(log_h, axis=1)) + 1e-12  # (N, K)
    residuals = v[:, None, :] - np.einsum("kij,nj->nki", matrices, x)
    scatter = np.einsum("nk,nki,nkj->kij", h, residuals, residuals)
    return scatter / h.sum(axis=0)[:, None, None] + floor * np.eye(d)
