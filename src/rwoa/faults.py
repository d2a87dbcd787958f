"""Fault injection: what goes wrong between the world and the controller.

:class:`Faults` names the faults (the ``[faults]`` table of a scenario file and
``--fault KEY=VALUE`` on the CLI). In an episode with faults
(:func:`rwoa.sim.run_episode`'s ``faults``), the controller no longer gets the
obstacles' true states: an :class:`Observer` turns them into faulty timestamped
:class:`rwoa.tracking.Observation` s, one per obstacle and control step, a
:class:`rwoa.tracking.Tracker` turns those into snapshots at the control time, and an
:class:`Actuator` scales and lags the joint velocities on their way to the simulator.
The simulator, and the metrics, keep the true obstacles.

The fault model, per control step at time ``t``:

- ``delay_s``: the observation is of the state at ``t - delay_s`` and is stamped with that
  time (a timestamped sensor; the tracker predicts to ``t``). Motion models give states
  before 0, so a delayed sensor has data from the first step.
- ``noise_m``: Gaussian noise of sigma ``noise_m`` [m] on each coordinate of the center;
  the observation states its covariance as ``max(noise_m, 1 mm)^2 I`` (a sensor's
  stated accuracy).
- ``velocity_withheld``: observations carry no velocities (the tracker estimates them).
- ``velocity_error``: reported velocities are ``(1 + velocity_error)`` times the true
  ones (linear and angular; a relative bias, > -1).
- ``dropout_s``: dropouts start at random, :data:`DROPOUT_RATE_HZ` per second on average
  (each control step with probability ``rate * dt``); during one, for ``dropout_s``, no
  observation arrives for any obstacle.
- ``actuation_scale``: the joints move at this factor of the command (> 0).
- ``actuation_lag_s``: and follow it with a first-order lag of this time constant [s]
  (``dq += (1 - exp(-dt / lag)) (scale dq_cmd - dq)`` once per control step).
- ``seed``: seed of the noise and the dropouts.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

import numpy as np

from rwoa.errors import InvalidInput
from rwoa.obstacles import MovingObstacle
from rwoa.tracking.tracker import Observation, TrackerParams

DROPOUT_RATE_HZ = 1.0
"""Mean number of dropouts per second when ``dropout_s > 0``."""
MAX_DELAY_S = 10.0
"""Largest ``delay_s``, ``dropout_s`` and ``actuation_lag_s`` accepted [s]."""
MAX_NOISE_M = 10.0
"""Largest ``noise_m`` accepted [m]."""


def _real(name: str, value: Any, low: float, high: float, low_open: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise InvalidInput(name, value, f"a number in {'(' if low_open else '['}{low:g}, {high:g}]")
    number = float(value)
    if not math.isfinite(number) or number > high or number < low or (low_open and number == low):
        raise InvalidInput(name, value, f"a number in {'(' if low_open else '['}{low:g}, {high:g}]")
    return number


@dataclass(frozen=True)
class Faults:
    """Observation and actuation faults (module notes). The defaults are no fault.

    Attributes:
        noise_m: Position noise sigma [m], in [0, 10].
        delay_s: Observation latency [s], in [0, 10].
        velocity_withheld: Observations carry no velocity.
        velocity_error: Relative error of reported velocities, in (-1, 10].
        dropout_s: Length of each random dropout [s], in [0, 10] (0: none).
        actuation_scale: Factor of the command the joints achieve, in (0, 10].
        actuation_lag_s: Time constant of the joints' first-order lag [s], in [0, 10].
        seed: Seed of the random faults, an integer >= 0.
    """

    noise_m: float = 0.0
    delay_s: float = 0.0
    velocity_withheld: bool = False
    velocity_error: float = 0.0
    dropout_s: float = 0.0
    actuation_scale: float = 1.0
    actuation_lag_s: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "noise_m", _real("noise_m", self.noise_m, 0.0, MAX_NOISE_M))
        set_(self, "delay_s", _real("delay_s", self.delay_s, 0.0, MAX_DELAY_S))
        if not isinstance(self.velocity_withheld, bool | np.bool_):
            raise InvalidInput("velocity_withheld", self.velocity_withheld, "true or false")
        set_(self, "velocity_withheld", bool(self.velocity_withheld))
        set_(self, "velocity_error", _real("velocity_error", self.velocity_error, -1.0, 10.0, True))
        set_(self, "dropout_s", _real("dropout_s", self.dropout_s, 0.0, MAX_DELAY_S))
        set_(
            self, "actuation_scale", _real("actuation_scale", self.actuation_scale, 0.0, 10.0, True)
        )
        set_(
            self,
            "actuation_lag_s",
            _real("actuation_lag_s", self.actuation_lag_s, 0.0, MAX_DELAY_S),
        )
        seed = self.seed
        if (
            isinstance(seed, bool)
            or not isinstance(seed, int | np.integer)
            or not 0 <= seed < 2**63
        ):
            raise InvalidInput("seed", seed, "an integer >= 0")
        set_(self, "seed", int(seed))

    @property
    def observation_faults(self) -> bool:
        """Whether any fault acts on the observations."""
        return bool(
            self.noise_m or self.delay_s or self.velocity_withheld or self.velocity_error
            or self.dropout_s
        )  # fmt: skip

    @property
    def actuation_faults(self) -> bool:
        """Whether any fault acts on the joints."""
        return self.actuation_scale != 1.0 or self.actuation_lag_s > 0.0

    def to_dict(self) -> dict[str, Any]:
        """The faults as a JSON-ready dictionary (every field)."""
        return asdict(self)

    def replace(self, **changes: Any) -> Faults:
        """A copy with ``changes`` (field names checked)."""
        values = self.to_dict()
        for key, value in changes.items():
            if key not in values:
                raise InvalidInput(f"faults.{key}", value, f"one of {sorted(values)}")
            values[key] = value
        return Faults(**values)

    def tracker_params(self, base: TrackerParams | None = None) -> TrackerParams:
        """Tracker settings for these faults: ``base`` with the stated sensor noise."""
        base = TrackerParams() if base is None else base
        return replace(base, position_sigma_m=max(self.noise_m, 0.001))


_FIELDS = {f.name: f.type for f in fields(Faults)}


def faults_from_table(table: Any, path: str = "faults") -> Faults:
    """:class:`Faults` from a TOML table (``[faults]`` of a scenario file); errors name
    ``faults.<key>``."""
    if not isinstance(table, dict):
        raise InvalidInput(path, table, "a table of faults")
    for key in table:
        if key not in _FIELDS:
            raise InvalidInput(f"{path}.{key}", table[key], f"one of {sorted(_FIELDS)}")
    try:
        return Faults(**table)
    except InvalidInput as exc:
        raise InvalidInput(f"{path}.{exc.field}", exc.value, exc.allowed) from None


def _parse_value(key: str, text: str) -> Any:
    text = text.strip()
    if key == "velocity_withheld":
        lowered = text.lower()
        if lowered in ("true", "1", "yes"):
            return True
        if lowered in ("false", "0", "no"):
            return False
        raise InvalidInput(f"--fault {key}", text, "true or false")
    if key == "seed":
        try:
            return int(text)
        except ValueError:
            raise InvalidInput(f"--fault {key}", text, "an integer >= 0") from None
    try:
        return float(text)
    except ValueError:
        raise InvalidInput(f"--fault {key}", text, "a number") from None


def faults_from_pairs(pairs: Iterable[str], base: Faults | None = None) -> Faults:
    """``base`` (no faults by default) with ``KEY=VALUE`` strings applied in order
    (``--fault delay_s=0.2 --fault velocity_withheld=true``)."""
    values = (Faults() if base is None else base).to_dict()
    for pair in pairs:
        if not isinstance(pair, str) or "=" not in pair:
            raise InvalidInput("--fault", pair, f"KEY=VALUE with KEY one of {sorted(_FIELDS)}")
        key, _, text = pair.partition("=")
        key = key.strip()
        if key not in _FIELDS:
            raise InvalidInput("--fault", pair, f"KEY=VALUE with KEY one of {sorted(_FIELDS)}")
        values[key] = _parse_value(key, text)
    try:
        return Faults(**values)
    except InvalidInput as exc:
        raise InvalidInput(f"--fault {exc.field}", exc.value, exc.allowed) from None


class Observer:
    """The faulty sensor: true obstacle states -> timestamped observations (module notes).

    Args:
        faults: The faults.
        obstacles: The true moving obstacles; observation ``track_id`` k is obstacle k.
        dt: The control period [s] (the dropout probability per call is ``rate * dt``).
    """

    def __init__(self, faults: Faults, obstacles: Sequence[MovingObstacle], dt: float) -> None:
        self.faults = faults
        self.obstacles = tuple(obstacles)
        self.dt = float(dt)
        self._rng = np.random.default_rng(faults.seed)
        self._dropout_until = -math.inf
        self.dropped = 0  # calls that delivered nothing

    def observe(self, t: float) -> list[Observation]:
        """The observations that arrive at control time ``t`` [s]."""
        f = self.faults
        if f.dropout_s > 0.0:
            if t >= self._dropout_until and self._rng.random() < DROPOUT_RATE_HZ * self.dt:
                self._dropout_until = t + f.dropout_s
            if t < self._dropout_until:
                self.dropped += 1
                return []
        stamp = t - f.delay_s
        sigma = max(f.noise_m, 0.001)
        covariance = sigma * sigma * np.eye(3)
        observations = []
        for k, moving in enumerate(self.obstacles):
            state = moving.motion.state(stamp)
            center = np.asarray(state.center, dtype=float)
            if f.noise_m > 0.0:
                center = center + self._rng.normal(0.0, f.noise_m, 3)
            factor = 1.0 + f.velocity_error
            observations.append(
                Observation(
                    track_id=k,
                    t=stamp,
                    center=center,
                    orientation=state.rotation,
                    linear_velocity=None if f.velocity_withheld else factor * state.linear_velocity,
                    angular_velocity=None
                    if f.velocity_withheld
                    else factor * state.angular_velocity,
                    covariance=covariance,
                )
            )
        return observations


class Actuator:
    """The faulty joints: the command scaled by ``actuation_scale`` and followed with a
    first-order lag of ``actuation_lag_s`` (module notes), at the control period ``dt`` [s]."""

    def __init__(self, faults: Faults, dt: float) -> None:
        self.scale = faults.actuation_scale
        lag = faults.actuation_lag_s
        self.blend = 1.0 if lag == 0.0 else 1.0 - math.exp(-float(dt) / lag)
        self._velocity: np.ndarray | None = None

    def apply(self, dq_cmd: np.ndarray) -> np.ndarray:
        """The joint velocities (n,) the joints achieve for the command ``dq_cmd`` (n,)."""
        target = self.scale * np.asarray(dq_cmd, dtype=float)
        if self._velocity is None:
            self._velocity = np.zeros_like(target) if self.blend < 1.0 else target
        self._velocity = self._velocity + self.blend * (target - self._velocity)
        return self._velocity


__all__ = [
    "DROPOUT_RATE_HZ",
    "Actuator",
    "Faults",
    "Observer",
    "faults_from_pairs",
    "faults_from_table",
]
