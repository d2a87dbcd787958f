"""Obstacle feeds: where a running drive gets its :class:`~rwoa.tracking.Observation`\\ s.

A feed is polled once per robot cycle, in the cycle (pylibfranka keeps the GIL while it
waits for the robot, so nothing runs beside the loop): :meth:`ObstacleSource.poll` returns
what arrived since the last poll, with bounded work, and never blocks. Times are the
drive's clock: seconds since the drive's origin (:meth:`ObstacleSource.start`), the same
clock the tracker and the controller see.

Two feeds are shipped:

* :class:`ScriptedFeed` plays a scenario's obstacle motions in wall-clock time (demos,
  tests): at ``rate_hz`` it measures every obstacle exactly, at the time of the poll, the
  N obstacles spread over the period (obstacle j at phase j / N).
  Before :meth:`ScriptedFeed.begin` (the scenario's start) the obstacles wait at their
  starting poses.
* :class:`NetworkFeed` subscribes to a ZeroMQ PUB socket (``tcp://HOST:PORT``) that any
  perception or motion-capture process publishes to, one JSON message per observation:

  .. code-block:: json

      {"schema": "rwoa.observation/1", "id": "obstacle 1", "t": 1766543210.123,
       "center": [0.4, 0.1, 0.5],
       "quat_wxyz": [1, 0, 0, 0], "linear_velocity": [0, -0.5, 0],
       "angular_velocity": [0, 0, 0], "covariance": [[1e-4, 0, 0], [0, 1e-4, 0], [0, 0, 1e-4]]}

  ``id`` names an obstacle of the scenario (its ``name``; its index as a string where it
  has none), ``t`` is when the pose was *measured*, in Unix time [s] (``time.time()`` on a
  clock shared with the robot's computer: the same machine, or one synchronized by
  PTP/NTP), ``center`` is [m] in the robot's base frame; the other fields are optional
  (:class:`~rwoa.tracking.Observation`). A message that is malformed (not JSON, not an
  object, a missing or mistyped field, another schema), non-finite, from the future (more
  than ``future_tolerance_s`` ahead of the drive's clock), for an unknown obstacle, older
  than that obstacle's newest, or part of a flood (a track's messages closer together than
  ``1 / max_rate_hz``) is dropped and counted (:class:`FeedStats`, written to
  ``drive.json``); it never reaches the tracker. At most ``max_messages_per_poll``
  messages are read per cycle; the rest wait in the socket's queue (at most ``queue``
  messages, beyond which ZeroMQ drops the newest, uncounted).
"""

from __future__ import annotations

import json
import math
from collections.abc import Hashable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from rwoa.errors import InvalidInput, RwoaError
from rwoa.obstacles import MovingObstacle
from rwoa.tracking import Observation

SCHEMA = "rwoa.observation/1"
"""The ``schema`` value of every :class:`NetworkFeed` message."""

DROP_REASONS = ("malformed", "non_finite", "invalid", "future", "unknown", "old", "flood")
"""Why a feed drops a message (the keys of :attr:`FeedStats.dropped`)."""


@dataclass
class FeedStats:
    """What a feed received, accepted and dropped (by reason, :data:`DROP_REASONS`)."""

    received: int = 0
    accepted: int = 0
    dropped: dict[str, int] = field(default_factory=lambda: dict.fromkeys(DROP_REASONS, 0))
    polls_at_cap: int = 0  # polls that stopped at max_messages_per_poll with more waiting

    def to_dict(self) -> dict[str, Any]:
        return {
            "received": self.received,
            "accepted": self.accepted,
            "dropped": dict(self.dropped),
            "dropped_total": sum(self.dropped.values()),
            "polls_at_cap": self.polls_at_cap,
        }


class ObstacleSource(Protocol):
    """What the drive loop polls (module notes)."""

    stats: FeedStats

    def start(self, origin_unix_s: float) -> None:
        """Open; the drive's clock is ``time.time() - origin_unix_s`` [s]."""
        ...

    def poll(self, now: float) -> Sequence[Observation]:
        """The observations that arrived since the last poll, at drive time ``now``."""
        ...

    def close(self) -> None: ...


def track_names(obstacles: Sequence[MovingObstacle], names: Sequence[str] | None) -> list[str]:
    """The feed's id of each obstacle: its scenario name, or its index as a string."""
    if names is None:
        return [str(i) for i in range(len(obstacles))]
    if len(names) != len(obstacles) or len(set(names)) != len(names):
        raise InvalidInput("names", names, f"{len(obstacles)} distinct obstacle names")
    return [str(name) for name in names]


