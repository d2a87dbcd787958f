"""SEDS: a stable DS learned from demonstrations (Khansari-Zadeh & Billard, T-RO 2011).

The model is a Gaussian mixture over ``(x, x_dot)`` regressed by Gaussian mixture regression (GMR):

    x_dot = f(x) = sum_k h_k(x) A_k (x - x*),
    h_k(x) = pi_k N(x; mu_k, Sigma_k) / sum_j pi_j N(x; mu_j, Sigma_j),

with, for every component ``k``, ``A_k + A_k^T`` negative definite and ``b_k = -A_k x*``
(SEDS Theorem 1). Then ``V(x) = |x - x*|^2 / 2`` is a Lyapunov function on all of R^d:
``dV/dt = sum_k h_k (x - x*)^T A_k (x - x*) < 0`` for ``x != x*``, whatever the
responsibilities, so ``x*`` is globally asymptotically stable.

This module is the model (evaluation, saving, loading); the parameterization and the
objectives are :mod:`rwoa.ds.seds_objective`, the fit :mod:`rwoa.ds.seds_fit`.

Fitting (:func:`rwoa.ds.seds_fit.fit_seds`) starts from EM (scikit-learn) on
``(x, x_dot)`` and minimizes either SEDS objective with L-BFGS-B over a parameterization
in which the constraints hold by construction (see ``docs/ds-learning.md``):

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
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from rwoa._validate import finite_array
from rwoa.ds._model_file import read_model, write_model
from rwoa.errors import InvalidInput

OBJECTIVES = ("likelihood", "mse")
FORMAT_VERSION = 1

_WHITENED_CAP = 1e150  # keeps log-responsibilities finite far from all data


# --------------------------------------------------------------------------------------
# The model
# --------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class SEDS:
    """A SEDS model: ``f(x) = sum_k h_k(x) A_k (x - x*)`` (GMR of a stable GMM).

    Build one with :func:`rwoa.ds.seds_fit.fit_seds` or :meth:`SEDS.load`; constructing it
    directly checks the stability conditions and raises :class:`InvalidInput` if they fail.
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
        """Write the model to ``path`` (``.npz``, no pickles); returns the path written.

        Besides the fields, the file holds ``d`` and the joint GMM (``means``,
        ``covariances``) for other tools.
        """
        arrays = {name: getattr(self, name) for name in _STORED}
        arrays.update(d=self.dimension, means=self.means, covariances=self.covariances)
        return write_model(path, LEARNER, FORMAT_VERSION, arrays, self.metadata)

    @classmethod
    def load(cls, path: str | Path) -> SEDS:
        """Read a model written by :meth:`save`; checks the stability conditions again.

        Files written before model files named their learner are read too.
        """
        arrays, metadata = read_model(path, LEARNER, FORMAT_VERSION, _STORED, legacy=True)
        arrays["objective"] = str(arrays["objective"])
        return cls(**arrays, metadata=metadata)


LEARNER = "seds"
_STORED = (
    "attractor",
    "priors",
    "position_means",
    "position_covariances",
    "matrices",
    "velocity_covariances",
    "objective",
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


__all__ = ["FORMAT_VERSION", "LEARNER", "OBJECTIVES", "SEDS", "load_seds"]
