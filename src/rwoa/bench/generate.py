"""Seeded random Panda scenarios for the benchmark suite.

Scenario ``index`` of ``seed`` is drawn from its own generator,
``default_rng(SeedSequence(seed, spawn_key=(index,)))``: the same on any machine, in any
worker and whichever other scenarios are drawn. Every draw below comes from it, in a fixed
order, and every check is deterministic, so a scenario is a pure function of
``(seed, index, config)``.

Drawing one scenario:

1. **Category and parts.** ``ee``, ``body`` or ``both`` (uniform); 1-5 ellipsoids (2-5 for
   ``both``), each aimed at a part: the EE path, or a body point (elbow, forearm; see
   :data:`BODY_POINTS`). ``ee``: all at the EE path; ``body``: all at body points;
   ``both``: the first at the EE path, the second at a body point, the others either.
   With probability ``static_probability`` the first obstacle, if aimed at the EE path,
   is static (at most one static obstacle per scenario, see 5). These draws are kept when
   the scenario starts over, so rejections do not bias them.
2. **Start.** ``q0`` = the robot's nominal pose (the SRDF ready pose) + uniform offsets of
   up to ``start_spread_rad``, kept 0.1 rad inside the joint limits.
3. **Target.** ``q_t`` = ``q0`` + uniform offsets of up to ``target_spread_rad``; the
   target position is the EE position at ``q_t``, the target orientation the start
   orientation. Kept if ``target_distance_m[0] <= |x_t - x_0| <= target_distance_m[1]``
   (>= 0.4 m with a static obstacle), the target is at least ``min_target_height_m``
   high, 0.15 m clear of the base, and the nominal path reaches it.
4. **Nominal path.** The unmodulated linear DS has the closed form
   ``x(t) = x_t + (x_0 - x_t) exp(-gain t)`` (a straight line). Damped-least-squares IK
   tracks it with constant orientation at ``rollout_rate_hz``; this gives the joint path
   ``q(t)`` and with it the body points. Rejected if a joint reaches its limit or the
   final error exceeds 2 mm / 0.5 degree (then the straight path is not feasible).
5. **Obstacles.** Semi-axes uniform in ``semi_axis_m``, random orientation. A moving
   obstacle moves at constant velocity (speed uniform in ``speed_mps``) in a random
   direction at least 37 degrees off the part's own direction of motion, redrawn until
   its line misses the base (links 0-1 cannot dodge; a lower bound of the distance to a
   capsule around them, true shape, stays above ``spawn_clearance_m`` for the
   whole episode); its center passes through the part's nominal position at ``t_cross``,
   uniform in ``crossing_time_s`` from no earlier than ``(largest semi-axis +
   margin_envelope_m + spawn_clearance_m + 0.15 m) / speed`` (so that slow obstacles can
   start far enough away; a speed too slow for any crossing time is redrawn). A static
   one sits on the EE path at a fraction in ``crossing_path_fraction`` where it fits, its
   axes scaled down so the arm
   is free at the start and the end (its true clearance > ``spawn_clearance_m``) and the
   target outside its margin envelope by as much (the EE may start inside the envelope:
   on a straight path of <= 0.6 m with the start outside too, nothing would fit). That
   leaves room only for small ones on long paths; after 60 start/target draws without
   room it becomes a moving one. Every obstacle's margin is
   ``eta_i = 1 + margin_envelope_m / a_i`` per axis.
6. **Checks** (an obstacle that fails one is drawn again; after 40 failures the scenario
   starts over from 2), with ``bound = margin_envelope_m + spawn_clearance_m`` (the
   margin's reach beyond the true surface, plus the spawn clearance; for the static one,
   ``spawn_clearance_m``):

   - obstacles do not overlap at t = 0 (bounding spheres of the true shapes);
   - nothing starts inside the robot: clearance at t = 0 (true shapes) > ``bound``;
   - warning: the clearance to the nominal moving arm stays > ``bound`` for the first
     ``min_contact_time_s`` seconds (moving obstacles; a static one is there from the
     start);
   - the target stays reachable: during the last ``settle_s`` seconds, the clearance to
     the nominal final configuration stays > ``bound``.

The scenario itself is a scenario table (the format of :mod:`rwoa.sim.scenario`):
:meth:`GeneratedScenario.to_scenario` parses it, :meth:`GeneratedScenario.to_toml` writes
it so that ``rwoa run FILE.toml`` replays it.
"""

from __future__ import annotations

import functools
import json
import math
from dataclasses import asdict, dataclass, field
from typing import Any, NamedTuple

import numpy as np

from rwoa.errors import InvalidInput, RwoaError
from rwoa.obstacles import ConstantVelocity, Motion, MovingObstacle, Obstacle, Static
from rwoa.rotations import log_so3, quat_wxyz_to_matrix

CATEGORIES = ("ee", "body", "both")
"""What the obstacles of a scenario are aimed at: the EE path, the arm's body, or both."""

