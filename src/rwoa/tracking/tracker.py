"""Obstacle tracks: timestamped observations in, :class:`rwoa.Obstacle` snapshots out.

A robot never gets exact obstacle states: they come late, noisy, sometimes not at all,
often without velocity. A :class:`Tracker` keeps one track per obstacle:

1. **Filter.** Each observation (:class:`Observation`: the time it was *measured*, a
   center, optionally an orientation, velocities and a position covariance) updates a
   constant-velocity Kalman filter of the center (:mod:`rwoa.tracking.filter`), and an
   error-state one of the orientation (world-frame rotation error, angular velocity).
   Velocities are estimated when the observation has none, and fused when it has.
   An observation older than the track's last one is ignored (counted in
   ``Track.ignored``).
2. **Latency compensation.** :meth:`Tracker.obstacles` predicts every track to the
   control time ``t``: ``c(t) = c + v (t - t_obs)``, ``R(t) = exp([w] (t - t_obs)) R``.
3. **Uncertainty margin.** The predicted position covariance grows with the age of the
   data (the process noise over ``t - t_obs``). The snapshot's margin-scaled semi-axes
   are the shape's plus ``margin_sigmas`` times the largest predicted position sigma (at most
   ``max_growth_m``), rounded *up* to ``growth_step_m`` (so that the robot's shape caches
   see a few distinct shapes, not one per step). It is the margin-scaled semi-axes
   ``eta a`` that grow (the margin ``eta`` is raised); the true axes ``a``, which the body
   avoidance and ``predictive`` measure, are kept
   (``test_latency_is_compensated``). So only the EE modulation sees the uncertainty.
4. **Watchdog** (:meth:`Tracker.watchdog`). A track whose newest data is older than
   ``stale_after_s``, or that never had any, makes the controller *stop*: the command
   scale is ``stale_command_scale`` (0 by default), and :class:`TrackedController`
   multiplies the joint velocities by it. A stale track keeps its prediction with a
   growing margin (the arm, stopped or slowed, still avoids where the obstacle may be);
   a track with no data has no snapshot and the arm stops. The controller is never
   blind: either every track is fresh, or the arm slows to the stated scale.

The controller takes snapshots (``WholeBodyController.step(q, t, obstacles, dt)``);
:class:`TrackedController` takes observations instead and feeds them through a tracker.
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from rwoa._validate import finite_array, nonnegative_scalar, positive_scalar
from rwoa.errors import InvalidInput
from rwoa.obstacles import AXIS_RANGE, MAX_SPEED, MAX_TIME_S, Obstacle
from rwoa.rotations import (
    as_rotation_matrix,
    exp_so3,
    log_so3,
    matrix_to_quat_wxyz,
    quat_wxyz_to_matrix,
)
from rwoa.tracking import filter as kf


def _time(field_name: str, value: Any) -> float:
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
    """

    track_id: Hashable
    t: float
    center: np.ndarray
    orientation: np.ndarray | None = None
    linear_velocity: np.ndarray | None = None
    angular_velocity: np.ndarray | None = None
    covariance: np.ndarray | None = None
    rotation: np.ndarray | None = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        try:
            hash(self.track_id)
        except TypeError:
            raise InvalidInput("track_id", self.track_id, "a hashable key") from None
        set_(self, "t", _time("t", self.t))
        set_(self, "center", finite_array("center", self.center, (3,)))
        rotation = None
        if self.orientation is not None:
            rotation = as_rotation_matrix(finite_array("orientation", self.orientation))
        set_(self, "rotation", rotation)
        set_(self, "linear_velocity", _optional3("linear_velocity", self.linear_velocity))
        set_(self, "angular_velocity", _optional3("angular_velocity", self.angular_velocity))
        if self.covariance is not None:
            covariance = finite_array("covariance", self.covariance, (3, 3))
            symmetric = np.allclose(covariance, covariance.T, rtol=1e-9, atol=1e-15)
            if not symmetric or np.linalg.eigvalsh(covariance)[0] <= 0.0:
                raise InvalidInput(
                    "covariance", self.covariance, "a symmetric positive-definite (3, 3) [m^2]"
                )
            set_(self, "covariance", covariance)