class ScriptedFeed:
    """A scenario's obstacle motions played in wall-clock time (module notes).

    Args:
        obstacles: The scenario's moving obstacles.
        names: Their track ids (default ``"0"``, ``"1"``, ...).
        rate_hz: Measurements per second of every obstacle.
    """

    def __init__(
        self,
        obstacles: Sequence[MovingObstacle],
        names: Sequence[str] | None = None,
        rate_hz: float = 100.0,
    ) -> None:
        if not (isinstance(rate_hz, int | float) and 0 < rate_hz <= 1000):
            raise InvalidInput("rate_hz", rate_hz, "a feed rate in (0, 1000] Hz")
        self.obstacles = tuple(obstacles)
        self.names = track_names(self.obstacles, names)
        self.period_s = 1.0 / float(rate_hz)
        self.stats = FeedStats()
        self.begin_s: float | None = None  # drive time of the scenario's t = 0
        # obstacle j is measured at phase j / N of the period: one observation a cycle
        # (about 30 us to build and validate each) instead of N in one cycle
        count = max(len(self.obstacles), 1)
        self._offset_s = np.arange(len(self.obstacles)) * self.period_s / count
        self._next_s = np.full(len(self.obstacles), -math.inf)

    def start(self, origin_unix_s: float) -> None:
        self._next_s[:] = -math.inf

    def begin(self, now: float) -> None:
        """The scenario starts at drive time ``now``: the obstacles start moving."""
        self.begin_s = now

    def scenario_time(self, now: float) -> float:
        """The scenario's time at drive time ``now`` (0 before :meth:`begin`)."""
        return 0.0 if self.begin_s is None else now - self.begin_s

    def poll(self, now: float) -> list[Observation]:
        due = np.flatnonzero(self._next_s <= now + 1e-6)  # 1 us: times on the cycle grid
        if due.size == 0:
            return []
        t = self.scenario_time(now)
        moving = self.begin_s is not None
        observations = []
        for j in due.tolist():
            if self._next_s[j] == -math.inf:  # first poll: stagger from here
                self._next_s[j] = now + self._offset_s[j]
                if self._offset_s[j] > 0.0:
                    continue
            # the next one a period on, without catching up after a late poll
            following = self._next_s[j] + self.period_s
            self._next_s[j] = following if following > now + 1e-6 else now + self.period_s
            state = self.obstacles[j].motion.state(t)
            observations.append(
                Observation(
                    self.names[j],
                    now,
                    state.center,
                    state.rotation if state.orientation is None else state.orientation,
                    state.linear_velocity if moving else np.zeros(3),
                    state.angular_velocity if moving else np.zeros(3),
                )
            )
        self.stats.received += len(observations)
        self.stats.accepted += len(observations)
        return observations

    def close(self) -> None:
        return None


def _vector(message: dict, key: str, shape: tuple[int, ...], required: bool) -> Any:
    """``message[key]`` as a float array of ``shape``; None if absent and optional.
    Raises KeyError/TypeError/ValueError (malformed) or ArithmeticError (non-finite)."""
    value = message.get(key)
    if value is None:
        if required:
            raise KeyError(key)
        return None
    if not isinstance(value, list):
        raise TypeError(key)
    array = np.array(value, dtype=float)  # ValueError/TypeError for ragged or non-numbers
    if array.shape != shape:
        raise ValueError(key)
    if not np.isfinite(array).all():
        raise ArithmeticError(key)
    return array


def parse_message(payload: bytes, origin_unix_s: float) -> tuple[Observation | None, str | None]:
    """One :class:`NetworkFeed` message as an observation on the drive's clock, or
    ``(None, reason)`` with a reason of :data:`DROP_REASONS` (the checks that need the
    feed's state, future, unknown, old and flood, are the feed's)."""
    try:
        message = json.loads(payload)
        if not isinstance(message, dict) or message.get("schema") != SCHEMA:
            return None, "malformed"
        track_id, stamp = message.get("id"), message.get("t")
        if not isinstance(track_id, str) or isinstance(stamp, bool):
            return None, "malformed"
        if not isinstance(stamp, int | float):
            return None, "malformed"
        if not math.isfinite(stamp):
            return None, "non_finite"
        center = _vector(message, "center", (3,), True)
        quat = _vector(message, "quat_wxyz", (4,), False)
        velocity = _vector(message, "linear_velocity", (3,), False)
        spin = _vector(message, "angular_velocity", (3,), False)
        covariance = _vector(message, "covariance", (3, 3), False)
    except ArithmeticError:
        return None, "non_finite"
    except (ValueError, TypeError, KeyError, UnicodeDecodeError, RecursionError):
        return None, "malformed"  # json.JSONDecodeError is a ValueError
    if abs(stamp - origin_unix_s) > 1e8:
        return None, "invalid"
    try:
        observation = Observation(
            track_id, stamp - origin_unix_s, center, quat, velocity, spin, covariance
        )
    except RwoaError:  # a zero quaternion, a covariance not positive definite, a huge speed
        return None, "invalid"
    return observation, None


