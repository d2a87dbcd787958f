"""A DS that is a linear-like flow seen through a learned diffeomorphism.

Perrin & Schlehuber-Caissier (Systems & Control Letters 96, 2016) learn a diffeomorphism
``phi`` of R^d that bends the demonstrations onto straight lines to the target, and use

    f(x) = J_phi(x)^-1 (-g(x) A (phi(x) - y*)),   y* = phi(x*),  r = |phi(x) - y*|,

so that ``y = phi(x)`` obeys ``y_dot = -g A (y - y*)``: with ``A = I`` (Perrin &
Schlehuber-Caissier) straight lines to ``y*``; with ``A = u u^T + lambda (I - u u^T)``
(``lambda > 1``, the fit's choice) paths that close in on the ray along ``u`` faster than on
``y*``, so reproductions from starts beside the matched demonstration are drawn to its path
(up to the positive factor that caps ``|f|`` at ``max_speed``, which changes the pace, not
the paths). Here ``g = s(r) / sqrt(|A (y - y*)|^2 + r0^2)`` with ``s > 0`` a piecewise-linear
speed profile (the demonstrations' speed as a function of the distance left), so
``|y_dot| = s(r)`` away from the target and the flow is linear (gain ``s(0) A / r0``) near it.

``phi`` is a composition of K local translations ``psi_i(z) = z + exp(-rho_i^2 |z - c_i|^2)
v_i`` with ``|v_i| rho_i sqrt(2/e) < 1``. Then ``det(I + v_i grad k_i^T) = 1 + grad k_i . v_i
> 0`` everywhere (``max |grad k_i| = rho_i sqrt(2/e)``), and ``psi_i - id`` is bounded, so
each ``psi_i`` (hence ``phi``) is a diffeomorphism of R^d (Hadamard's global inverse
function theorem: a proper local diffeomorphism of R^d is a bijection).

Global asymptotic stability by construction: ``V(x) = |phi(x) - y*|^2 / 2`` is positive
away from ``x*`` (``phi`` is injective), radially unbounded (``|phi(x) - x| <= sum |v_i|``),
and ``dV/dt = (phi(x) - y*)^T J_phi(x) f(x) = -g (y - y*)^T A (y - y*) < 0`` for ``x != x*``
whenever the symmetric part of ``A`` is positive definite (checked on construction).

Evaluation (:mod:`rwoa.ds._diffeo_kernels`) needs no matrix inverse and no inverse of
``phi``: the layers' Jacobians are inverted one by one by Sherman-Morrison.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from rwoa._validate import finite_array, points, positive_scalar
from rwoa.ds._model_file import read_model, write_model
from rwoa.errors import InvalidInput

LEARNER = "diffeomorphic"
FORMAT_VERSION = 2
GRADIENT_BOUND = math.sqrt(2.0 / math.e)
"""``max_z |grad exp(-rho^2 |z - c|^2)| = rho sqrt(2/e)``, at ``|z - c| = 1 / (rho sqrt 2)``."""


@dataclass(frozen=True, eq=False)
class DiffeomorphicDS:
    """``f(x) = J_phi(x)^-1 (-g A (phi(x) - phi(x*)))`` (module doc), batched over (..., d).

    Build one with :func:`rwoa.ds.diffeo_fit.fit_diffeomorphic` or :meth:`load`;
    constructing it checks every condition of the stability argument.
    """

    attractor: np.ndarray
    """``x*`` (d,) [m]: the target, ``f(x*) = 0``."""
    centers: np.ndarray
    """``c_i`` (K, d) [m]: kernel centers, each in the coordinates of layer i's input."""
    displacements: np.ndarray
    """``v_i`` (K, d) [m]: the translation of layer i at its center."""
    widths: np.ndarray
    """``rho_i`` (K,) [1/m] > 0: inverse kernel widths; ``|v_i| rho_i sqrt(2/e) < 1``."""
    knots: np.ndarray
    """Distances ``r`` (M,) [m] of the speed profile: ``knots[0] = 0``, increasing."""
    speeds: np.ndarray
    """``s(r)`` (M,) [m/s] > 0 at the knots; linear between, constant beyond the last."""
    smoothing: float
    """``r0`` [m] > 0: below it the flow in ``phi`` coordinates turns linear."""
    max_speed: float = math.inf
    """``|f(x)|`` cap [m/s] > 0: ``f`` is scaled down to it where ``J_phi`` is nearly
    singular (a positive factor: the same paths, the same Lyapunov function; it keeps an
    explicit integrator from overshooting)."""
    latent_gain: np.ndarray | None = None
    """``A`` (d, d): the flow in ``phi`` coordinates is ``-g A (y - y*)``; its symmetric part
    must be positive definite (then ``dV/dt < 0``). ``None``: the identity."""
    metadata: Mapping[str, Any] = field(default_factory=dict)
    """JSON-serializable facts about the fit."""

    _rho2: np.ndarray = field(init=False, repr=False)  # (K,)
    _target_image: np.ndarray = field(init=False, repr=False)  # (d,): phi(x*)

    def __post_init__(self) -> None:
        attractor = finite_array("attractor", self.attractor)
        if attractor.ndim != 1 or attractor.size == 0:
            raise InvalidInput("attractor", self.attractor, "a non-empty vector (d,)")
        d = attractor.size
        centers = finite_array("centers", self.centers)
        if centers.ndim != 2 or centers.shape[1] != d:
            raise InvalidInput("centers", centers.shape, f"an array (K, {d})")
        k = centers.shape[0]
        displacements = finite_array("displacements", self.displacements, (k, d))
        widths = finite_array("widths", self.widths, (k,))
        if np.any(widths <= 0):
            raise InvalidInput("widths", self.widths, "values > 0 [1/m]")
        bound = np.linalg.norm(displacements, axis=1) * widths * GRADIENT_BOUND
        if k and bound.max() >= 1.0:
            raise InvalidInput(
                "displacements",
                f"|v_i| rho_i sqrt(2/e) up to {bound.max():.4g}",
                "< 1 for every layer (invertibility)",
            )
        knots = finite_array("knots", self.knots)
        if knots.ndim != 1 or knots.size < 1 or knots[0] != 0 or np.any(np.diff(knots) <= 0):
            raise InvalidInput("knots", self.knots, "increasing distances starting at 0")
        speeds = finite_array("speeds", self.speeds, knots.shape)
        if np.any(speeds <= 0):
            raise InvalidInput("speeds", self.speeds, "values > 0 [m/s]")
        smoothing = positive_scalar("smoothing", self.smoothing)
        gain = np.eye(d) if self.latent_gain is None else self.latent_gain
        gain = np.ascontiguousarray(finite_array("latent_gain", gain, (d, d)))
        if np.linalg.eigvalsh(0.5 * (gain + gain.T)).min() <= 0:
            raise InvalidInput(
                "latent_gain",
                self.latent_gain,
                "a matrix whose symmetric part is positive definite",
            )
        max_speed = float(self.max_speed)
        if not max_speed > 0:
            raise InvalidInput("max_speed", self.max_speed, "a speed > 0 [m/s] (inf: no cap)")
        try:
            metadata = json.loads(json.dumps(dict(self.metadata)))
        except (TypeError, ValueError) as exc:
            raise InvalidInput("metadata", self.metadata, "a JSON-serializable mapping") from exc
        from rwoa.ds import _diffeo_kernels  # lazy: numba stays out of `import rwoa`

        rho2 = widths**2
        target_image = _diffeo_kernels.transform(attractor[None], centers, displacements, rho2)[0]
        for name, value in (
            ("attractor", attractor),
            ("centers", np.ascontiguousarray(centers)),
            ("displacements", np.ascontiguousarray(displacements)),
            ("widths", widths),
            ("knots", knots),
            ("speeds", speeds),
            ("smoothing", smoothing),
            ("max_speed", max_speed),
            ("latent_gain", gain),
            ("metadata", MappingProxyType(metadata)),
            ("_rho2", rho2),
            ("_target_image", target_image),
        ):
            object.__setattr__(self, name, value)

    @property
    def dimension(self) -> int:
        """``d``: the dimension of positions."""
        return self.attractor.size

    @property
    def n_layers(self) -> int:
        """``K``: the number of local translations in ``phi``."""
        return self.centers.shape[0]

    def transform(self, x: np.ndarray) -> np.ndarray:
        """``phi(x)`` (..., d) [m] of positions ``x`` (..., d) [m]."""
        from rwoa.ds import _diffeo_kernels  # lazy: numba stays out of `import rwoa`

        x = points("x", x, self.attractor.size)
        flat = np.ascontiguousarray(x.reshape(-1, x.shape[-1]))
        images = _diffeo_kernels.transform(flat, self.centers, self.displacements, self._rho2)
        return images.reshape(x.shape)

    def lyapunov(self, x: np.ndarray) -> np.ndarray:
        """``V(x) = |phi(x) - phi(x*)|^2 / 2`` (...,) [m^2], decreasing along every solution."""
        return 0.5 * np.sum((self.transform(x) - self._target_image) ** 2, axis=-1)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Velocity ``x_dot`` (..., d) [m/s] at positions ``x`` (..., d) [m].

        The finiteness check runs in the kernel (``np.isfinite`` on the input was a
        fifth of a single-point call).
        """
        from rwoa.ds import _diffeo_kernels  # lazy: numba stays out of `import rwoa`

        x = np.asarray(x, dtype=float)
        if x.shape[-1:] != self.attractor.shape:
            raise InvalidInput("x", x, f"points of shape (..., {self.attractor.size})")
        flat = np.ascontiguousarray(x.reshape(-1, x.shape[-1]))
        out = np.empty_like(flat)
        finite = _diffeo_kernels.velocities(
            flat,
            self.centers,
            self.displacements,
            self._rho2,
            self._target_image,
            self.knots,
            self.speeds,
            self.smoothing,
            self.max_speed,
            self.latent_gain,
            out,
        )
        if not finite:
            raise InvalidInput("x", x, "finite values (no NaN or inf)")
        return out.reshape(x.shape)

    def save(self, path: str | Path) -> Path:
        """Write the model to ``path`` (``.npz``, no pickles); returns the path written."""
        arrays = {name: getattr(self, name) for name in _STORED}
        return write_model(path, LEARNER, FORMAT_VERSION, arrays, self.metadata)

    @classmethod
    def load(cls, path: str | Path) -> DiffeomorphicDS:
        """Read a model written by :meth:`save` (version 1 files, without ``latent_gain``,
        read with ``A = I``); checks the stability conditions again."""
        arrays, metadata = read_model(
            path, LEARNER, (1, FORMAT_VERSION), _STORED[:-1], optional=_STORED[-1:]
        )
        return cls(**arrays, metadata=metadata)


_STORED = (
    "attractor",
    "centers",
    "displacements",
    "widths",
    "knots",
    "speeds",
    "smoothing",
    "max_speed",
    "latent_gain",  # since format version 2
)


__all__ = ["FORMAT_VERSION", "GRADIENT_BOUND", "LEARNER", "DiffeomorphicDS"]