@dataclass(frozen=True)
class TrackerParams:
    """How tracks are filtered, predicted, inflated and watched.

    Attributes:
        position_sigma_m: Position noise sigma [m] of an observation without covariance.
        velocity_sigma_mps: Noise sigma [m/s] of a measured velocity.
        orientation_sigma_rad: Noise sigma [rad] of a measured orientation.
        angular_velocity_sigma_radps: Noise sigma [rad/s] of a measured angular velocity.
        acceleration_noise: White-acceleration density ``s`` of the center's filter
            [m/s^2/sqrt(Hz)]: how fast the velocity may change (larger: follows
            manoeuvres faster, estimates noisier velocities).
        angular_acceleration_noise: The same for the orientation [rad/s^2/sqrt(Hz)].
        initial_velocity_sigma_mps: Sigma [m/s] of the velocity before any estimate
            (a first observation without velocity starts at 0 with this sigma).
        initial_angular_velocity_sigma_radps: The same for the angular velocity [rad/s].
        margin_sigmas: The semi-axes grow by this many sigmas of the predicted position.
        max_growth_m: At most this much [m] is added to each semi-axis.
        growth_step_m: The growth is rounded up to a multiple of this [m].
        stale_after_s: Watchdog: data older than this [s] makes a track stale.
        stale_command_scale: Command scale in [0, 1] while any track is stale or has no
            data (0: stop).
    """

    position_sigma_m: float = 0.005
    velocity_sigma_mps: float = 0.05
    orientation_sigma_rad: float = 0.01
    angular_velocity_sigma_radps: float = 0.05
    acceleration_noise: float = 0.5
    angular_acceleration_noise: float = 2.0
    initial_velocity_sigma_mps: float = 2.0
    initial_angular_velocity_sigma_radps: float = 2.0
    margin_sigmas: float = 1.0
    max_growth_m: float = 0.2
    growth_step_m: float = 0.002
    stale_after_s: float = 0.5
    stale_command_scale: float = 0.0

    def __post_init__(self) -> None:
        for name in (
            "position_sigma_m",
            "velocity_sigma_mps",
            "orientation_sigma_rad",
            "angular_velocity_sigma_radps",
            "acceleration_noise",
            "angular_acceleration_noise",
            "initial_velocity_sigma_mps",
            "initial_angular_velocity_sigma_radps",
            "growth_step_m",
            "stale_after_s",
        ):
            value = positive_scalar(name, getattr(self, name))
            if value > 1e6:
                raise InvalidInput(name, value, "a finite number > 0 and <= 1e6")
            object.__setattr__(self, name, value)
        for name in ("margin_sigmas", "max_growth_m"):
            value = nonnegative_scalar(name, getattr(self, name))
            if value > 1e3:
                raise InvalidInput(name, value, "a number >= 0 and <= 1e3")
            object.__setattr__(self, name, value)
        scale = nonnegative_scalar("stale_command_scale", self.stale_command_scale)
        if scale > 1.0:
            raise InvalidInput("stale_command_scale", scale, "a number in [0, 1]")
        object.__setattr__(self, "stale_command_scale", scale)


class TrackEstimate(NamedTuple):
    """A track predicted to one time."""

    center: np.ndarray  # (3,) [m]
    rotation: np.ndarray  # (3, 3) world <- obstacle
    linear_velocity: np.ndarray  # (3,) [m/s]
    angular_velocity: np.ndarray  # (3,) [rad/s]
    position_sigma_m: float  # largest sigma of the predicted center [m]
    age_s: float  # time since the newest data [s]


