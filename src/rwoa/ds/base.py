"""The dynamical-system protocol (paper Eq 1) and simple implementations.

A DS maps positions ``x`` of shape ``(..., d)`` to velocities ``x_dot`` of the same shape
[m/s] and has an ``attractor`` of shape ``(d,)`` [m] where ``f(attractor) = 0``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from rwoa._validate import finite_array, points
from rwoa.errors import InvalidInput, NonFiniteResult

_FLOAT64 = np.dtype(np.float64)


@runtime_checkable
class DynamicalSystem(Protocol):
    """``x_dot = f(x)`` (Eq 1), batched over leading axes."""

    @property
    def attractor(self) -> np.ndarray:  # (d,) [m]
        ...

    def __call__(self, x: np.ndarray) -> np.ndarray:  # (..., d) -> (..., d)
        ...


MAX_GAIN = 1e6
"""[1/s]: the largest entry of a :class:`LinearDS` gain (a gain of 1e308 gave -inf)."""


@dataclass(frozen=True)
class LinearDS:
    """``f(x) = -A (x - x*)`` with a scalar gain or a positive-definite matrix ``A`` [1/s].

    The matrix need not be symmetric: it must have a positive-definite symmetric part
    (``A + A^T > 0``), which makes ``x*`` globally asymptotically stable.
    """

    attractor: np.ndarray
    gain: np.ndarray | float = 1.0
    _matrix: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        attractor = finite_array("attractor", self.attractor)
        if attractor.ndim != 1 or attractor.size == 0:
            raise InvalidInput("attractor", self.attractor, "a non-empty vector (d,)")
        d = attractor.size
        gain = finite_array("gain", self.gain)
        if gain.size and np.max(np.abs(gain)) > MAX_GAIN:  # f would overflow to inf
            raise InvalidInput("gain", self.gain, f"entries of at most {MAX_GAIN:g} [1/s]")
        if gain.ndim == 0:
            if gain <= 0:
                raise InvalidInput("gain", self.gain, "a scalar > 0 or a (d, d) matrix")
            matrix = float(gain) * np.eye(d)
        elif gain.shape == (d, d):
            if np.linalg.eigvalsh(gain + gain.T).min() <= 0:
                raise InvalidInput(
                    "gain", self.gain, "a matrix whose symmetric part is positive definite"
                )
            matrix = gain
        else:
            raise InvalidInput("gain", self.gain, f"a scalar > 0 or a ({d}, {d}) matrix")
        object.__setattr__(self, "attractor", attractor)
        object.__setattr__(self, "gain", gain if gain.ndim else float(gain))
        object.__setattr__(self, "_matrix", matrix)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """``-A (x - x*)`` at finite real positions ``x`` (..., d) [m] -> (..., d) [m/s].

        Raises:
            InvalidInput: ``x`` is not finite, not real (strings, complex numbers) or not
                of shape (..., d).
            NonFiniteResult: ``x`` is finite but the velocity overflows (``|x - x*|``
                near the end of the float range).
        """
        d = self.attractor.size
        if not (type(x) is np.ndarray and x.dtype is _FLOAT64 and x.shape[-1:] == (d,)):
            x = points("x", x, d)  # NaN and inf are caught below, from the velocity
        velocity = -(x - self.attractor) @ self._matrix.T
        # one point: a sum is finite only if every term is (0.1 us against 1 us for numpy)
        if velocity.ndim == 1 and math.isfinite(sum(velocity.tolist())):
            return velocity
        if not np.isfinite(velocity).all():
            finite_array("x", x)  # raises for a NaN or inf in x
            offset = float(np.max(np.abs(x - self.attractor)))
            raise NonFiniteResult(
                "f(x)",
                "LinearDS",
                f"x is finite, but |x - attractor| = {offset:g} m times "
                f"gains up to {np.max(np.abs(self._matrix)):g} 1/s overflows",
            )
        return velocity


@dataclass(frozen=True)
class CallableDS:
    """Wrap any user function ``f(x) -> x_dot`` (batched over leading axes) as a DS.

    ``vectorized=False`` applies ``function`` point by point for functions that only take
    a single ``(d,)`` point.
    """

    function: Callable[[np.ndarray], np.ndarray]
    attractor: np.ndarray
    vectorized: bool = True

    def __post_init__(self) -> None:
        if not callable(self.function):
            raise InvalidInput("function", self.function, "a callable f(x) -> x_dot")
        attractor = finite_array("attractor", self.attractor)
        if attractor.ndim != 1:
            raise InvalidInput("attractor", self.attractor, "a vector (d,)")
        object.__setattr__(self, "attractor", attractor)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        x = points("x", x, self.attractor.size)
        if self.vectorized:
            out = np.asarray(self.function(x), dtype=float)
        else:
            flat = x.reshape(-1, x.shape[-1])
            out = np.stack([np.asarray(self.function(p), dtype=float) for p in flat])
            out = out.reshape(x.shape)
        if out.shape != x.shape:
            raise InvalidInput("function(x)", out.shape, f"an output of shape {x.shape}")
        if not np.all(np.isfinite(out)):
            raise InvalidInput("function(x)", "non-finite output", "finite velocities")
        return out