BODY_POINTS: dict[str, tuple[str, tuple[float, float, float]]] = {
    "elbow": ("panda_link4", (0.0, 0.0, 0.0)),  # the elbow joint
    "forearm": ("panda_link5", (0.0, 0.0, -0.26)),  # centre of the link 5 capsule
}
"""Body points obstacles are aimed at: name -> (Panda link frame, point in it [m]). (The
upper arm is too close to the base: almost every line through it hits the base.)"""

_BASE_CAPSULES = (  # (start, end, radius) [m]: capsules that contain links 0 and 1
    (np.array([0.0, 0.0, 0.0]), np.array([0.0, 0.0, 0.333]), 0.1),  # link 1 (axisymmetric)
    (np.array([-0.09, 0.0, 0.06]), np.array([-0.06, 0.0, 0.06]), 0.1),  # link 0
)
_OBSTACLE_TRIES = 40
_SCENARIO_TRIES = 200
_LIMIT_BUFFER_RAD = 0.1  # the start stays this far inside the joint limits
_MIN_DIRECTION_SINE = 0.6  # |sin| of the angle between the obstacle's and the part's motion


def scenario_id(index: int) -> str:
    """The id of scenario ``index``: ``"s0007"``."""
    return f"s{int(index):04d}"


def scenario_rng(seed: int, index: int) -> np.random.Generator:
    """The generator of scenario ``index`` of ``seed`` (independent of every other one)."""
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(int(index),)))


def _range(name: str, value, lower: float = 0.0) -> tuple[float, float]:
    try:
        low, high = (float(v) for v in value)
    except (TypeError, ValueError) as exc:
        raise InvalidInput(name, value, "a pair (low, high)") from exc
    if not (math.isfinite(low) and math.isfinite(high) and lower <= low <= high):
        raise InvalidInput(name, value, f"a pair {lower} <= low <= high, finite")
    return low, high