class WatchdogState(NamedTuple):
    """What the watchdog says at one control time."""

    command_scale: float  # 1 when every track is fresh, else stale_command_scale
    stale: tuple[Hashable, ...]  # tracks whose data is older than stale_after_s
    missing: tuple[Hashable, ...]  # tracks that never had data
    oldest_age_s: float  # age of the oldest data (inf if a track has none) [s]


@dataclass
class Track:
    """One obstacle's filter state (the tracker's; read, do not modify)."""

    shape: Obstacle
    t: float | None = None  # time of the newest observation [s]
    position: kf.Gaussian | None = None  # [c; v]
    rotation: np.ndarray | None = None  # (3, 3) R at rotation_t, once orientations come
    spin: kf.Gaussian | None = None  # [rotation error; w], zero rotation error at rotation_t
    rotation_t: float | None = None  # time of the newest observed orientation [s]
    updates: int = 0
    ignored: int = 0  # observations older than the newest one
    # the shape with its margin grown by k growth steps, built (validated) once per k: a
    # snapshot is then a with_pose of it (25 us) instead of a validated Obstacle (200 us)
    grown: dict[int, Obstacle] = field(default_factory=dict)


class Tracker:
    """Tracks of known obstacle shapes (see the module notes).

    Args:
        shapes: The obstacles' shapes (``rwoa.Obstacle``; their pose is ignored, their
            axes, powers, margin, reactivity and smoothing are kept), as a mapping
            ``track_id -> shape`` or a sequence (ids 0, 1, ...).
        params: Filter, margin and watchdog settings.
    """

    def __init__(
        self,
        shapes: Mapping[Hashable, Obstacle] | Sequence[Obstacle],
        params: TrackerParams | None = None,
    ) -> None:
        items = shapes.items() if isinstance(shapes, Mapping) else enumerate(shapes)
        self._tracks: dict[Hashable, Track] = {}
        for key, shape in items:
            if not isinstance(shape, Obstacle):
                raise InvalidInput(f"shapes[{key!r}]", shape, "an rwoa.Obstacle")
            self._tracks[key] = Track(shape)
        self.params = TrackerParams() if params is None else params
        if not isinstance(self.params, TrackerParams):
            raise InvalidInput("params", params, "a TrackerParams or None")

    @property
    def track_ids(self) -> tuple[Hashable, ...]:
        return tuple(self._tracks)

    def track(self, track_id: Hashable) -> Track:
        """The track of ``track_id``."""
        if track_id not in self._tracks:
            raise InvalidInput("track_id", track_id, f"one of {list(self._tracks)}")
        return self._tracks[track_id]

    def reset(self) -> None:
        """Forget every observation (the shapes stay)."""
        self._tracks = {key: Track(track.shape) for key, track in self._tracks.items()}

    # --- update -------------------------------------------------------------------------
    def update(self, observation: Observation) -> None:
        """Fuse one observation into its track."""
        if not isinstance(observation, Observation):
            raise InvalidInput("observation", observation, "an rwoa.tracking.Observation")
        track = self.track(observation.track_id)
        p = self.params
        if track.t is not None and observation.t < track.t:
            track.ignored += 1
            return
        covariance = (
            observation.covariance
            if observation.covariance is not None
            else p.position_sigma_m**2 * np.eye(3)
        )
        velocity = observation.linear_velocity
        if track.position is None or track.t is None:
            rate = np.zeros(3) if velocity is None else velocity
            sigma = p.initial_velocity_sigma_mps if velocity is None else p.velocity_sigma_mps
            track.position = kf.initial(observation.center, covariance, rate, sigma)
        else:
            prior = kf.predict(track.position, observation.t - track.t, p.acceleration_noise)
            track.position = _fuse(
                prior,
                observation.center - prior.mean[:3],
                covariance,
                velocity,
                p.velocity_sigma_mps,
            )
        if observation.rotation is not None:
            self._update_rotation(track, observation)
        track.t = observation.t
        track.updates += 1

    def _update_rotation(self, track: Track, observation: Observation) -> None:
        p = self.params
        noise = p.orientation_sigma_rad**2 * np.eye(3)
        measured = observation.rotation
        spin = observation.angular_velocity
        if track.rotation is None or track.spin is None or track.rotation_t is None:
            rate = np.zeros(3) if spin is None else spin
            sigma = (
                p.initial_angular_velocity_sigma_radps
                if spin is None
                else p.angular_velocity_sigma_radps
            )
            track.spin = kf.initial(np.zeros(3), noise, rate, sigma)
            track.rotation, track.rotation_t = measured, observation.t
            return
        h = observation.t - track.rotation_t
        prior = kf.predict(track.spin, h, p.angular_acceleration_noise)
        predicted = exp_so3(prior.mean[:3]) @ track.rotation  # the mean's error is w h
        error = log_so3(measured @ predicted.T)  # world-frame rotation error (3,)
        reset = kf.Gaussian(np.concatenate((np.zeros(3), prior.mean[3:])), prior.covariance)
        posterior = _fuse(reset, error, noise, spin, p.angular_velocity_sigma_radps)
        # through the quaternion: the product of many rotations drifts from orthonormal
        rotation = quat_wxyz_to_matrix(matrix_to_quat_wxyz(exp_so3(posterior.mean[:3]) @ predicted))
        track.rotation, track.rotation_t = rotation, observation.t
        track.spin = kf.Gaussian(
            np.concatenate((np.zeros(3), posterior.mean[3:])), posterior.covariance
        )

    def update_all(self, observations: Iterable[Observation]) -> None:
        """Fuse observations in the order given."""
        for observation in observations:
            self.update(observation)

    # --- prediction ---------------------------------------------------------------------
    def estimate(self, track_id: Hashable, t: float) -> TrackEstimate | None:
        """The track predicted to time ``t`` [s], or None before its first observation."""
        t = _time("t", t)
        track = self.track(track_id)
        if track.t is None or track.position is None:
            return None
        p = self.params
        age = t - track.t
        predicted = kf.predict(track.position, age, p.acceleration_noise)
        velocity = np.clip(predicted.mean[3:], -MAX_SPEED, MAX_SPEED)
        if track.rotation is None or track.spin is None or track.rotation_t is None:
            rotation, spin = track.shape.rotation, np.zeros(3)
        else:
            spin = np.clip(track.spin.mean[3:], -MAX_SPEED, MAX_SPEED)
            rotation = exp_so3(spin * (t - track.rotation_t)) @ track.rotation
        sigma = kf.largest_sigma(predicted.covariance[:3, :3])
        return TrackEstimate(predicted.mean[:3], rotation, velocity, spin, sigma, age)

    def obstacles(self, t: float) -> list[Obstacle]:
        """Snapshots of every track with data, predicted to the control time ``t`` [s],
        their margin-scaled semi-axes grown by the uncertainty (module notes), in track
        order."""
        snapshots = []
        p = self.params
        for key, track in self._tracks.items():
            estimate = self.estimate(key, t)
            if estimate is None:
                continue
            if not np.all(np.isfinite(estimate.center)):
                raise InvalidInput("t", t, "a time at which the tracks' predictions are finite")
            growth = p.margin_sigmas * estimate.position_sigma_m
            if not growth < p.max_growth_m:  # also NaN: a covariance overflowed by a huge age
                growth = p.max_growth_m
            steps = math.ceil(growth / p.growth_step_m - 1e-9)
            shape = track.grown.get(steps)
            if shape is None:  # a few dozen at most: max_growth_m / growth_step_m
                shape = track.grown[steps] = _grown(track.shape, steps * p.growth_step_m)
            snapshots.append(
                shape.with_pose(
                    estimate.center,
                    estimate.rotation,
                    estimate.linear_velocity,
                    estimate.angular_velocity,
                )
            )
        return snapshots

    def watchdog(self, t: float) -> WatchdogState:
        """Which tracks are stale or missing at ``t`` [s], and the command scale."""
        t = _time("t", t)
        stale, missing, oldest = [], [], 0.0
        for key, track in self._tracks.items():
            if track.t is None:
                missing.append(key)
                oldest = math.inf
                continue
            age = t - track.t
            oldest = max(oldest, age)
            if age > self.params.stale_after_s:
                stale.append(key)
        scale = self.params.stale_command_scale if (stale or missing) else 1.0
        return WatchdogState(scale, tuple(stale), tuple(missing), oldest)


