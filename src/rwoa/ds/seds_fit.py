"""Fitting SEDS to demonstrations: EM initialization, then L-BFGS-B on a SEDS objective.

:func:`fit_seds` validates and stacks the demonstrations (:func:`training_data`),
normalizes them, starts from a Gaussian mixture (scikit-learn EM) and minimizes the
objective of :mod:`rwoa.ds.seds_objective` over parameters in which every point is a
stable model; it returns a :class:`rwoa.ds.seds.SEDS`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from rwoa._validate import finite_array, positive_scalar
from rwoa.ds.demos import estimate_velocities
from rwoa.ds.seds import OBJECTIVES, SEDS
from rwoa.ds.seds_objective import (
    ParameterLayout,
    Parameters,
    log_sum_exp,
    objective_and_gradient,
    pack,
    unpack,
)
from rwoa.errors import InvalidInput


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
    arrays = trajectory_list("trajectories", trajectories)
    d = arrays[0].shape[1]
    if velocities is None:
        velocity_arrays = [estimate_velocities(a, dt) for a in arrays]
    else:
        velocity_arrays = trajectory_list("velocities", velocities, minimum_length=1)
        if len(velocity_arrays) != len(arrays):
            raise InvalidInput(
                "velocities",
                f"{len(velocity_arrays)} arrays",
                f"{len(arrays)} arrays, one per trajectory",
            )
        for i, (a, v) in enumerate(zip(arrays, velocity_arrays, strict=True)):
            if v.shape != a.shape:
                raise InvalidInput(f"velocities[{i}]", v.shape, f"the trajectory's shape {a.shape}")
    attractor, _ = common_target(arrays, target_tolerance)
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


def common_target(
    trajectories: Sequence[np.ndarray], target_tolerance: float = 0.05
) -> tuple[np.ndarray, float]:
    """The mean end point ``x*`` (d,) [m] of checked trajectories and their extent [m].

    The extent is the largest distance of a sample to ``x*``; every trajectory must end
    within ``target_tolerance`` times it of ``x*``.
    """
    tolerance = positive_scalar("target_tolerance", target_tolerance)
    ends = np.stack([a[-1] for a in trajectories])  # (n, d)
    attractor = ends.mean(axis=0)
    extent = max(float(np.linalg.norm(a - attractor, axis=1).max()) for a in trajectories)
    end_distances = np.linalg.norm(ends - attractor, axis=1)
    if extent == 0.0 or end_distances.max() > tolerance * extent:
        worst = int(end_distances.argmax())
        raise InvalidInput(
            "trajectories",
            f"trajectory {worst} ends {end_distances[worst]:.3g} from the mean end point "
            f"(extent {extent:.3g})",
            f"trajectories ending at a common target (within {tolerance:g} x extent)",
        )
    return attractor, extent


def trajectory_list(
    name: str, trajectories: Sequence[np.ndarray], minimum_length: int = 2
) -> list[np.ndarray]:
    """Check ``trajectories`` (a list of (T_i, d) arrays, or one (n, T, d) / (T, d) array):
    finite, at least ``minimum_length`` samples each, all of one dimension ``d``."""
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
    priors = np.exp(fitted.logits - log_sum_exp(fitted.logits, axis=0))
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
    h = np.exp(log_h - log_sum_exp(log_h, axis=1)) + 1e-12  # (N, K)
    residuals = v[:, None, :] - np.einsum("kij,nj->nki", matrices, x)
    scatter = np.einsum("nk,nki,nkj->kij", h, residuals, residuals)
    return scatter / h.sum(axis=0)[:, None, None] + floor * np.eye(d)


__all__ = ["TrainingData", "common_target", "fit_seds", "training_data", "trajectory_list"]
