"""Soak of ``rwoa``: a long run cycling the EE between targets, obstacles now and then,
with and without the null-space posture term (``ControllerParams.posture_gain``).

    python benchmarks/soak.py [--steps 60000] [--segment 600] [--seed 0] [--json OUT]

The Panda starts at its ready pose (``robot.q_default``) and its EE is sent, segment
after segment (``--segment`` control steps at 100 Hz each: 6 s), to one of three
targets in turn (the start's EE position and two points 0.23 m from it and 0.45 m
apart; the start's orientation throughout), by swapping the controller's DS (``LinearDS``, gain 1.5
1/s) without a reset, as an application would. In one segment in three, chosen at
random, once the EE has arrived (after a third of the segment), a 5 cm sphere appears
0.25 m (d_i) from the robot on a random side of a body link (one of ``panda_link3`` ..
``panda_link5``) and comes straight at it at 0.15 m/s for 1.2 s (to 7 cm, had the arm
stayed), waits 0.3 s and is gone: the body term swings the elbow away, and the rest of
the segment (2.5 s) shows whether the posture comes back. The joints follow the command
exactly (kinematic, ``q += dq dt``), from the same start, with the same targets and
obstacles in both runs.

Reported per run (numbers, not a timed test), from the joints and the EE at the end of
each segment (a visit): per target, the largest joint-space difference between any two
visits (max over joints of |q_i - q_j| [rad], and the Euclidean norm), also among the
visits whose segment had no obstacle; the largest EE position error at the visits [m];
the largest distance between the controller's reference xi_d and the EE over the whole
run [m] (reference drift); whether any command or reference was not finite; and the
smallest clearance between the robot and an obstacle while one was there [m].
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
from pathlib import Path

import numpy as np

from rwoa import LinearDS, Obstacle
from rwoa.control import ControllerParams, make_controller
from rwoa.robot import RobotModel, load_robot

DT = 0.01  # [s], 100 Hz as in the paper
LINKS = ("panda_link3", "panda_link4", "panda_link5")
TARGET_OFFSETS = np.array([[0.0, 0.0, 0.0], [0.05, 0.2, -0.1], [-0.1, -0.2, 0.05]])  # [m]


APPEAR, SPEED, APPROACH_S, WAIT_S = 1.0 / 3.0, 0.15, 1.2, 0.3  # [-], [m/s], [s], [s]
"""When in a segment the obstacle appears (fraction), its speed toward the link, how long
it comes and how long it then stays."""


def plan(robot: RobotModel, steps: int, segment: int, seed: int) -> list[dict]:
    """The segments: each a target index and, one in three, an obstacle (link, side) that
    comes at the arm once the EE has arrived; the same for both runs."""
    rng = np.random.default_rng(seed)
    count = max(1, steps // segment)
    segments = []
    for index in range(count):
        entry: dict = {"target": index % len(TARGET_OFFSETS), "obstacle": None}
        if rng.random() < 1.0 / 3.0:
            direction = rng.normal(size=3)
            entry["obstacle"] = {
                "link": str(rng.choice(LINKS)),
                "direction": (direction / np.linalg.norm(direction)).tolist(),
                "clearance_m": 0.25,
            }
        segments.append(entry)
    return segments


def place(robot: RobotModel, q: np.ndarray, spec: dict) -> np.ndarray:
    """The center (3,) [m] of a 5 cm sphere on ``spec["direction"]`` from the link's
    origin, its clearance to the robot ``spec["clearance_m"]`` (bisection)."""
    origin = robot.frame_pose(q, spec["link"]).position
    direction = np.array(spec["direction"])
    low, high = 0.05, 1.5
    for _ in range(40):
        middle = 0.5 * (low + high)
        sphere = Obstacle(center=origin + middle * direction, axes=[0.05] * 3)
        distances = robot.clearance(q, [sphere])
        if min(distances.body, distances.ee) < spec["clearance_m"]:
            low = middle
        else:
            high = middle
    return origin + high * direction


def obstacle_at(spec: dict, start: np.ndarray, tau: float) -> Obstacle | None:
    """The sphere ``tau`` [s] after it appeared at ``start`` (3,), or None once gone."""
    if tau > APPROACH_S + WAIT_S:
        return None
    inward = -np.array(spec["direction"])
    moving = tau < APPROACH_S
    center = start + inward * SPEED * min(tau, APPROACH_S)
    velocity = inward * SPEED if moving else np.zeros(3)
    return Obstacle(center=center, axes=[0.05] * 3, linear_velocity=velocity)


def soak(robot: RobotModel, params: ControllerParams, segments: list[dict], segment: int):
    """One run: the per-visit joints and EE errors and the run's extremes."""
    q = np.array(robot.q_default, dtype=float)
    start_position = robot.ee_position(q)
    targets = start_position + TARGET_OFFSETS
    controller = make_controller("rwoa", robot, LinearDS(targets[0], 1.5), params)
    visits: dict[int, list[np.ndarray]] = {k: [] for k in range(len(targets))}
    ee_errors: dict[int, list[float]] = {k: [] for k in range(len(targets))}
    obstacle_visit: dict[int, list[bool]] = {k: [] for k in range(len(targets))}
    finite, worst_reference, worst_clearance, step = True, 0.0, np.inf, 0
    rest = q.copy()
    for entry in segments:
        controller.ds = LinearDS(targets[entry["target"]], 1.5)
        spec, start, appear = entry["obstacle"], None, int(segment * APPEAR)
        for k in range(segment):
            obstacles = []
            if spec is not None and k >= appear:
                if start is None:
                    start = place(robot, q, spec)
                sphere = obstacle_at(spec, start, (k - appear) * DT)
                obstacles = [] if sphere is None else [sphere]
            dq = controller.step(q, step * DT, obstacles, DT)
            finite &= bool(np.isfinite(dq).all())
            q = q + dq * DT
            step += 1
            reference = controller.reference
            finite &= bool(np.isfinite(reference).all())
            drift = float(np.linalg.norm(reference - robot.ee_position(q)))
            worst_reference = max(worst_reference, drift)
            if obstacles:
                worst_clearance = min(worst_clearance, robot.clearance(q, obstacles).minimum)
        visits[entry["target"]].append(q.copy())
        obstacle_visit[entry["target"]].append(entry["obstacle"] is not None)
        ee_errors[entry["target"]].append(
            float(np.linalg.norm(robot.ee_position(q) - targets[entry["target"]]))
        )
    per_target = []
    for k, qs in visits.items():
        stacked = np.array(qs)  # (visits, n)
        difference = stacked[:, None, :] - stacked[None, :, :]
        clean = ~np.array(obstacle_visit[k])  # visits whose segment had no obstacle
        clean_difference = difference[clean][:, clean]
        per_target.append(
            {
                "target": k,
                "visits": len(qs),
                "max_joint_difference_rad": float(np.abs(difference).max()),
                "max_joint_distance_rad": float(np.linalg.norm(difference, axis=-1).max()),
                "clean_visits": int(clean.sum()),
                "clean_max_joint_difference_rad": float(np.abs(clean_difference).max()),
                "visit_from_first_rad": np.abs(stacked - stacked[0]).max(axis=1).tolist(),
                "max_ee_error_m": float(max(ee_errors[k])),
                "max_from_rest_rad": float(np.abs(stacked - rest).max()),
            }
        )
    return {
        "steps": step,
        "finite": finite,
        "max_reference_drift_m": worst_reference,
        "min_clearance_m": float(worst_clearance),
        "max_joint_difference_rad": max(t["max_joint_difference_rad"] for t in per_target),
        "max_joint_distance_rad": max(t["max_joint_distance_rad"] for t in per_target),
        "clean_max_joint_difference_rad": max(
            t["clean_max_joint_difference_rad"] for t in per_target
        ),
        "max_ee_error_m": max(t["max_ee_error_m"] for t in per_target),
        "targets": per_target,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=60_000, help="control steps per run")
    parser.add_argument("--segment", type=int, default=600, help="steps per target visit")
    parser.add_argument("--seed", type=int, default=0, help="seed of the obstacles")
    parser.add_argument("--json", type=Path, help="write the results here")
    args = parser.parse_args(argv)
    robot = load_robot("panda")
    segments = plan(robot, args.steps, args.segment, args.seed)
    default = ControllerParams()
    runs = {
        f"posture_gain={default.posture_gain:g}": soak(robot, default, segments, args.segment),
        "posture_gain=0": soak(robot, ControllerParams(posture_gain=0.0), segments, args.segment),
    }
    print(
        f"rwoa soak on panda: {args.steps} steps, {len(segments)} visits of "
        f"{len(TARGET_OFFSETS)} targets, "
        f"{sum(s['obstacle'] is not None for s in segments)} with an obstacle, seed {args.seed}"
    )
    print(
        f"{'run':18} {'max dq visits':>14} {'|dq| visits':>12} {'no-obstacle':>12} "
        f"{'EE err':>9} {'ref drift':>10} {'min clear':>10} finite"
    )
    for name, result in runs.items():
        print(
            f"{name:18} {result['max_joint_difference_rad']:12.4f} rad "
            f"{result['max_joint_distance_rad']:8.4f} rad "
            f"{result['clean_max_joint_difference_rad']:8.4f} rad "
            f"{result['max_ee_error_m']:7.4f} m "
            f"{result['max_reference_drift_m']:8.4f} m {result['min_clearance_m']:8.4f} m "
            f"{result['finite']}"
        )
    if args.json is not None:
        arguments = sys.argv[1:] if argv is None else argv
        payload = {
            "command": " ".join(["python benchmarks/soak.py", *arguments]),
            "machine": platform.platform(),
            "segments": segments,
            "runs": runs,
        }
        args.json.write_text(json.dumps(payload, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
