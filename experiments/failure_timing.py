"""When, against which obstacle's motion, a method's collisions on the suite happen.

For each scenario a method collides in (kinematic), this prints the obstacle whose
clearance from the arm is the smallest, that clearance and its time, and how long before
it that obstacle last changed its velocity (by more than 0.1 m/s: a stop, a turn, a
leave; "never" for an obstacle at constant velocity since the start). A method that
extrapolates the obstacles' current velocities can only see a change of course once it
has happened: a hit 0.15 s after one left that long to react.

    python experiments/failure_timing.py [--family human] [--seeds 100:30,101:30]
        [--method predictive]

~2 min per 30 scenarios on the 2-core machine.
"""

from __future__ import annotations

import argparse

import numpy as np

from rwoa.bench.families import draw_scenario
from rwoa.bench.suite_config import SuiteConfig
from rwoa.robot import load_robot
from rwoa.scenario_run import run_scenario

CHANGE_MPS = 0.1  # [m/s] a change of velocity larger than this is a change of course
STEP_S = 0.01  # [s] the time resolution of the search


def last_change(motion, t: float) -> float | None:
    """The time [s] of ``motion``'s last change of velocity before ``t``, or None."""
    velocity = motion.at(t).linear_velocity
    for s in np.arange(t - STEP_S, -STEP_S / 2, -STEP_S):
        if np.linalg.norm(motion.at(float(s)).linear_velocity - velocity) > CHANGE_MPS:
            return float(s + STEP_S)
    return None


def closest_approach(robot, setup, t: np.ndarray, q: np.ndarray) -> tuple[int, float, float]:
    """(obstacle, clearance [m], time [s]) of the smallest clearance over the control
    steps, every 20 ms."""
    best = (0, np.inf, 0.0)
    for k in range(0, len(t), 2):
        for j, motion in enumerate(setup.obstacles):
            d = robot.clearance(q[k], [motion.at(float(t[k]))]).minimum
            if d < best[1]:
                best = (j, float(d), float(t[k]))
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--family", default="human")
    parser.add_argument("--seeds", default="100:30,101:30", help="SEED:COUNT,...")
    parser.add_argument("--method", default="predictive")
    args = parser.parse_args()
    robot = load_robot("panda")
    config = SuiteConfig(family=args.family)
    print("| scenario | obstacle | min clearance [m] | at [s] | its last change of course |")
    print("|---|---|---|---|---|")
    for item in args.seeds.split(","):
        seed, count = (int(x) for x in item.split(":"))
        for index in range(count):
            drawn = draw_scenario(robot, seed, index, config)
            scenario = drawn.to_scenario("kinematic")
            result = run_scenario(
                scenario, args.method, "kinematic", robot=robot, progress=False, plots=False
            )
            if not result.metrics["collision"]:
                continue
            episode = result.episode
            setup = scenario.episode_setup(robot)
            t, q = np.asarray(episode.control_t), np.asarray(episode.control_q)
            j, d, at = closest_approach(robot, setup, t, q)
            changed = last_change(setup.obstacles[j], at)
            when = "never" if changed is None else f"{at - changed:.2f} s before"
            print(f"| seed {seed} {drawn.scenario_id} | #{j + 1} | {d:+.3f} | {at:.2f} | {when} |",
                  flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
