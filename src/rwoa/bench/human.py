"""The ``human`` family of suite scenarios: people and hands at ISO/TS 15066 speeds.

``SuiteConfig(family="human")`` (``rwoa bench suite --family human``) draws these instead
of the default family (:mod:`rwoa.bench.generate`). The start, the target, the nominal path
and every safety check are the default family's, from the same per-scenario generator
(``scenario_rng(seed, index)``); only the obstacles differ:

- **Shapes.** A *torso* (person-sized ellipsoid, semi-axes :data:`TORSO_AXES_M` =
  0.2 (shoulders) x 0.15 (chest depth) x 0.4 (height) m, upright, facing its direction of
  travel) or a *hand* (:data:`HAND_AXES_M` = 0.05 x 0.04 x 0.1 m, the long axis along its
  direction of travel); each scaled by a factor uniform in :data:`SIZE_SCALE`. Torso or
  hand with probability 1/2.
- **Speeds.** ISO/TS 15066 (after ISO 13855) approach speeds: a torso moves at
  :data:`BODY_SPEED_MPS` = 1.6 m/s, horizontally; a hand at :data:`HAND_SPEED_MPS` =
  2.0 m/s in any direction. Every moving stretch is at exactly that speed.
- **Motions** (the scenario's category is the first obstacle's; the others draw theirs
  uniformly), each aimed like the default family's moving obstacles at the EE path or a body
  point (elbow, forearm), its centre heading for the part's nominal position at
  ``t_cross`` (drawn as there), from a direction at least 37 degrees off the part's motion:

  - ``pass``: straight through at constant velocity (``constant_velocity``);
  - ``stop``: comes and stops with its surface ``gap`` short of that position (``gap``
    uniform in :data:`STOP_GAP_M`, negative: over it), or earlier where it would come
    within the target check's bound (+ 2 cm) of the final arm (a lower bound of the
    distance), then stands there to the end;
  - ``turn``: comes as ``stop`` does, then turns by an angle uniform in :data:`TURN_DEG`
    (a torso about the vertical) and leaves at the same speed;
  - ``linger``: comes as ``stop`` does, stays for a time uniform in :data:`LINGER_S`,
    then goes back the way it came.

  ``stop``, ``turn`` and ``linger`` are ``waypoints`` motions (:class:`rwoa.obstacles.Waypoints`).
- **Checks.** The default family's, unchanged: the line misses the base (links 0-1),
  obstacles do not overlap at t = 0, nothing starts within the margin envelope +
  ``spawn_clearance_m``, every obstacle stays that far from the nominal moving arm for the
  first ``min_contact_time_s`` (warning time), and the nominal final configuration is free
  during the last ``settle_s`` seconds. ``SuiteConfig.semi_axis_m``, ``speed_mps`` and
  ``static_probability`` do not apply; ``obstacle_count`` does, capped at
  :data:`MAX_OBSTACLES`.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from rwoa.bench.generate import (
    Crossing,
    GeneratedScenario,
    _Candidate,
    _rejection,
    _start_and_target,
    scenario_id,
    scenario_rng,
)
from rwoa.bench.nominal_path import NominalPath, part_state
from rwoa.bench.panda_geometry import (
    BODY_POINTS,
    CHAIN_RADIUS,
    base_gap,
    chain_distance,
    robot_chain,
)
from rwoa.bench.suite_config import SuiteConfig
from rwoa.errors import InvalidInput, RwoaError
from rwoa.obstacles import ConstantVelocity, Motion, MovingObstacle, Obstacle, Waypoints
from rwoa.rotations import matrix_to_quat_wxyz, quat_wxyz_to_matrix

if TYPE_CHECKING:
    from rwoa.robot.model import RobotModel

HUMAN_CATEGORIES = ("pass", "stop", "turn", "linger")
"""How the first obstacle of a human scenario moves (see the module notes)."""

BODY_SPEED_MPS = 1.6
"""[m/s] ISO/TS 15066 approach speed of the body (ISO 13855's walking speed)."""
HAND_SPEED_MPS = 2.0
"""[m/s] ISO/TS 15066 approach speed of a hand or arm."""
TORSO_AXES_M = (0.2, 0.15, 0.4)
"""[m] semi-axes of the torso: shoulder half-width, chest half-depth, half-height."""
HAND_AXES_M = (0.05, 0.04, 0.1)
"""[m] semi-axes of the hand: half-width, half-thickness, half-length."""
SIZE_SCALE = (0.85, 1.15)
"""Range of the factor that scales a drawn torso or hand."""
STOP_GAP_M = (-0.1, 0.2)
"""[m] range of the gap between a stopping obstacle's surface and the part's nominal
position it headed for (negative: it stops over that position)."""
TURN_DEG = (60.0, 150.0)
"""[deg] range of the turn of a ``turn`` motion."""
LINGER_S = (0.5, 1.5)
"""[s] range of the time a ``linger`` motion stays."""
MAX_OBSTACLES = 3
"""Most obstacles in a human scenario."""

_OBSTACLE_TRIES = 40
_SCENARIO_TRIES = 200
_DIRECTION_TRIES = 20
_APPROACH_EXTENT_M = 0.15  # [m] beyond the start bound an obstacle comes from (as generate)
_MIN_DIRECTION_SINE = 0.6  # |sin| of the angle between the obstacle's and the part's motion


def _direction(rng: np.random.Generator, avoid: np.ndarray, horizontal: bool) -> np.ndarray:
    """A unit direction (horizontal for a torso) at least asin(0.6) off ``avoid``."""
    norm = float(np.linalg.norm(avoid))
    while True:
        if horizontal:
            angle = rng.uniform(0.0, 2.0 * math.pi)
            direction = np.array([math.cos(angle), math.sin(angle), 0.0])
        else:
            direction = rng.normal(size=3)
            direction /= np.linalg.norm(direction)
        if norm < 1e-6:
            return direction
        cosine = abs(float(direction @ avoid)) / norm
        if math.sqrt(max(0.0, 1.0 - cosine**2)) >= _MIN_DIRECTION_SINE:
            return direction


def _orientation(direction: np.ndarray, torso: bool) -> np.ndarray:
    """Quaternion (w, x, y, z): a torso upright (local z up) facing ``direction`` (its
    chest depth, local y, along it); a hand with its length (local z) along it."""
    if torso:
        forward = direction
        up = np.array([0.0, 0.0, 1.0])
    else:
        up = direction
        helper = np.array([0.0, 0.0, 1.0]) if abs(direction[2]) < 0.9 else np.array([1.0, 0, 0])
        forward = np.cross(up, np.cross(helper, up))
        forward /= np.linalg.norm(forward)
    rotation = np.column_stack([np.cross(forward, up), forward, up])  # local x, y, z
    return matrix_to_quat_wxyz(rotation)


def _turned(direction: np.ndarray, angle: float, rng: np.random.Generator, torso: bool):
    """``direction`` turned by ``angle`` [rad]: about the vertical for a torso, about a
    random axis normal to it for a hand."""
    if torso:
        axis = np.array([0.0, 0.0, 1.0])
    else:
        axis = np.cross(direction, rng.normal(size=3))
        axis /= np.linalg.norm(axis)
    # Rodrigues: the axis is normal to the direction
    return direction * math.cos(angle) + np.cross(axis, direction) * math.sin(angle)


def _motion(
    kind: str,
    rng: np.random.Generator,
    start: np.ndarray,
    velocity: np.ndarray,
    orientation: np.ndarray,
    t_stop: float,
    torso: bool,
    duration: float,
) -> tuple[dict, Motion]:
    """The motion table and model of ``kind`` (see the module notes): from ``start`` [m]
    at ``velocity`` [m/s] (``pass``: for ever; else until ``t_stop`` [s]);
    ``orientation`` (w, x, y, z) constant."""
    speed = float(np.linalg.norm(velocity))
    if kind == "pass":
        table = {
            "type": "constant_velocity",
            "start": start.tolist(),
            "velocity": velocity.tolist(),
            "orientation": orientation.tolist(),
        }
        return table, ConstantVelocity(start, velocity, orientation=orientation)
    direction = velocity / speed
    stop = start + velocity * t_stop
    times, positions = [0.0, t_stop], [start, stop]
    if kind == "turn":
        angle = math.radians(rng.uniform(*TURN_DEG))
        leave = _turned(direction, angle, rng, torso)
        times.append(t_stop + duration)
        positions.append(stop + leave * speed * duration)
    elif kind == "linger":
        t_leave = t_stop + rng.uniform(*LINGER_S)
        times += [t_leave, t_leave + t_stop]
        positions += [stop, start]
    table = {
        "type": "waypoints",
        "times": [float(t) for t in times],
        "positions": [p.tolist() for p in positions],
        "orientation": orientation.tolist(),
    }
    return table, Waypoints(np.array(times), np.array(positions), orientation=orientation)


def _support(axes: np.ndarray, rotation: np.ndarray, direction: np.ndarray) -> float:
    """Extent [m] of the ellipsoid from its centre along ``direction`` (unit)."""
    return float(np.linalg.norm(axes * (rotation.T @ direction)))


def _stand_off(
    start: np.ndarray,
    direction: np.ndarray,
    travel: float,
    axes: np.ndarray,
    chain_final: np.ndarray,
    bound: float,
) -> float:
    """How far [m] an obstacle may go from ``start`` along ``direction`` (at most
    ``travel``) while a lower bound of its clearance to the final arm (the chain of
    :mod:`rwoa.bench.panda_geometry`) stays above ``bound`` + 2 cm."""
    steps = np.arange(0.0, max(travel, 0.0) + 1e-9, 0.01)  # (S,) every 1 cm
    centers = start + steps[:, None] * direction
    lower = chain_distance(centers, chain_final) - CHAIN_RADIUS - float(np.max(axes))
    close = np.flatnonzero(lower <= bound + 0.02)
    return float(steps[close[0]] - 0.01) if close.size else travel


def _draw_human(
    robot: RobotModel,
    rng: np.random.Generator,
    config: SuiteConfig,
    path: NominalPath,
    part: str,
    kind: str,
    chain_final: np.ndarray,
) -> _Candidate | str:
    """One torso or hand aimed at ``part`` moving as ``kind``, or why the draw failed
    ("too slow": no crossing time; "base": no direction that misses the base).
    ``chain_final``: the final arm's chain (:func:`rwoa.bench.panda_geometry.robot_chain`)."""
    torso = bool(rng.random() < 0.5)
    axes = np.array(TORSO_AXES_M if torso else HAND_AXES_M) * rng.uniform(*SIZE_SCALE)
    speed = BODY_SPEED_MPS if torso else HAND_SPEED_MPS
    approach = float(np.max(axes)) + config.margin_envelope_m + config.spawn_clearance_m
    earliest = max(config.crossing_time_s[0], (approach + _APPROACH_EXTENT_M) / speed)
    if earliest > config.crossing_time_s[1]:
        return "too slow"
    t_cross = float(rng.uniform(earliest, config.crossing_time_s[1]))
    gap = float(rng.uniform(*STOP_GAP_M))
    bound = float(np.max(config.margin_envelope_m)) + config.spawn_clearance_m  # _clear_bound
    point, part_velocity = part_state(robot, path, part, t_cross)
    duration = config.duration_s
    times = np.linspace(0.0, duration, int(speed * duration / 0.01) + 2)  # every <= 1 cm
    for _ in range(_DIRECTION_TRIES):
        direction = _direction(rng, part_velocity, horizontal=torso)
        orientation = _orientation(direction, torso)
        rotation = quat_wxyz_to_matrix(orientation)
        velocity = speed * direction
        start = point - velocity * t_cross
        travel = speed * t_cross - max(0.0, _support(axes, rotation, direction) + gap)  # [m]
        if kind == "stop":  # it stays: stand off the final arm by the target check's bound
            travel = min(travel, _stand_off(start, direction, travel, axes, chain_final, bound))
        t_stop = max(travel / speed, 1e-3)
        motion_table, motion = _motion(
            kind, rng, start, velocity, orientation, t_stop, torso, duration
        )
        centers = np.array([motion.state(float(t)).center for t in times])  # (S, 3)
        if np.min(base_gap(centers, rotation, axes)) > config.spawn_clearance_m:
            break
    else:
        return "base"
    margin = 1.0 + config.margin_envelope_m / axes  # (3,) eta per axis
    shape = Obstacle(center=np.zeros(3), axes=axes, margin=margin)
    x, y, z = (float(v) for v in point)
    crossing = Crossing(part, False, speed, t_cross, (x, y, z))
    table = {
        "name": f"{'torso' if torso else 'hand'} ({kind})",
        "axes": axes.tolist(),
        "margin": margin.tolist(),
        "motion": motion_table,
    }
    return _Candidate(MovingObstacle(shape, motion), crossing, table, centers)


def _place(
    robot: RobotModel,
    rng: np.random.Generator,
    config: SuiteConfig,
    path: NominalPath,
    parts: list[str],
    kinds: list[str],
    rejected: dict[str, int],
) -> list[_Candidate] | None:
    chain = robot_chain(robot, path.q[-1])
    placed: list[_Candidate] = []
    for part, kind in zip(parts, kinds, strict=True):
        for _ in range(_OBSTACLE_TRIES):
            candidate = _draw_human(robot, rng, config, path, part, kind, chain)
            if isinstance(candidate, str):
                reason = candidate
            else:
                accepted = [c.moving for c in placed]
                reason = _rejection(robot, candidate, accepted, config, path, chain)
                if reason is None:
                    placed.append(candidate)
                    break
            rejected[reason] = rejected.get(reason, 0) + 1
        else:
            return None
    return placed


def _describe(category: str, placed: list[_Candidate]) -> str:
    words = []
    for k, candidate in enumerate(placed):
        crossing = candidate.crossing
        part = "EE path" if crossing.part == "ee" else crossing.part.replace("_", " ")
        words.append(
            f"#{k + 1} {candidate.table['name']} at {crossing.speed_mps:.1f} m/s heads for "
            f"the {part} (t={crossing.time_s:.2f} s)"
        )
    count = len(placed)
    return f"human {category}: {count} obstacle{'s' if count > 1 else ''}; " + "; ".join(words)


def generate_human_scenario(
    robot: RobotModel, seed: int, index: int, config: SuiteConfig
) -> GeneratedScenario:
    """Scenario ``index`` of ``seed`` of the human family (see the module notes); a pure
    function of ``(seed, index, config)``."""
    if int(index) != index or index < 0:
        raise InvalidInput("index", index, "an integer >= 0")
    rng = scenario_rng(seed, index)
    category = HUMAN_CATEGORIES[int(rng.integers(len(HUMAN_CATEGORIES)))]
    low, high = config.obstacle_count
    count = int(rng.integers(low, min(high, MAX_OBSTACLES) + 1))
    body = list(BODY_POINTS)
    parts = [
        "ee" if rng.random() < 0.5 else body[int(rng.integers(len(body)))] for _ in range(count)
    ]
    kinds = [category] + [
        HUMAN_CATEGORIES[int(rng.integers(len(HUMAN_CATEGORIES)))] for _ in range(count - 1)
    ]
    rejected: dict[str, int] = {}
    for _ in range(_SCENARIO_TRIES):
        drawn = _start_and_target(robot, rng, config, 0.0)
        if drawn is None:
            rejected["start/target"] = rejected.get("start/target", 0) + 1
            continue
        q0, x_target, path = drawn
        placed = _place(robot, rng, config, path, parts, kinds, rejected)
        if placed is None:
            rejected["restart"] = rejected.get("restart", 0) + 1
            continue
        name = scenario_id(index)
        description = _describe(category, placed)
        tables = [{**c.table, "name": f"{k + 1}: {c.table['name']}"} for k, c in enumerate(placed)]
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
        crossings = tuple(c.crossing for c in placed)
        return GeneratedScenario(
            name,
            int(index),
            int(seed),
            category,
            description,
            table,
            crossings,
            dict(sorted(rejected.items())),
        )
    raise RwoaError(
        f"human scenario {scenario_id(index)} of seed {seed}: no valid draw in "
        f"{_SCENARIO_TRIES} tries (rejected: {rejected})"
    )


__all__ = [
    "BODY_SPEED_MPS",
    "HAND_AXES_M",
    "HAND_SPEED_MPS",
    "HUMAN_CATEGORIES",
    "LINGER_S",
    "MAX_OBSTACLES",
    "SIZE_SCALE",
    "STOP_GAP_M",
    "TORSO_AXES_M",
    "TURN_DEG",
    "generate_human_scenario",
]
