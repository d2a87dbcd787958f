"""The drive's cycle, apart from the robot's client: what is done between ``readOnce`` and
``writeOnce``.

:class:`DriveLoop` is handed the measured joints once per robot cycle and returns the
joint-velocity command. It goes through four phases, all inside one velocity-control
motion:

1. ``move``: from where the arm is to the scenario's start ``q0``, along a quintic in
   joint space whose duration keeps every joint within ``move_fraction`` of its velocity
   and acceleration limits, plus a feedback term (``move_gain`` [1/s]) on the reported
   joints; done when every joint is within ``start_tolerance_rad``.
2. ``wait``: at rest until every obstacle track has fresh data (at most
   ``feed_timeout_s``).
3. ``run``: the scenario. Its clock starts here (a :class:`~rwoa.hardware.feeds.ScriptedFeed`
   starts its motions too). Every ``every``-th cycle the tracked controller steps: the
   observations polled since its last step go into the tracker, the tracker's snapshots
   at the drive time into the controller, with ``dt = every`` cycles. Between steps the
   target is held, and every cycle the :class:`~rwoa.hardware.shaping.CommandShaper`
   moves the command toward it within the velocity, acceleration and jerk limits.
4. ``stop``: the target is zero; once the shaper is at rest and the reported joints
   too (``rest_speed_radps``, or after ``rest_timeout_s``) the loop says ``finished`` (the
   caller sends ``motion_finished``).

Before the motion, :meth:`DriveLoop.warm_up` steps the controller a few times so that
nothing compiles inside it.

Every way out of ``run`` goes through ``stop`` and names its reason in one line
(:attr:`DriveLoop.stop_reason`): the scenario's end, :meth:`DriveLoop.request_stop` (Ctrl-C),
a controller exception, the tracker's watchdog (a stale feed), a full log. A libfranka
error ends the motion on the robot's side; the caller records it
(:meth:`DriveLoop.record_error`).

The cycle allocates little and never logs or does I/O: each cycle writes one row of
preallocated arrays (:class:`DriveLog`).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from rwoa._validate import finite_array
from rwoa.errors import InvalidInput
from rwoa.hardware.shaping import CommandShaper

if TYPE_CHECKING:
    from rwoa.hardware.feeds import ObstacleSource
    from rwoa.tracking import TrackedController

MOVE, WAIT, RUN, STOP = 0, 1, 2, 3
PHASES = ("move", "wait", "run", "stop")


@dataclass(frozen=True)
class DriveSettings:
    """How the loop drives (module notes).

    Attributes:
        every: The controller steps every ``every``-th robot cycle (1 to 100).
        period_s: The robot's cycle [s] (libfranka: 1 ms).
        limit_fraction: The fraction of the datasheet's velocity, acceleration and jerk
            limits the command may use (the shaper's).
        move_fraction: The fraction of the velocity and acceleration limits for the
            move to the start.
        move_gain: Feedback gain [1/s] on the joint error during the move.
        start_tolerance_rad: The move ends with every joint this close to ``q0`` [rad].
        move_timeout_s: Extra time [s] past the quintic's end to reach the tolerance.
        feed_timeout_s: The longest wait [s] for the first fresh data of every track.
        rest_speed_radps: The stop ends (``motion_finished``) once the command is at rest
            and every reported joint is slower than this [rad/s] ...
        rest_timeout_s: ... or the command has been at rest this long [s].
    """

    every: int = 1
    period_s: float = 0.001
    limit_fraction: float = 0.9
    move_fraction: float = 0.25
    move_gain: float = 10.0
    start_tolerance_rad: float = 5e-3
    move_timeout_s: float = 3.0
    feed_timeout_s: float = 5.0
    rest_speed_radps: float = 0.02
    rest_timeout_s: float = 1.0

    def __post_init__(self) -> None:
        if not (isinstance(self.every, int) and 1 <= self.every <= 100):
            raise InvalidInput("every", self.every, "a whole number of cycles, 1 to 100")
        for name, low, high in (
            ("period_s", 1e-4, 0.1),
            ("limit_fraction", 1e-3, 1.0),
            ("move_fraction", 1e-3, 1.0),
            ("move_gain", 0.0, 100.0),
            ("start_tolerance_rad", 1e-5, 0.1),
            ("move_timeout_s", 0.0, 60.0),
            ("feed_timeout_s", 0.0, 600.0),
            ("rest_speed_radps", 1e-5, 1.0),
            ("rest_timeout_s", 0.0, 10.0),
        ):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and low <= value <= high):
                raise InvalidInput(name, value, f"a number in [{low:g}, {high:g}]")


def _touched(shape: int | tuple[int, ...], dtype: type = float) -> np.ndarray:
    """A zero array whose memory is written now. ``np.zeros`` maps pages that the kernel
    fills on their first write, in the motion: a 2 MB huge page of ``observed_center``
    every 8738 rows (240 bytes a row with 10 tracks) stalled a cycle 4-5 ms."""
    array: np.ndarray = np.empty(shape, dtype=dtype)
    array.fill(0)
    return array


class DriveLog:
    """Preallocated per-cycle arrays (``capacity`` cycles, ``n`` joints, ``N`` tracks),
    their memory written before the motion (:func:`_touched`)."""

    def __init__(self, capacity: int, n: int, tracks: int) -> None:
        self.capacity = capacity
        self.count = 0
        self.t = _touched(capacity)  # drive time at readOnce's return [s]
        self.phase = _touched(capacity, dtype=np.int8)
        self.q = _touched((capacity, n))  # reported joints [rad]
        self.dq = _touched((capacity, n))  # reported velocities [rad/s]
        self.dq_cmd = _touched((capacity, n))  # what was sent [rad/s]
        self.dq_target = _touched((capacity, n))  # the controller's last target [rad/s]
        self.robot_period_s = _touched(capacity)  # readOnce's duration [s]
        self.period_ns = _touched(capacity, dtype=np.int64)  # readOnce to readOnce, wall
        self.work_ns = _touched(capacity, dtype=np.int64)  # readOnce's return to the command
        self.step_ns = _touched(capacity, dtype=np.int64)  # the tracked step (0: no step)
        self.observed_center = _touched((capacity, tracks, 3))  # newest observation [m]
        self.observed_quat = _touched((capacity, tracks, 4))
        self.observed_quat[..., 0] = 1.0
        # a feed message's measurement to the command that first used it [s]
        self.latency_s = _touched(max(1, min(capacity * tracks, 1_000_000)))
        self.latency_count = 0

    def rows(self) -> slice:
        """The rows written so far."""
        return slice(0, self.count)


class DriveLoop:
    """The robot-independent cycle (module notes).

    Args:
        controller: A :class:`~rwoa.tracking.TrackedController` (its tracker's track ids
            are the source's names).
        source: The obstacle feed.
        q0: The scenario's start (n,) [rad].
        duration_s: The scenario's duration [s].
        shaper: The command shaper (the robot's limits).
        settings: :class:`DriveSettings`.
        capacity: Cycles the log holds; the loop stops when it is full.
    """

    def __init__(
        self,
        controller: TrackedController,
        source: ObstacleSource,
        q0: np.ndarray,
        duration_s: float,
        shaper: CommandShaper,
        settings: DriveSettings | None = None,
        capacity: int | None = None,
    ) -> None:
        self.controller = controller
        self.tracker = controller.tracker
        self.source = source
        self.q0 = finite_array("q0", q0, (shaper.dof,))
        if not (isinstance(duration_s, int | float) and 0 < duration_s <= 3600):
            raise InvalidInput("duration_s", duration_s, "a duration in (0, 3600] s")
        self.duration_s = float(duration_s)
        self.shaper = shaper
        self.settings = DriveSettings() if settings is None else settings
        p = self.settings
        if capacity is None:  # the scenario, the move, the wait and the stop, with room
            extra = 3 * p.move_timeout_s + p.feed_timeout_s + 30.0
            capacity = int((self.duration_s + extra) / p.period_s)
        self.track_ids = tuple(self.tracker.track_ids)
        self._track_index = {key: i for i, key in enumerate(self.track_ids)}
        self.log = DriveLog(capacity, shaper.dof, len(self.track_ids))
        self.phase = MOVE
        self.stop_reason: str | None = None
        self.error: str | None = None
        self.run_start_s: float | None = None
        self.run_first_row: int | None = None
        self.steps = 0
        self.step_errors = 0
        self._target = np.zeros(shaper.dof)
        self._pending: list[Any] = []
        self._cycle_in_run = 0
        self._move: tuple[float, np.ndarray, np.ndarray, float] | None = None
        self._phase_start_s = 0.0
        self._last_read_ns = 0
        self._stop_requested: str | None = None
        self._stop_start_s: float | None = None
        self.origin_unix_s = 0.0
        self.newest_observation_s = -float("inf")  # drive time of the newest data [s]

    # --- outside the cycle ----------------------------------------------------------------
    def start(self, origin_unix_s: float) -> None:
        """Open the feed; the drive's clock is ``time.time() - origin_unix_s`` [s]."""
        self.origin_unix_s = float(origin_unix_s)
        self.source.start(self.origin_unix_s)

    def warm_up(
        self, rehearsal: Sequence[Any] = (), rehearsal_s: float = 5.0, steps: int = 12
    ) -> None:
        """Run the tracked controller and the shaper before the motion, then forget it
        all, so that nothing compiles (or loads from numba's cache) inside the motion:
        the first step compiled for 1.9 s (1914 missed cycles), the first step with a
        near pair of ``predictive`` loaded a kernel for 3-4 ms, the shaper's first cycle
        2.9 ms, a tracker call of its own in the wait 9.4 ms (it now uses the tracked
        controller's).

        Two parts: ``steps`` steps at ``q0`` with every track observed first 2 m above
        the EE, then closer to it; then a rehearsal of ``rehearsal_s`` [s] of the
        scenario (``rehearsal``: its moving obstacles, one per track, observed exactly)
        on a perfect robot, at the loop's controller rate. Then the controller is reset
        and its strategy prepared (:meth:`_prepare`)."""
        from rwoa.tracking import Observation

        robot = getattr(self.controller.controller, "robot", None)
        ee = np.zeros(3) if robot is None else np.asarray(robot.ee_position(self.q0))
        dt = self.settings.every * self.settings.period_s
        keys = self.track_ids
        try:
            for k in range(steps):
                t = -100.0 + k * dt
                height = 2.0 * (1.0 - k / max(steps - 1, 1)) + 0.05
                observations = [
                    Observation(key, t, ee + np.array([0.05 * i, 0.0, height]), None, np.zeros(3))
                    for i, key in enumerate(keys)
                ]
                self.controller.step(self.q0, t, observations, dt)
            self.controller.reset()
            moving = list(rehearsal) if len(rehearsal) == len(keys) else []
            q = self.q0.copy()
            limits = self.shaper.dq_max
            for k in range(int(min(rehearsal_s, self.duration_s) / dt) if moving else 0):
                t = k * dt
                observations = []
                for key, obstacle in zip(keys, moving, strict=True):
                    state = obstacle.motion.state(t)
                    observations.append(
                        Observation(key, t, state.center, state.rotation, state.linear_velocity)
                    )
                command = self.controller.step(q, t, observations, dt)
                q = q + np.clip(command, -limits, limits) * dt
        except Exception:  # warming only: the motion's own steps report errors
            pass
        self.controller.reset()
        self._prepare()
        self.shaper.step(np.zeros(self.shaper.dof))  # its kernel, loaded from numba's cache
        self.shaper.reset()

    def _prepare(self) -> None:
        """The strategy's one-off work for the goal (``prepare``, e.g. ``predictive``'s
        goal posture), done at ``q0`` before the motion."""
        inner = self.controller.controller
        prepare = getattr(getattr(inner, "strategy", None), "prepare", None)
        if prepare is None:
            return
        robot = inner.robot
        rotation = inner.goal_rotation
        if rotation is None:
            rotation = robot.ee_pose(self.q0).rotation
        prepare(robot, self.q0, inner.ds.attractor, rotation)

    def request_stop(self, reason: str) -> None:
        """Stop smoothly at the next cycle (safe to call from a signal handler)."""
        if self._stop_requested is None:
            self._stop_requested = reason

    def record_error(self, message: str) -> None:
        """A libfranka error ended the motion (the robot stopped on its own)."""
        self.error = message
        if self.stop_reason is None:
            self.stop_reason = "libfranka error"

    # --- the cycle --------------------------------------------------------------------------
    def cycle(
        self, q: np.ndarray, dq: np.ndarray, robot_period_s: float, now: float
    ) -> tuple[np.ndarray, bool]:
        """The command (n,) [rad/s] for the joints ``q`` and velocities ``dq`` reported at
        drive time ``now`` [s] (``robot_period_s``: readOnce's duration), and whether the
        motion is finished (then the command is zero)."""
        read_ns = time.perf_counter_ns()
        log = self.log
        row = log.count
        if row >= log.capacity:  # the last row is kept for the stop
            row = log.capacity - 1
            self._stop("the log is full")
        else:
            log.count += 1
        observations = self.source.poll(now)
        self._observed(row, observations)
        if self._stop_requested is not None and self.phase != STOP:
            self._stop(self._stop_requested)
        step_ns = 0
        phase = self.phase
        if phase == MOVE:
            self._move_target(q, now)
        elif phase == WAIT:
            self._wait(now, observations)
        elif phase == RUN:
            self._pending.extend(observations)
            if self._cycle_in_run % self.settings.every == 0:
                step_ns = self._step(q, now)
            self._cycle_in_run += 1
            if self.phase == RUN and now - self.run_start_s >= self.duration_s:  # type: ignore[operator]
                self._stop("completed")
        if self.phase == STOP:
            self._target[:] = 0.0
        command = self.shaper.step(self._target)
        finished = self.phase == STOP and self.shaper.stopped() and self._at_rest(dq, now)
        if finished:
            command = np.zeros(self.shaper.dof)
        log.t[row] = now
        log.phase[row] = phase
        log.q[row] = q
        log.dq[row] = dq
        log.dq_cmd[row] = command
        log.dq_target[row] = self._target
        log.robot_period_s[row] = robot_period_s
        log.period_ns[row] = read_ns - self._last_read_ns if self._last_read_ns else 0
        log.step_ns[row] = step_ns
        self._last_read_ns = read_ns
        log.work_ns[row] = time.perf_counter_ns() - read_ns
        return command, finished

    def _observed(self, row: int, observations: Sequence[Any]) -> None:
        """Log row ``row``'s newest observed poses: the last row's, updated by
        ``observations``."""
        log = self.log
        if row > 0:
            log.observed_center[row] = log.observed_center[row - 1]
            log.observed_quat[row] = log.observed_quat[row - 1]
        for observation in observations:
            self.newest_observation_s = max(self.newest_observation_s, observation.t)
            index = self._track_index.get(observation.track_id)
            if index is None:
                continue
            log.observed_center[row, index] = observation.center
            if observation.rotation is not None:
                log.observed_quat[row, index] = _quat(observation.rotation)

    def _stop(self, reason: str) -> None:
        if self.phase != STOP:
            self.phase = STOP
            self.stop_reason = reason
            self._stop_start_s = None

    def _at_rest(self, dq: np.ndarray, now: float) -> bool:
        """Whether the reported joints are at rest (``rest_speed_radps``), or the command
        has been zero for ``rest_timeout_s`` (the arm's own controller holds it then)."""
        if self._stop_start_s is None:
            self._stop_start_s = now
        settled = float(np.max(np.abs(dq))) < self.settings.rest_speed_radps
        return settled or now - self._stop_start_s > self.settings.rest_timeout_s

    def _move_target(self, q: np.ndarray, now: float) -> None:
        p, shaper = self.settings, self.shaper
        if self._move is None:  # plan the quintic from here
            delta = self.q0 - q
            v = p.move_fraction * shaper.dq_max
            a = p.move_fraction * shaper.ddq_max
            # a quintic's peak velocity is 1.875 d / T and its peak acceleration 5.774 d / T^2
            duration = float(
                np.max(np.maximum(1.875 * np.abs(delta) / v, np.sqrt(5.774 * np.abs(delta) / a)))
            )
            self._move = (now, q.copy(), delta, max(duration, 1e-3))
        start, q_start, delta, duration = self._move
        s = min(max((now - start) / duration, 0.0), 1.0)
        position = q_start + delta * (10 * s**3 - 15 * s**4 + 6 * s**5)
        rate = delta * (30 * s**2 - 60 * s**3 + 30 * s**4) / duration
        self._target[:] = rate + p.move_gain * (position - q)
        if s >= 1.0:
            if np.max(np.abs(self.q0 - q)) <= p.start_tolerance_rad:
                self.phase, self._phase_start_s = WAIT, now
                self._target[:] = 0.0
            elif now - start > duration + p.move_timeout_s:
                error = float(np.max(np.abs(self.q0 - q)))
                self._stop(f"the arm did not reach the start (off by {error:.4f} rad)")

    def _wait(self, now: float, observations: Sequence[Any]) -> None:
        self._target[:] = 0.0
        # the tracked controller's own compiled call (warmed up): fuse, snapshot, watchdog
        watchdog = self.tracker.packed(now, observations).watchdog
        if not watchdog.missing and not watchdog.stale:
            self._begin_run(now)
        elif now - self._phase_start_s > self.settings.feed_timeout_s:
            names = ", ".join(map(str, watchdog.missing + watchdog.stale))
            self._stop(f"no fresh feed data for {names} within {self.settings.feed_timeout_s} s")

    def _begin_run(self, now: float) -> None:
        self.phase = RUN
        self.run_start_s = now
        self.run_first_row = self.log.count - 1
        begin = getattr(self.source, "begin", None)
        if begin is not None:
            begin(now)
        self._cycle_in_run = 0  # the controller was reset (and prepared) by warm_up

    def _step(self, q: np.ndarray, now: float) -> int:
        pending, self._pending = self._pending, []
        start = time.perf_counter_ns()
        try:
            target = self.controller.step(
                q, now, pending, self.settings.every * self.settings.period_s
            )
        except Exception as error:  # any failure of the controller ends in a stop
            self.step_errors += 1
            self._stop(f"controller error: {type(error).__name__}: {error}")
            return time.perf_counter_ns() - start
        elapsed = time.perf_counter_ns() - start
        command_time = time.time() - self.origin_unix_s
        self.steps += 1
        watchdog = self.controller.last_watchdog
        if watchdog is not None and watchdog.command_scale < 1.0:
            names = ", ".join(map(str, watchdog.stale + watchdog.missing))
            self._stop(
                f"stale feed: no data for {names} for more than "
                f"{self.tracker.params.stale_after_s} s (watchdog)"
            )
            return elapsed
        self._target[:] = target
        log = self.log
        for observation in pending:
            if log.latency_count < log.latency_s.shape[0]:
                log.latency_s[log.latency_count] = command_time - observation.t
                log.latency_count += 1
        return elapsed

    # --- after the motion -------------------------------------------------------------------
    def cycle_stats(self) -> dict[str, Any]:
        """The figures of ``drive.json`` (cycle period, missed cycles, the step, latency)."""
        log = self.log
        rows = log.rows()
        period_ms = log.period_ns[rows][1:] / 1e6
        robot_ms = log.robot_period_s[rows][1:] * 1e3
        missed_each = np.maximum(np.round(robot_ms) - 1, 0)  # row k + 1's gap
        missed = int(np.sum(missed_each))
        # ours: the cycle before the gap took longer than a cycle from readOnce to the command
        overrun = log.work_ns[rows][:-1] > self.settings.period_s * 1e9
        missed_own = int(np.sum(missed_each[overrun]))
        step_us = log.step_ns[rows][log.step_ns[rows] > 0] / 1e3
        work_us = log.work_ns[rows] / 1e3
        latency_ms = log.latency_s[: log.latency_count] * 1e3
        return {
            "cycles": int(log.count),
            "missed_cycles": missed,
            "missed_cycles_after_own_overrun": missed_own,
            "cycle_period_ms": _summary(period_ms),
            "robot_period_ms": _summary(robot_ms),
            "controller_every": self.settings.every,
            "controller_rate_hz": 1.0 / (self.settings.every * self.settings.period_s),
            "controller_steps": self.steps,
            "controller_step_us": _summary(step_us),
            "cycle_work_us": _summary(work_us),
            "observation_to_command_ms": _summary(latency_ms),
            "phase_cycles": {
                name: int(np.sum(log.phase[rows] == i)) for i, name in enumerate(PHASES)
            },
        }


def _summary(values: np.ndarray) -> dict[str, float | None]:
    if values.size == 0:
        return {"median": None, "p99": None, "max": None, "count": 0}
    return {
        "median": float(np.median(values)),
        "p99": float(np.percentile(values, 99)),
        "max": float(np.max(values)),
        "count": int(values.size),
    }


def _quat(rotation: np.ndarray) -> np.ndarray:
    """(w, x, y, z), w >= 0, of a rotation matrix (3, 3)."""
    from rwoa.rotations import matrix_to_quat_wxyz

    quat = matrix_to_quat_wxyz(rotation)
    return quat if quat[0] >= 0 else -quat


__all__ = ["PHASES", "DriveLog", "DriveLoop", "DriveSettings"]
