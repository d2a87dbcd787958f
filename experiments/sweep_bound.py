"""How much clearance any arm motion can keep from obstacle 2 in Section VI's sweep cases.

`predictive` fails 3 of the 18 cases of `rwoa paper --sweep` (obstacle 2, the 2 m/s bar
across the arm's body, shifted +5 cm in x, +5 cm in y or -5 cm in z), and `rwoa` (no
acceleration limits) fails the +5 cm y case too. This script asks whether a case can be
passed at all within the Panda's limits. It solves a **relaxation**: obstacle 2 alone
(no obstacle 1, no target, no floor, no self-collision), from the scenario's start at
rest, the arm's joint accelerations piecewise constant over ``--bin-s`` within the
datasheet limits (times ``--accel-scale``), velocity and position limits as penalties
(a found motion may exceed them by a few per cent: more room, not less); the objective
is a soft minimum (sharpness 100 /m) over time of the body's signed distance
to the obstacle, sampled every 0.02 s. L-BFGS-B from several starts: the trajectories of
`predictive` and `rwoa` on the case (the change over each bin of their commanded
velocity, clipped to the limits), rest,
and random ones, each refined with a 10 times sharper soft minimum. Every start, its
optimum and the refined one are then **verified**: its body clearance
re-sampled at 1 kHz with the exact distances (``RobotModel.clearance``), and its
largest velocity / position-limit ratio. The best verified clearance is printed.

What it shows and what not: a clearance of ``c < 0`` from every start is evidence that
no motion within the limits clears obstacle 2 in that case, since every controller's
motion is a candidate of the relaxation. It is not a proof: the optimizer is local.

    python experiments/sweep_bound.py [--cases o2y+,o2x+,o2z-,center] [--starts 20]
        [--accel-scale 1] [--bin-s 0.05] [--json FILE]

~1 min per start and case on the 2-core machine (``--bin-s 0.02``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import minimize

from rwoa.control.avoidance.predictive import ACCELERATION_LIMITS
from rwoa.paper_experiment import shift_obstacles
from rwoa.scenario_run import load, run_scenario

CASES = {  # name: (obstacle, axis, offset [m]); None: unshifted
    "center": None,
    "o2x+": (1, 0, 0.05),
    "o2y+": (1, 1, 0.05),
    "o2z-": (1, 2, -0.05),
}
SAMPLE_S = 0.02  # [s] clearance samples of the objective
VERIFY_S = 0.001  # [s] clearance samples of the verification (physics rate)
PENALTY = 100.0  # weight of the squared velocity and position-limit excess


class Relaxation:
    """The max-min-clearance problem of one case (see the module notes)."""

    def __init__(
        self, case: str, *, duration_s: float = 1.2, bin_s: float = 0.05,
        accel_scale: float = 1.0, softness: float = 100.0,
    ) -> None:  # fmt: skip
        scenario = load("paper")
        self.robot = scenario.load_robot()
        shift = CASES[case]
        if shift is not None:
            offsets = np.zeros((2, 3))
            offsets[shift[0], shift[1]] = shift[2]
            scenario = shift_obstacles(scenario, offsets)
        self.scenario = scenario
        setup = scenario.episode_setup(self.robot)
        self.obstacle = setup.obstacles[1]
        self.q0 = np.array(setup.q0, dtype=float)
        self.a_max = np.array(ACCELERATION_LIMITS["panda"]) * accel_scale
        self.bins = int(round(duration_s / bin_s))
        self.bin_s = bin_s
        self.softness = softness
        self.times = np.arange(0.0, duration_s + 1e-9, SAMPLE_S)
        self.position_map, self.velocity_map = self.maps(self.times)
        self._snapshots = [[self.obstacle.at(float(t))] for t in self.times]

    def maps(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(P, V)`` with ``q(t) = q0 + P A`` and ``dq(t) = V A`` for the bins' accelerations
        ``A`` (bins, n): the arm starts at rest."""
        start = np.arange(self.bins) * self.bin_s
        inside = np.clip(times[:, None] - start[None, :], 0.0, self.bin_s)  # (T, bins)
        after = np.maximum(times[:, None] - start[None, :] - self.bin_s, 0.0)
        return 0.5 * inside**2 + inside * after, inside

    def objective(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        """Minus the soft minimum of the sampled clearances, plus the limit penalties."""
        robot, n = self.robot, self.robot.dof
        accel = x.reshape(self.bins, n)
        q = self.q0 + self.position_map @ accel
        dq = self.velocity_map @ accel
        distance = np.empty(self.times.shape[0])
        gradient = np.empty((self.times.shape[0], n))
        for i, snapshot in enumerate(self._snapshots):
            pair = robot.closest_pairs(
                np.clip(q[i], robot.q_lower, robot.q_upper), snapshot, 1, portion="body"
            )[0]
            distance[i] = pair.distance
            gradient[i] = pair.normal @ pair.jacobian[:3]
        smallest = distance.min()
        weight = np.exp(-self.softness * (distance - smallest))
        soft = smallest - np.log(weight.sum()) / self.softness
        d_soft = self.position_map.T @ ((weight / weight.sum())[:, None] * gradient)
        speed_over = np.maximum(np.abs(dq) - robot.dq_max, 0.0)
        below = np.maximum(robot.q_lower - q, 0.0)
        above = np.maximum(q - robot.q_upper, 0.0)
        value = -soft + PENALTY * ((speed_over**2).sum() + (below**2).sum() + (above**2).sum())
        d_penalty = 2 * PENALTY * (
            self.velocity_map.T @ (speed_over * np.sign(dq))
            + self.position_map.T @ (above - below)
        )  # fmt: skip
        return float(value), (d_penalty - d_soft).ravel()

    def fitted(self, method: str) -> np.ndarray:
        """``method``'s kinematic trajectory on the case as bin accelerations: each bin's
        change of its commanded joint velocity, clipped to the limits."""
        episode = run_scenario(
            self.scenario, method, "kinematic", robot=self.robot, progress=False, plots=False
        ).episode
        t, command = np.asarray(episode.control_t), np.asarray(episode.control_dq_cmd)
        edges = np.arange(self.bins + 1) * self.bin_s
        # the velocity at each bin edge: the mean of the commands held before and after
        # it (the simulator holds each command over its period; the bins ramp)
        after = np.clip(np.searchsorted(t, edges + 1e-9, side="right") - 1, 0, len(t) - 1)
        before = np.maximum(after - 1, 0)
        edge_velocity = 0.5 * (command[before] + command[after])
        edge_velocity[0] = 0.0  # the arm starts at rest
        accel = np.diff(edge_velocity, axis=0) / self.bin_s
        return np.clip(accel, -self.a_max, self.a_max).ravel()

    def solve(self, x0: np.ndarray, iterations: int = 300) -> np.ndarray:
        bounds = [(-a, a) for _ in range(self.bins) for a in self.a_max]
        result = minimize(
            self.objective, x0, jac=True, method="L-BFGS-B", bounds=bounds,
            options={"maxiter": iterations},
        )  # fmt: skip
        return result.x

    def verify(self, x: np.ndarray) -> dict[str, float]:
        """The trajectory's body clearance at 1 kHz (exact distances) and its largest
        velocity and position-limit ratios (1: at the limit)."""
        robot = self.robot
        times = np.arange(0.0, self.times[-1] + 1e-9, VERIFY_S)
        position_map, velocity_map = self.maps(times)
        accel = x.reshape(self.bins, robot.dof)
        q = self.q0 + position_map @ accel
        dq = velocity_map @ accel
        clearance = min(
            robot.clearance(np.clip(qi, robot.q_lower, robot.q_upper), [self.obstacle.at(t)]).body
            for qi, t in zip(q, times, strict=True)
        )
        centre = 0.5 * (robot.q_upper + robot.q_lower)
        half = 0.5 * (robot.q_upper - robot.q_lower)
        return {
            "clearance_m": float(clearance),
            "velocity_ratio": float(np.max(np.abs(dq) / robot.dq_max)),
            "position_ratio": float(np.max(np.abs(q - centre) / half)),
        }


def bound(
    case: str, starts: int, accel_scale: float, bin_s: float = 0.05, seed: int = 0
) -> dict[str, Any]:
    """The best verified clearance of ``starts`` starts (the first two: `predictive` and
    `rwoa`, then rest, then random) on ``case``."""
    problem = Relaxation(case, accel_scale=accel_scale, bin_s=bin_s)
    rng = np.random.default_rng(seed)
    size = problem.bins * problem.robot.dof
    tried = []
    for k in range(starts):
        if k < 2:
            x0, origin = problem.fitted(("predictive", "rwoa")[k]), ("predictive", "rwoa")[k]
        elif k == 2:
            x0, origin = np.zeros(size), "rest"
        else:
            scale = rng.uniform(0.2, 1.0)
            x0 = rng.uniform(-1.0, 1.0, (problem.bins, problem.robot.dof)) * problem.a_max * scale
            x0, origin = x0.ravel(), "random"
        # the start itself, then the soft minimum's optimum, then a 10 times sharper one
        # from there: the best verified of the three
        candidates = [x0, problem.solve(x0)]
        softness = problem.softness
        problem.softness = 10 * softness
        candidates.append(problem.solve(candidates[-1]))
        problem.softness = softness
        checked = max((problem.verify(x) for x in candidates), key=lambda r: r["clearance_m"])
        tried.append({"start": origin, **checked})
        print(f"{case} start {k} ({origin}): {checked}", flush=True)
    best = max(tried, key=lambda r: r["clearance_m"])
    return {"case": case, "accel_scale": accel_scale, "bin_s": bin_s, "starts": tried,
            "best": best}  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cases", default="o2y+,o2x+,o2z-,center")
    parser.add_argument("--starts", type=int, default=20)
    parser.add_argument("--accel-scale", type=float, default=1.0)
    parser.add_argument("--bin-s", type=float, default=0.05, help="[s] acceleration bins")
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    results = []
    for case in args.cases.split(","):
        if case not in CASES:
            parser.error(f"--cases: {case!r} is not one of {', '.join(CASES)}")
        results.append(bound(case, args.starts, args.accel_scale, args.bin_s))
    print("| case | acceleration limits | best body clearance [m] | from | velocity ratio |")
    print("|---|---|---|---|---|")
    for r in results:
        b = r["best"]
        print(
            f"| {r['case']} | datasheet x {r['accel_scale']:g} | {b['clearance_m']:+.4f} "
            f"| {b['start']} | {b['velocity_ratio']:.3f} |"
        )
    if args.json is not None:
        args.json.write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
