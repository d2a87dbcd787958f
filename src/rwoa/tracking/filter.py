"""Constant-velocity Kalman filters: the pure math behind :mod:`rwoa.tracking.tracker`.

One filter shape for both halves of a track: a 6-D state ``[p (3,); v (3,)]`` whose
``p`` is the position [m] (or, for the orientation, the world-frame rotation error
[rad] of an error-state filter) and ``v`` its rate [m/s] (or the angular velocity
[rad/s]). The motion model is white-noise acceleration (the standard discrete
constant-velocity model):

    x(t + h) = F x(t),  F = [[I, h I], [0, I]],
    Q(h) = s^2 [[h^3/3 I, h^2/2 I], [h^2/2 I, h I]],   s: acceleration noise density.

Measurements are ``z = H x + e``, ``e ~ N(0, R)``, with ``H = [I 0]`` (pose only) or
``H = I`` (pose and rate). Shapes are written beside the arrays.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

_I3 = np.eye(3)
_POSE_ONLY = np.hstack((_I3, np.zeros((3, 3))))  # (3, 6)


class Gaussian(NamedTuple):
    """A state estimate: ``mean`` (6,) and ``covariance`` (6, 6)."""

    mean: np.ndarray
    covariance: np.ndarray


def transition(h: float) -> np.ndarray:
    """``F`` (6, 6) of a step of ``h`` [s]."""
    matrix = np.eye(6)
    matrix[:3, 3:] = h * _I3
    return matrix


def process_noise(h: float, acceleration_noise: float) -> np.ndarray:
    """``Q(h)`` (6, 6) of white acceleration of density ``acceleration_noise`` [unit/s^2
    per sqrt(Hz)]; ``h >= 0`` [s] (a negative step uses ``|h|``: noise never shrinks)."""
    h = abs(h)
    s2 = acceleration_noise**2
    noise = np.empty((6, 6))
    noise[:3, :3] = s2 * h**3 / 3.0 * _I3
    noise[:3, 3:] = noise[3:, :3] = s2 * h**2 / 2.0 * _I3
    noise[3:, 3:] = s2 * h * _I3
    return noise


def predict(state: Gaussian, h: float, acceleration_noise: float) -> Gaussian:
    """The estimate ``h`` [s] later (or earlier, for ``h < 0``: the mean goes back, the
    covariance still grows)."""
    f = transition(h)
    covariance = f @ state.covariance @ f.T + process_noise(h, acceleration_noise)
    return Gaussian(f @ state.mean, 0.5 * (covariance + covariance.T))


def update(state: Gaussian, innovation: np.ndarray, noise: np.ndarray, with_rate: bool) -> Gaussian:
    """The Kalman update for an innovation ``z - H x`` (3,) or (6,) with noise ``R``
    (3, 3) or (6, 6); ``with_rate`` selects ``H = I`` (pose and rate) over ``[I 0]``.

    Joseph form, so that the covariance stays symmetric positive semi-definite.
    """
    h = np.eye(6) if with_rate else _POSE_ONLY
    p = state.covariance
    s = h @ p @ h.T + noise
    gain = np.linalg.solve(s, h @ p).T  # P H^T S^-1, (6, k)
    mean = state.mean + gain @ innovation
    a = np.eye(6) - gain @ h
    covariance = a @ p @ a.T + gain @ noise @ gain.T
    return Gaussian(mean, 0.5 * (covariance + covariance.T))


def initial(
    pose: np.ndarray, pose_covariance: np.ndarray, rate: np.ndarray, rate_sigma: float
) -> Gaussian:
    """A first estimate from one measurement: ``pose`` (3,) with ``pose_covariance``
    (3, 3), and a rate (3,) known to ``rate_sigma`` per axis."""
    covariance = np.zeros((6, 6))
    covariance[:3, :3] = pose_covariance
    covariance[3:, 3:] = rate_sigma**2 * _I3
    return Gaussian(np.concatenate((pose, rate)), covariance)


def largest_sigma(covariance: np.ndarray) -> float:
    """Square root of the largest eigenvalue of a symmetric (3, 3) block [unit]."""
    return float(np.sqrt(max(np.linalg.eigvalsh(covariance)[-1], 0.0)))


__all__ = [
    "Gaussian",
    "initial",
    "largest_sigma",
    "predict",
    "process_noise",
    "transition",
    "update",
]