class NetworkFeed:
    """Observations from a ZeroMQ PUB socket (module notes).

    Args:
        endpoint: The publisher's address, ``tcp://HOST:PORT`` (or any ZeroMQ endpoint).
        names: The known track ids (the scenario's obstacle names).
        max_messages_per_poll: At most this many messages are read per cycle.
        max_rate_hz: A track's messages closer together than ``1 / max_rate_hz`` (by
            their measurement times) are a flood: dropped.
        future_tolerance_s: A message measured more than this [s] after the drive's
            clock is from the future: dropped (clock skew between the machines).
        queue: The socket's receive queue [messages] (ZeroMQ's ``RCVHWM``).
    """

    def __init__(
        self,
        endpoint: str,
        names: Sequence[str],
        max_messages_per_poll: int = 16,
        max_rate_hz: float = 1000.0,
        future_tolerance_s: float = 0.005,
        queue: int = 1000,
    ) -> None:
        if not isinstance(endpoint, str) or "://" not in endpoint:
            raise InvalidInput("endpoint", endpoint, "a ZeroMQ endpoint such as tcp://HOST:PORT")
        if not (isinstance(max_messages_per_poll, int) and 1 <= max_messages_per_poll <= 1000):
            raise InvalidInput("max_messages_per_poll", max_messages_per_poll, "1 to 1000")
        if not (isinstance(max_rate_hz, int | float) and 0 < max_rate_hz <= 1e5):
            raise InvalidInput("max_rate_hz", max_rate_hz, "a rate in (0, 1e5] Hz")
        if not (isinstance(future_tolerance_s, int | float) and 0 <= future_tolerance_s <= 1):
            raise InvalidInput("future_tolerance_s", future_tolerance_s, "[0, 1] s")
        self.endpoint = endpoint
        self.names = frozenset(str(name) for name in names)
        self.max_messages_per_poll = max_messages_per_poll
        self.min_interval_s = 1.0 / float(max_rate_hz)
        self.future_tolerance_s = float(future_tolerance_s)
        self.queue = int(queue)
        self.stats = FeedStats()
        self.origin_unix_s = 0.0
        self._newest: dict[Hashable, float] = {}
        self._socket: Any = None
        self._context: Any = None

    def start(self, origin_unix_s: float) -> None:
        import zmq

        self.origin_unix_s = float(origin_unix_s)
        if self._socket is None:
            self._context = zmq.Context.instance()
            socket = self._context.socket(zmq.SUB)
            socket.setsockopt(zmq.RCVHWM, self.queue)
            socket.setsockopt(zmq.LINGER, 0)
            socket.setsockopt(zmq.SUBSCRIBE, b"")
            try:
                socket.connect(self.endpoint)
            except zmq.ZMQError as error:
                socket.close()
                raise InvalidInput(
                    "endpoint", self.endpoint, f"a ZeroMQ endpoint ({error})"
                ) from None
            self._socket = socket
            self._again = zmq.Again
            self._noblock = zmq.NOBLOCK

    def poll(self, now: float) -> list[Observation]:
        socket = self._socket
        if socket is None:
            return []
        observations: list[Observation] = []
        stats, dropped = self.stats, self.stats.dropped
        for _ in range(self.max_messages_per_poll):
            try:
                payload = socket.recv(self._noblock)
            except self._again:
                return observations
            stats.received += 1
            observation, reason = parse_message(payload, self.origin_unix_s)
            if observation is not None:
                reason = self._admit(observation, now)
            if reason is not None:
                dropped[reason] += 1
                continue
            stats.accepted += 1
            observations.append(observation)  # type: ignore[arg-type]
        stats.polls_at_cap += 1
        return observations

    def _admit(self, observation: Observation, now: float) -> str | None:
        """None if ``observation`` may reach the tracker, else why not."""
        key = observation.track_id
        if key not in self.names:
            return "unknown"
        if observation.t > now + self.future_tolerance_s:
            return "future"
        newest = self._newest.get(key)
        if newest is not None:
            if observation.t < newest:
                return "old"
            if observation.t - newest < self.min_interval_s:
                return "flood"
        self._newest[key] = observation.t
        return None

    def close(self) -> None:
        if self._socket is not None:
            self._socket.close(0)
            self._socket = None


__all__ = [
    "DROP_REASONS",
    "SCHEMA",
    "FeedStats",
    "NetworkFeed",
    "ObstacleSource",
    "ScriptedFeed",
    "parse_message",
    "track_names",
]