def _grown(shape: Obstacle, growth: float) -> Obstacle:
    """``shape`` with its margin-scaled semi-axes ``eta a`` grown by ``growth`` [m]."""
    scaled = np.minimum(shape.axes * shape.margin + growth, AXIS_RANGE[1])
    return Obstacle(
        center=shape.center,
        axes=shape.axes,
        powers=shape.powers,
        orientation=shape.orientation,
        margin=scaled / shape.axes,
        reactivity=shape.reactivity,
        smoothing=shape.smoothing,
    )


def _fuse(
    prior: kf.Gaussian,
    pose_innovation: np.ndarray,
    pose_noise: np.ndarray,
    rate: np.ndarray | None,
    rate_sigma: float,
) -> kf.Gaussian:
    """The update with a pose innovation (3,), and the measured rate (3,) when given."""
    if rate is None:
        return kf.update(prior, pose_innovation, pose_noise, with_rate=False)
    noise = np.zeros((6, 6))
    noise[:3, :3] = pose_noise
    noise[3:, 3:] = rate_sigma**2 * np.eye(3)
    innovation = np.concatenate((pose_innovation, rate - prior.mean[3:]))
    return kf.update(prior, innovation, noise, with_rate=True)


class TrackedController:
    """A controller that takes observations instead of snapshots.

    ``step(q, t, observations, dt)`` fuses the observations (those that arrived since the
    last call) into ``tracker``, hands the tracker's snapshots at ``t`` to
    ``controller.step(q, t, snapshots, dt)`` and scales the joint velocities by the
    watchdog's command scale (module notes). The wrapped controller is unchanged: its
    step, and its reference, see the snapshots only (when the watchdog slows the arm,
    the controller's reference runs ahead of it and is re-anchored as for any tracking
    error).

    Attributes:
        controller: Anything with ``step(q, t, obstacles, dt)`` (and optionally
            ``reset()``), e.g. a :class:`rwoa.control.WholeBodyController`.
        tracker: The tracker that holds the tracks.
        last_watchdog: The watchdog's state at the last step (None before the first).
    """

    def __init__(self, controller: Any, tracker: Tracker) -> None:
        if not callable(getattr(controller, "step", None)):
            raise InvalidInput("controller", controller, "an object with step(q, t, obstacles, dt)")
        if not isinstance(tracker, Tracker):
            raise InvalidInput("tracker", tracker, "an rwoa.tracking.Tracker")
        self.controller = controller
        self.tracker = tracker
        self.last_watchdog: WatchdogState | None = None

    def reset(self) -> None:
        """Reset the controller (if it can) and forget every observation."""
        if hasattr(self.controller, "reset"):
            self.controller.reset()
        self.tracker.reset()
        self.last_watchdog = None

    def step(
        self, q: np.ndarray, t: float, observations: Iterable[Observation], dt: float
    ) -> np.ndarray:
        """The joint-velocity command (n,) for ``q`` at ``t`` [s] from the new observations."""
        self.tracker.update_all(observations)
        watchdog = self.tracker.watchdog(t)
        self.last_watchdog = watchdog
        command = np.asarray(self.controller.step(q, t, self.tracker.obstacles(t), dt), dtype=float)
        return command if watchdog.command_scale == 1.0 else command * watchdog.command_scale


__all__ = [
    "Observation",
    "Track",
    "TrackEstimate",
    "TrackedController",
    "Tracker",
    "TrackerParams",
    "WatchdogState",
]