@dataclass(frozen=True)
class SuiteConfig:
    """How the suite's scenarios are drawn and run (see the module notes)."""

    duration_s: float = 6.0
    """Episode duration [s]."""
    control_rate_hz: float = 100.0
    """Controller rate [Hz] (the paper's)."""
    physics_rate_hz: float = 500.0
    """Physics rate [Hz] (>= 500, a whole multiple of the control rate)."""
    ds_gain: float = 1.5
    """Gain [1/s] of the linear DS ``f(x) = -gain (x - x_t)`` (the shipped ``paper``
    scenario's): the nominal EE is within 1 cm of a 0.6 m target after 2.7 s, which
    leaves the rest of the episode for detours."""
    obstacle_count: tuple[int, int] = (1, 5)
    """Fewest and most obstacles (``both`` has at least 2)."""
    semi_axis_m: tuple[float, float] = (0.05, 0.25)
    """Range of each ellipsoid semi-axis [m] (drawn independently, uniform)."""
    speed_mps: tuple[float, float] = (0.1, 2.0)
    """Range of a moving obstacle's speed [m/s] (uniform)."""
    static_probability: float = 0.3
    """Probability that the first obstacle of a scenario, when it is aimed at the EE
    path, is static (at most one static obstacle per scenario; see the module notes)."""
    margin_envelope_m: float = 0.19
    """[m]: each obstacle's safety margin (Eq 8) is set per axis to
    ``eta_i = 1 + margin_envelope_m / a_i``, an envelope this far beyond the surface. The
    DS modulation keeps the EE *point* outside it, and the Panda's hand and fingers reach
    ~0.16 m from that point, so 0.16 m + 3 cm keeps the whole hand clear (the reasoning
    of the shipped ``paper`` scenario, which uses eta = 3.6 on 8 cm axes)."""
    target_distance_m: tuple[float, float] = (0.2, 0.6)
    """Range of the start-to-target EE distance [m]."""
    min_target_height_m: float = 0.15
    """Lowest target [m] above the robot base."""
    crossing_time_s: tuple[float, float] = (0.6, 3.0)
    """Range of the time [s] a moving obstacle crosses its part; the lower end is raised
    to the time it needs to come from 15 cm beyond the start bound (see the notes)."""
    crossing_path_fraction: tuple[float, float] = (0.25, 0.85)
    """Range of the EE path fraction where a static obstacle sits."""
    spawn_clearance_m: float = 0.05
    """Clearance [m] beyond the margin envelope at t = 0, early on, and at the target."""
    min_contact_time_s: float = 0.5
    """An obstacle keeps ``spawn_clearance_m`` beyond its margin from the nominal moving
    arm for at least this long [s]: every method gets some warning."""
    settle_s: float = 1.5
    """The target configuration must be free during the last ``settle_s`` seconds [s]."""
    start_spread_rad: tuple[float, ...] = (0.8, 0.4, 0.4, 0.4, 0.4, 0.4, 0.4)
    """Largest offset of each joint of the start from the nominal pose [rad]."""
    target_spread_rad: tuple[float, ...] = (0.9, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5)
    """Largest offset of each joint of the target configuration from the start [rad]."""
    rollout_rate_hz: float = 25.0
    """Rate [Hz] of the nominal-path IK rollout."""
    robot: str = "panda"
    """Robot name (the body points are the Panda's)."""

    def __post_init__(self) -> None:
        for name in ("duration_s", "control_rate_hz", "physics_rate_hz", "ds_gain"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise InvalidInput(name, value, "a finite number > 0")
        low, high = self.obstacle_count
        if not (int(low) == low and int(high) == high and 1 <= low <= high):
            raise InvalidInput("obstacle_count", self.obstacle_count, "integers 1 <= low <= high")
        if high < 2:
            raise InvalidInput("obstacle_count", self.obstacle_count, "high >= 2 (for 'both')")
        _range("semi_axis_m", self.semi_axis_m, 1e-3)
        _range("speed_mps", self.speed_mps, 1e-3)
        _range("target_distance_m", self.target_distance_m, 1e-3)
        _range("crossing_time_s", self.crossing_time_s)
        fraction = _range("crossing_path_fraction", self.crossing_path_fraction)
        if fraction[1] >= 1.0:
            raise InvalidInput(
                "crossing_path_fraction", self.crossing_path_fraction, "values in [0, 1)"
            )
        if not 0.0 <= self.static_probability <= 1.0:
            raise InvalidInput("static_probability", self.static_probability, "in [0, 1]")
        if not 0.0 <= self.margin_envelope_m < 1.0:
            raise InvalidInput("margin_envelope_m", self.margin_envelope_m, "in [0, 1) m")
        if not 0.0 <= self.spawn_clearance_m < 1.0:
            raise InvalidInput("spawn_clearance_m", self.spawn_clearance_m, "in [0, 1) m")
        if not 0.0 <= self.min_contact_time_s < self.duration_s:
            raise InvalidInput(
                "min_contact_time_s", self.min_contact_time_s, "in [0, duration_s) [s]"
            )
        if not 0.0 <= self.settle_s <= self.duration_s:
            raise InvalidInput("settle_s", self.settle_s, f"in [0, duration_s={self.duration_s}]")
        if self.rollout_rate_hz <= 0:
            raise InvalidInput("rollout_rate_hz", self.rollout_rate_hz, "a number > 0")
        if self.robot != "panda":
            raise InvalidInput("robot", self.robot, "'panda' (the suite's body points are its)")
        for name in ("start_spread_rad", "target_spread_rad"):
            spread = np.asarray(getattr(self, name), dtype=float)
            if spread.shape != (7,) or np.any(spread < 0) or not np.all(np.isfinite(spread)):
                raise InvalidInput(name, getattr(self, name), "7 finite offsets >= 0 [rad]")
        ratio = self.physics_rate_hz / self.control_rate_hz
        if self.physics_rate_hz < 500 or abs(ratio - round(ratio)) > 1e-9 * ratio:
            raise InvalidInput(
                "physics_rate_hz", self.physics_rate_hz, ">= 500, a whole multiple of control"
            )
        periods = self.duration_s * self.control_rate_hz
        if abs(periods - round(periods)) > 1e-9 * periods:
            raise InvalidInput("duration_s", self.duration_s, "a whole number of control periods")

    @classmethod
    def quick(cls, **changes) -> SuiteConfig:
        """Short episodes for CI: 3 s with DS gain 2 [1/s], the target free for the last
        second, crossings between 0.5 and 1.6 s."""
        values: dict[str, Any] = {
            "duration_s": 3.0,
            "ds_gain": 2.0,
            "settle_s": 1.0,
            "crossing_time_s": (0.5, 1.6),
            "min_contact_time_s": 0.4,
        }
        values.update(changes)
        return cls(**values)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able copy (tuples as lists)."""
        return json.loads(json.dumps(asdict(self)))


class Crossing(NamedTuple):
    """How one obstacle was placed."""

    part: str  # "ee" or a body point of BODY_POINTS
    static: bool
    speed_mps: float  # 0 for static
    time_s: float  # when the center is at ``point`` (static: when the part is there)
    point: tuple[float, float, float]  # [m] world, the part's nominal position then


@dataclass(frozen=True)
class GeneratedScenario:
    """One generated scenario.

    Attributes:
        scenario_id: ``"s0007"``.
        index: Its index in the suite; seed: the suite seed.
        category: ``"ee"``, ``"body"`` or ``"both"``.
        description: One line per the obstacles.
        table: The scenario table (format of :mod:`rwoa.sim.scenario`, JSON-able).
        crossings: How each obstacle was placed, in obstacle order.
        rejected: How many draws were refused before this one was accepted, by reason:
            "start/target" (the start/target draw or its nominal path); for an obstacle
            draw "overlap", "start" (too close at t = 0), "early contact", "blocks
            target", "no room" (static), "too slow", "base"; "restart" (a start/target
            draw on which the obstacles did not all fit).
    """

    scenario_id: str
    index: int
    seed: int
    category: str
    description: str
    table: dict[str, Any] = field(repr=False)
    crossings: tuple[Crossing, ...]
    rejected: dict[str, int]

    def to_scenario(self, simulator: str | None = None):
        """The :class:`rwoa.sim.Scenario` (``simulator`` overrides the table's)."""
        from rwoa.control import ControllerParams
        from rwoa.sim.scenario import parse_scenario

        table = dict(self.table)
        if simulator is not None:
            table["simulator"] = simulator
        return parse_scenario(table, params_factory=ControllerParams)

    def to_toml(self) -> str:
        """The scenario as a TOML file (``rwoa run`` replays it)."""
        header = (
            f"# rwoa bench suite scenario {self.scenario_id} (seed {self.seed}, "
            f"category {self.category})\n"
        )
        return header + toml_text(self.table)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able record of everything that defines the scenario."""
        return {
            "scenario_id": self.scenario_id,
            "index": self.index,
            "seed": self.seed,
            "category": self.category,
            "description": self.description,
            "rejected": dict(self.rejected),
            "crossings": [c._asdict() | {"point": list(c.point)} for c in self.crossings],
            "table": self.table,
        }

    @property
    def obstacle_count(self) -> int:
        return len(self.crossings)

    @property
    def static_count(self) -> int:
        return sum(c.static for c in self.crossings)

    @property
    def max_speed_mps(self) -> float:
        return max((c.speed_mps for c in self.crossings), default=0.0)


class NominalPath(NamedTuple):
    """The unmodulated straight-line path, tracked by IK (K samples, n joints)."""

    t: np.ndarray  # (K,) [s]
    q: np.ndarray  # (K, n)
    ee_position: np.ndarray  # (K, 3) [m] the DS's closed-form x(t)
    converged: bool  # final error <= 2 mm / 0.5 deg and no joint at a limit


def ds_path(x0: np.ndarray, target: np.ndarray, gain: float, t: np.ndarray) -> np.ndarray:
    """Closed form of ``x_dot = -gain (x - target)``: (K, 3) [m] at times ``t`` (K,)."""
    decay = np.exp(-gain * np.asarray(t, dtype=float))[:, None]
    return target + (np.asarray(x0) - target) * decay


def nominal_path(
    robot,
    q0: np.ndarray,
    target_position: np.ndarray,
    gain: float,
    duration_s: float,
    rate_hz: float = 25.0,
    damping: float = 0.02,
) -> NominalPath:
    """Track the DS's straight line with the start orientation by damped-least-squares
    IK, one step per sample: ``dq = J^T (J J^T + damping^2 I)^-1 [x(t_k+1) - x_k;
    log(R_0 R_k^T)] / dt`` (the step that lands on the next path point), scaled to the
    velocity limits, at ``rate_hz``."""
    dt = 1.0 / rate_hz
    steps = int(math.ceil(duration_s * rate_hz))
    t = np.arange(steps + 1) * dt
    pose = robot.ee_pose(q0)
    x_path = ds_path(pose.position, target_position, gain, t)  # (K, 3)
    rotation_goal = pose.rotation
    lower = np.asarray(robot.q_lower, dtype=float)
    upper = np.asarray(robot.q_upper, dtype=float)
    dq_max = np.asarray(robot.dq_max, dtype=float)
    q = np.array(q0, dtype=float)
    qs = np.empty((steps + 1, q.size))
    qs[0] = q
    at_limit = False
    identity = damping**2 * np.eye(6)
    for k in range(steps):
        state = robot.evaluate(q, (), 0.0)
        jacobian = state.ee_jacobian  # (6, n)
        twist = (
            np.concatenate(
                [
                    x_path[k + 1] - state.ee_position,
                    log_so3(rotation_goal @ state.ee_rotation.T),
                ]
            )
            / dt
        )
        dq = jacobian.T @ np.linalg.solve(jacobian @ jacobian.T + identity, twist)
        dq *= min(1.0, float(np.min(dq_max / np.maximum(np.abs(dq), 1e-12))))
        q = q + dq * dt
        if np.any(q <= lower) or np.any(q >= upper):
            at_limit = True
            q = np.clip(q, lower, upper)
        qs[k + 1] = q
    final = robot.ee_pose(q)
    position_error = float(np.linalg.norm(final.position - x_path[-1]))
    orientation_error = float(np.linalg.norm(log_so3(rotation_goal.T @ final.rotation)))
    converged = not at_limit and position_error <= 2e-3 and orientation_error <= np.deg2rad(0.5)
    return NominalPath(t, qs, x_path, converged)


def body_point(robot, q: np.ndarray, name: str) -> np.ndarray:
    """World position [m] (3,) of the body point ``name`` (see :data:`BODY_POINTS`)."""
    frame, offset = BODY_POINTS[name]
    pose = robot.frame_pose(q, frame)
    return pose.position + pose.rotation @ np.asarray(offset)


def _configuration_at(path: NominalPath, t: float) -> np.ndarray:
    """Joint positions (n,) at time ``t`` [s], linearly interpolated along the path."""
    return np.array([np.interp(t, path.t, path.q[:, j]) for j in range(path.q.shape[1])])


def _part_state(robot, path: NominalPath, part: str, t: float) -> tuple[np.ndarray, np.ndarray]:
    """Nominal position (3,) [m] and velocity (3,) [m/s] of ``part`` at ``t`` [s]."""
    h = 0.5 * float(path.t[1] - path.t[0])
    positions = []
    for s in (t - h, t, t + h):
        s = min(max(s, 0.0), float(path.t[-1]))
        if part == "ee":
            positions.append(
                np.array([np.interp(s, path.t, path.ee_position[:, i]) for i in range(3)])
            )
        else:
            positions.append(body_point(robot, _configuration_at(path, s), part))
    return positions[1], (positions[2] - positions[0]) / (2 * h)


def _segment_distance(points: np.ndarray, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """Distances [m] (...,) from points (..., 3) to the segment ``start``-``end``."""
    axis = end - start
    s = np.clip(((points - start) @ axis) / max(float(axis @ axis), 1e-18), 0.0, 1.0)
    return np.linalg.norm(points - (start + s[..., None] * axis), axis=-1)


def _base_gap(centers: np.ndarray, rotation: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """Lower bounds (S,) [m] of the distance between the base (links 0-1) and an ellipsoid
    (rotation (3, 3), semi-axes (3,)) at ``centers`` (S, 3): per base capsule, the center
    distance minus the ellipsoid's support function toward it, ``|diag(axes) R^T n|``
    (no point of the ellipsoid is farther than that along ``n``)."""
    gaps = []
    for start, end, radius in _BASE_CAPSULES:
        axis = end - start
        s = np.clip(((centers - start) @ axis) / (axis @ axis), 0.0, 1.0)
        offset = centers - (start + s[:, None] * axis)  # (S, 3) base -> center
        distance = np.linalg.norm(offset, axis=-1)
        direction = offset / np.maximum(distance, 1e-12)[:, None]
        support = np.linalg.norm((direction @ rotation) * axes, axis=-1)
        gaps.append(distance - support - radius)
    return np.min(gaps, axis=0)


def _random_quaternion(rng: np.random.Generator) -> np.ndarray:
    quaternion = rng.normal(size=4)
    quaternion /= np.linalg.norm(quaternion)
    return quaternion if quaternion[0] >= 0 else -quaternion


def _random_direction(rng: np.random.Generator, avoid: np.ndarray) -> np.ndarray:
    """A unit vector at least asin(_MIN_DIRECTION_SINE) off ``avoid`` (if it is not ~0)."""
    norm = float(np.linalg.norm(avoid))
    while True:
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        if norm < 1e-6:
            return direction
        cosine = abs(float(direction @ avoid)) / norm
        if math.sqrt(max(0.0, 1.0 - cosine**2)) >= _MIN_DIRECTION_SINE:
            return direction


def _start_and_target(robot, rng: np.random.Generator, config: SuiteConfig, min_distance: float):
    lower = np.asarray(robot.q_lower, dtype=float) + _LIMIT_BUFFER_RAD
    upper = np.asarray(robot.q_upper, dtype=float) - _LIMIT_BUFFER_RAD
    nominal = np.asarray(robot.q_default, dtype=float)
    q0 = np.clip(nominal + rng.uniform(-1, 1, 7) * config.start_spread_rad, lower, upper)
    q_target = np.clip(q0 + rng.uniform(-1, 1, 7) * config.target_spread_rad, lower, upper)
    x0 = robot.ee_position(q0)
    x_target = robot.ee_position(q_target)
    distance = float(np.linalg.norm(x_target - x0))
    low, high = config.target_distance_m
    if not (max(low, min_distance) <= distance <= high) or x_target[2] < config.min_target_height_m:
        return None
    if _base_gap(x_target[None, :], np.eye(3), np.zeros(3))[0] < 0.15:
        return None
    path = nominal_path(
        robot, q0, x_target, config.ds_gain, config.duration_s, config.rollout_rate_hz
    )
    if not path.converged:
        return None
    return q0, x_target, path


def _parts_for(category: str, count: int, rng: np.random.Generator) -> list[str]:
    body = list(BODY_POINTS)
    if category == "ee":
        return ["ee"] * count
    if category == "body":
        return [body[int(rng.integers(len(body)))] for _ in range(count)]
    parts = ["ee", body[int(rng.integers(len(body)))]]
    for _ in range(count - 2):
        parts.append("ee" if rng.random() < 0.5 else body[int(rng.integers(len(body)))])
    return parts


def _time_at_fraction(fraction: float, gain: float) -> float:
    """Time [s] at which the closed-form DS has covered ``fraction`` of its path."""
    return -math.log(1.0 - fraction) / gain


class _Candidate(NamedTuple):
    moving: MovingObstacle
    crossing: Crossing
    table: dict
    centers: np.ndarray  # (S, 3) [m] the center over the episode (dense samples)


_DIRECTION_TRIES = 20
_APPROACH_EXTENT_M = 0.15  # [m] beyond the start bound a moving obstacle comes from
_CHAIN_FRAMES = tuple(f"panda_link{i}" for i in (0, 2, 3, 4, 5, 6, 7)) + ("panda_hand",)
_CHAIN_RADIUS = 0.22  # [m], > 0.172 m, the largest excess found over 3000 random draws
_STATIC_FRACTIONS = 7
_STATIC_MIN_PATH_M = 0.4  # [m] start-target distance below which a static one never fits
_STATIC_RESTARTS = 60  # start/target draws without room before a static becomes moving


def _point_distance(robot, q: np.ndarray, point: np.ndarray) -> float:
    """Distance [m] from ``point`` (3,) to the robot's geometry at ``q``."""
    probe = Obstacle(center=point, axes=np.full(3, 1e-3))
    return robot.clearance(q, [probe]).minimum + 1e-3


def _static_room(robot, path: NominalPath, part: str, fraction: float, config) -> float:
    """Largest semi-axis [m] of a static obstacle centered on ``part``'s path at
    ``fraction``: the arm's true clearance at the start and at the end stays above
    ``spawn_clearance_m``, and the target stays outside the margin envelope by as much
    (an enclosing sphere of the envelope; the EE may start inside the envelope)."""
    point, _ = _part_state(robot, path, part, _time_at_fraction(fraction, config.ds_gain))
    room = min(_point_distance(robot, path.q[0], point), _point_distance(robot, path.q[-1], point))
    target_room = float(np.linalg.norm(point - path.ee_position[-1]))
    spawn = config.spawn_clearance_m
    return min(room - spawn, target_room - config.margin_envelope_m - spawn) - 1e-3


def _draw_obstacle(
    robot, rng, config: SuiteConfig, path: NominalPath, part: str, static: bool
) -> _Candidate | str:
    """One candidate obstacle aimed at ``part``, or why the draw failed ("no room": a
    static one does not fit between the start and the end; "too slow": no crossing time
    for the drawn speed; "base": no direction that misses the base)."""
    axes = rng.uniform(*config.semi_axis_m, size=3)
    orientation = _random_quaternion(rng)
    low_fraction, high_fraction = config.crossing_path_fraction
    if static:
        # Sit on the path where there is room (see _static_room): a path fraction with
        # room for the smallest axes is drawn, and the drawn axes are scaled down to fit.
        fractions = np.linspace(low_fraction, high_fraction, _STATIC_FRACTIONS)
        largest = np.array([_static_room(robot, path, part, f, config) for f in fractions])
        fits = np.flatnonzero(largest >= config.semi_axis_m[0])
        if fits.size == 0:
            return "no room"
        choice = int(fits[int(rng.integers(fits.size))])
        t_cross = _time_at_fraction(float(fractions[choice]), config.ds_gain)
        scale = min(1.0, float(largest[choice]) / float(np.max(axes)))
        axes = np.maximum(axes * scale, config.semi_axis_m[0])
    else:
        # The speed first, then a crossing time late enough for the obstacle to come from
        # outside the arm's reach (else slow obstacles would nearly all start too close
        # and be refused: the accepted speeds would not be uniform).
        speed = float(rng.uniform(*config.speed_mps))
        approach = float(np.max(axes)) + config.margin_envelope_m + config.spawn_clearance_m
        earliest = max(config.crossing_time_s[0], (approach + _APPROACH_EXTENT_M) / speed)
        if earliest > config.crossing_time_s[1]:
            return "too slow"
        t_cross = rng.uniform(earliest, config.crossing_time_s[1])
    point, part_velocity = _part_state(robot, path, part, t_cross)
    if static:
        speed = 0.0
        motion_table = {"type": "static", "center": point.tolist()}
        motion: Motion = Static(point, orientation)
        centers = point[None, :]
    else:
        # Redraw the direction until the line misses the base (links 0-1 cannot dodge).
        rotation = quat_wxyz_to_matrix(orientation)
        times = np.linspace(0.0, config.duration_s, int(speed * config.duration_s / 0.01) + 2)
        for _ in range(_DIRECTION_TRIES):
            velocity = speed * _random_direction(rng, part_velocity)
            start = point - velocity * t_cross
            centers = start + times[:, None] * velocity  # (S, 3), every <= 1 cm of motion
            gap = _base_gap(centers, rotation, axes)
            if np.min(gap) > config.spawn_clearance_m:
                break
        else:
            return "base"
        motion_table = {"type": "constant_velocity", "start": start.tolist()}
        motion_table["velocity"] = velocity.tolist()
        motion = ConstantVelocity(start, velocity, orientation=orientation)
    motion_table["orientation"] = orientation.tolist()
    margin = 1.0 + config.margin_envelope_m / axes  # (3,) eta per axis
    shape = Obstacle(center=np.zeros(3), axes=axes, margin=margin)
    x, y, z = (float(v) for v in point)
    crossing = Crossing(part, static, speed, float(t_cross), (x, y, z))
    table = {"axes": axes.tolist(), "margin": margin.tolist(), "motion": motion_table}
    return _Candidate(MovingObstacle(shape, motion), crossing, table, centers)


def _clear_bound(candidate: _Candidate, config: SuiteConfig) -> float:
    """Least true clearance [m] to keep: the margin envelope + spawn_clearance_m for a
    moving obstacle, spawn_clearance_m for a static one (_static_room keeps its envelope
    off the target)."""
    if candidate.crossing.static:
        return config.spawn_clearance_m
    shape = candidate.moving.shape
    return float(np.max((shape.margin - 1.0) * shape.axes)) + config.spawn_clearance_m


def _robot_chain(robot, q: np.ndarray) -> np.ndarray:
    """(K, 3) [m] points whose polyline is within _CHAIN_RADIUS of all the Panda's
    collision geometry at ``q`` (checked in tests/test_bench.py)."""
    points = [robot.frame_pose(q, frame).position for frame in _CHAIN_FRAMES]
    return np.array([*points, robot.ee_position(q)])


def _chain_distance(points: np.ndarray, chain: np.ndarray) -> np.ndarray:
    """Distances [m] (S,) from points (S, 3) to the polyline ``chain`` (K, 3)."""
    distances = [
        _segment_distance(points, a, b) for a, b in zip(chain[:-1], chain[1:], strict=True)
    ]
    return np.min(distances, axis=0)


def _clears(robot, q: np.ndarray, obstacle: Obstacle, bound: float) -> bool:
    """Whether the robot's clearance at ``q`` to ``obstacle`` exceeds ``bound`` [m].

    Tried first with an enclosing sphere whose radius is rounded up to 1 cm (exact
    whenever it clears: the ellipsoid is inside it; and the robot's distance engine keeps
    the few such shapes, while every new ellipsoid costs it a rebuild)."""
    radius = math.ceil(float(np.max(obstacle.axes)) * 100.0) / 100.0
    sphere = Obstacle(center=obstacle.center, axes=np.full(3, radius))
    if robot.clearance(q, [sphere]).minimum > bound:
        return True
    return robot.clearance(q, [obstacle]).minimum > bound


def _rejection(robot, candidate: _Candidate, accepted, config: SuiteConfig, path, chain_final):
    """Why ``candidate`` is refused ("overlap", "start", "early contact", "blocks
    target"), or None."""
    moving = candidate.moving
    bound = _clear_bound(candidate, config)
    radius = moving.shape.bounding_radius(with_margin=False)
    center = moving.at(0.0).center
    for other in accepted:
        other_radius = other.shape.bounding_radius(with_margin=False)
        if np.linalg.norm(other.at(0.0).center - center) <= radius + other_radius:
            return "overlap"
    if not _clears(robot, path.q[0], moving.at(0.0), bound):
        return "start"
    early = 0.0 if candidate.crossing.static else config.min_contact_time_s  # static: seen at 0
    for t in np.arange(0.05, early + 1e-9, 0.05):
        if not _clears(robot, _configuration_at(path, float(t)), moving.at(float(t)), bound):
            return "early contact"
    # the target: exact clearance where the chain's lower bound does not clear it
    duration = config.duration_s
    times = np.arange(duration - config.settle_s, duration + 1e-9, 0.05)
    centers = np.array([moving.at(float(t)).center for t in times])
    lower = _chain_distance(centers, chain_final) - _CHAIN_RADIUS - float(np.max(moving.shape.axes))
    for t in times[lower <= bound]:
        if not _clears(robot, path.q[-1], moving.at(float(t)), bound):
            return "blocks target"
    return None


def _describe(category: str, crossings: list[Crossing], tables: list[dict]) -> str:
    words = []
    for k, (crossing, table) in enumerate(zip(crossings, tables, strict=True)):
        axes = "x".join(f"{100 * a:.0f}" for a in table["axes"])
        part = "EE path" if crossing.part == "ee" else crossing.part.replace("_", " ")
        if crossing.static:
            words.append(f"#{k + 1} static {axes} cm on the {part} (t={crossing.time_s:.2f} s)")
        else:
            words.append(
                f"#{k + 1} {crossing.speed_mps:.2f} m/s {axes} cm crosses the {part} "
                f"at t={crossing.time_s:.2f} s"
            )
    count = len(crossings)
    return f"{category}: {count} obstacle{'s' if count > 1 else ''}; " + "; ".join(words)


def _place_obstacles(robot, rng, config, path, parts, static, rejected):
    """One accepted candidate per part (in order), or None when one part found none;
    ``rejected`` counts the refusals by reason."""
    chain = _robot_chain(robot, path.q[-1])
    placed: list[_Candidate] = []
    for part, is_static in zip(parts, static, strict=True):
        for _ in range(_OBSTACLE_TRIES):
            candidate = _draw_obstacle(robot, rng, config, path, part, is_static)
            if isinstance(candidate, str):
                reason = candidate
            else:
                accepted = [c.moving for c in placed]
                reason = _rejection(robot, candidate, accepted, config, path, chain)
            if reason is None:
                placed.append(candidate)
                break
            rejected[reason] = rejected.get(reason, 0) + 1
            if reason == "no room":
                return None  # the path's room does not depend on the draw: start over
        else:
            return None
    return placed


def generate_scenario(
    robot, seed: int, index: int, config: SuiteConfig | None = None
) -> GeneratedScenario:
    """Scenario ``index`` of ``seed`` (see the module notes); ``robot`` is the Panda."""
    config = SuiteConfig() if config is None else config
    if int(index) != index or index < 0:
        raise InvalidInput("index", index, "an integer >= 0")
    rng = scenario_rng(seed, index)
    # category and count first, kept over restarts, so rejections do not bias them
    category = CATEGORIES[int(rng.integers(len(CATEGORIES)))]
    low, high = config.obstacle_count
    count = int(rng.integers(max(low, 2) if category == "both" else low, high + 1))
    parts = _parts_for(category, count, rng)
    # At most one static obstacle, the first (EE-path) one: a static obstacle only fits
    # on the straight path with the start and the end free where the path is long, so the
    # start/target is drawn again until it fits (a body point moves too little for one).
    static = [k == 0 and part == "ee" for k, part in enumerate(parts)]
    static[0] = bool(rng.random() < config.static_probability) and static[0]
    rejected: dict[str, int] = {}
    for attempt in range(_SCENARIO_TRIES):
        if static[0] and attempt >= _STATIC_RESTARTS:
            static[0] = False  # no start/target with room for it: make it a moving one
        # a static obstacle needs a long path (a cheap test before the rollout)
        min_distance = _STATIC_MIN_PATH_M if static[0] else 0.0
        drawn = _start_and_target(robot, rng, config, min_distance)
        if drawn is None:
            rejected["start/target"] = rejected.get("start/target", 0) + 1
            continue
        q0, x_target, path = drawn
        placed = _place_obstacles(robot, rng, config, path, parts, static, rejected)
        if placed is None:
            rejected["restart"] = rejected.get("restart", 0) + 1
            continue
        crossings = [candidate.crossing for candidate in placed]
        tables = [
            {"name": f"obstacle {k + 1}", **candidate.table} for k, candidate in enumerate(placed)
        ]
        name = scenario_id(index)
        description = _describe(category, crossings, tables)
        table = {
            "name": name,
            "description": description,
            "duration_s": float(config.duration_s),
            "control_rate_hz": float(config.control_rate_hz),
            "physics_rate_hz": float(config.physics_rate_hz),
            "simulator": "mujoco",
            "q0": [float(v) for v in q0],
            "robot": {"name": config.robot},
            "target": {"position": [float(v) for v in x_target], "orientation": "initial"},
            "ds": {"type": "linear", "gain": float(config.ds_gain)},
            "obstacles": tables,
        }
        return GeneratedScenario(
            name,
            int(index),
            int(seed),
            category,
            description,
            table,
            tuple(crossings),
            dict(sorted(rejected.items())),
        )
    raise RwoaError(
        f"scenario {scenario_id(index)} of seed {seed}: no valid draw in {_SCENARIO_TRIES} "
        f"tries (rejected: {rejected}); widen SuiteConfig's ranges"
    )


def _generate_task(robot, task: tuple[int, int, SuiteConfig]) -> GeneratedScenario:
    """Backend work function: ``task = (seed, index, config)``."""
    seed, index, config = task
    return generate_scenario(robot, seed, index, config)


def generate_scenarios(
    count: int, seed: int, config: SuiteConfig | None = None, robot=None, backend=None
) -> list[GeneratedScenario]:
    """Scenarios ``0 .. count - 1`` of ``seed``, in this process with ``robot`` (loaded if
    None), or on a :class:`rwoa.bench.backends.Backend` (each worker loads its own)."""
    if isinstance(count, bool) or int(count) != count or count < 0:
        raise InvalidInput("count", count, "an integer >= 0")
    config = SuiteConfig() if config is None else config
    from rwoa.robot import load_robot

    tasks = [(int(seed), i, config) for i in range(int(count))]
    if backend is not None:
        return backend.map(functools.partial(load_robot, config.robot), _generate_task, tasks)
    robot = load_robot(config.robot) if robot is None else robot
    return [_generate_task(robot, task) for task in tasks]


# --- TOML ---------------------------------------------------------------------------------
def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise InvalidInput("value", value, "a finite number (TOML)")
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)  # a TOML basic string
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise InvalidInput("value", value, "a bool, number, string or list (TOML)")


