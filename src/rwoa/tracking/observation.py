"""One timestamped measurement of one obstacle (:class:`Observation`), validated once, and
its row for the tracker's compiled fusion (:mod:`rwoa.tracking._layout`)."""

from __future__ import annotations

import math
from collections.abc import Hashable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rwoa._validate import finite_array
from rwoa.errors import InvalidInput
from rwoa.obstacles import MAX_SPEED, MAX_TIME_S
from rwoa.rotations import as_rotation_matrix
from rwoa.tracking import _layout as L


def checked_time(field_name: str, value: Any) -> float:
    """``value`` as a float time [s]: a finite real number (not a bool), ``|t| <=
    MAX_TIME_S``; else InvalidInput naming ``field_name``."""
    ok = isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool)
    number = float(value) if ok else math.nan
    ok = ok and math.isfinite(number) and abs(number) <= MAX_TIME_S
    if not ok:
        raise InvalidInput(
            field_name, value, f"a finite time [s], a real number, |t| <= {MAX_TIME_S:g}"
        )
    return number


def _optional3(field_name: str, value: Any) -> np.ndarray | None:
    if value is None:
        return None
    array = finite_array(field_name, value, (3,))
    if np.any(np.abs(array) > MAX_SPEED):
        raise InvalidInput(field_name, value, f"3 values of magnitude at most {MAX_SPEED:g}")
    return array


@dataclass(frozen=True)
class Observation:
    """One measurement of one obstacle.

    Attributes:
        track_id: Which obstacle (a key of the tracker's shapes).
        t: When the pose was measured [s], on the controller's clock (not when it
            arrived: the tracker predicts from here to the control time).
        center: Measured center [m], world frame, (3,).
        orientation: Measured orientation, a quaternion ``(w, x, y, z)`` or a rotation
            matrix, or None (then the track keeps its shape's orientation, no spin).
        linear_velocity: Measured velocity [m/s] (3,), or None: estimated.
        angular_velocity: Measured angular velocity [rad/s] (3,), or None: estimated
            (from orientations, when they are given).
        covariance: Position covariance [m^2] (3, 3), symmetric positive definite, or
            None: ``TrackerParams.position_sigma_m`` per axis.
        rotation: ``R`` (3, 3) of ``orientation``, or None; derived.
        row: All of the above but the track id as one read-only float64 row
            (OBSERVATION_SIZE,) in the layout of :mod:`rwoa.tracking._layout`; derived.
    """

    track_id: Hashable
    t: float
    center: np.ndarray
    orientation: np.ndarray | None = None
    linear_velocity: np.ndarray | None = None
    angular_velocity: np.ndarray | None = None
    covariance: np.ndarray | None = None
    rotation: np.ndarray | None = field(init=False, repr=False, compare=False)
    row: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        try:
            hash(self.track_id)
        except TypeError:
            raise InvalidInput("track_id", self.track_id, "a hashable key") from None
        set_(self, "t", checked_time("t", self.t))
        set_(self, "center", finite_array("center", self.center, (3,)))
        rotation = None
        if self.orientation is not None:
            rotation = as_rotation_matrix(finite_array("orientation", self.orientation))
        set_(self, "rotation", rotation)
        set_(self, "linear_velocity", _optional3("linear_velocity", self.linear_velocity))
        set_(self, "angular_velocity", _optional3("angular_velocity", self.angular_velocity))
        if self.covariance is not None:
            covariance = finite_array("covariance", self.covariance, (3, 3))
            # np.allclose(covariance, covariance.T, rtol=1e-9, atol=1e-15) for finite
            # values, as its definition reads: 2.5 us against its 16 us (measured back to
            # back on the loaded 2-core project machine), in every observation with one
            symmetric = bool(
                np.all(np.abs(covariance - covariance.T) <= 1e-15 + 1e-9 * np.abs(covariance.T))
            )
            if not symmetric or np.linalg.eigvalsh(covariance)[0] <= 0.0:
                raise InvalidInput(
                    "covariance", self.covariance, "a symmetric positive-definite (3, 3) [m^2]"
                )
            set_(self, "covariance", covariance)
        set_(self, "row", self._row())

    def _row(self) -> np.ndarray:
        """The observation row (OBSERVATION_SIZE,), read-only; an absent field's
        columns and flag are 0."""
        row = np.zeros(L.OBSERVATION_SIZE)
        row[L.T] = self.t
        row[L.CENTER : L.CENTER + 3] = self.center
        parts = (
            (self.rotation, L.ROTATION, 9, L.HAS_ROTATION),
            (self.linear_velocity, L.LINEAR_VELOCITY, 3, L.HAS_LINEAR_VELOCITY),
            (self.angular_velocity, L.ANGULAR_VELOCITY, 3, L.HAS_ANGULAR_VELOCITY),
            (self.covariance, L.COVARIANCE, 9, L.HAS_COVARIANCE),
        )
        for value, start, size, flag in parts:
            if value is not None:
                row[start : start + size] = value.ravel()
                row[flag] = 1.0
        row.flags.writeable = False
        return row


__all__ = ["Observation", "checked_time"]