def _is_table_list(value) -> bool:
    return isinstance(value, list) and bool(value) and all(isinstance(v, dict) for v in value)


def _toml_lines(table: dict, prefix: str) -> list[str]:
    lines = [
        f"{key} = {_toml_value(value)}"
        for key, value in table.items()
        if not isinstance(value, dict) and not _is_table_list(value)
    ]
    for key, value in table.items():
        name = f"{prefix}.{key}" if prefix else key
        if isinstance(value, dict):
            lines += ["", f"[{name}]", *_toml_lines(value, name)]
        elif _is_table_list(value):
            for item in value:
                lines += ["", f"[[{name}]]", *_toml_lines(item, name)]
    return lines


def toml_text(table: dict) -> str:
    """A TOML document for a table of strings, numbers, lists and (arrays of) tables;
    floats are written with ``repr`` so they read back exactly."""
    return "\n".join(_toml_lines(table, "")).lstrip("\n") + "\n"


__all__ = [
    "BODY_POINTS",
    "CATEGORIES",
    "Crossing",
    "GeneratedScenario",
    "NominalPath",
    "SuiteConfig",
    "body_point",
    "ds_path",
    "generate_scenario",
    "generate_scenarios",
    "nominal_path",
    "scenario_id",
    "scenario_rng",
    "toml_text",
]
