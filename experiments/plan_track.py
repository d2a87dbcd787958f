"""A prototype: `predictive` tracking one offline plan made at the first step (not a method).

At the first control step the oracle's search (:mod:`rwoa.bench.oracle`) plans a joint
trajectory to the goal against the obstacles *extrapolated at their current velocities*
(what `predictive` knows then; not their true future), with at most ``--budget-s`` of
search. The QP then tracks the plan (a joint-velocity pull ``weight |dq - dq_ref|^2``
with ``dq_ref = dq_plan(t) + gain (q_plan(t) - q)``, and the EE task velocity replaced by
the plan's) and keeps all its safety rows, which answer what the plan did not foresee.
Without a plan (none found in the budget) it is `predictive` unchanged.

This tests whether a plan over the whole horizon, with the acceleration limits inside
it, does what the local QP cannot. It is not real-time (the first step takes the whole
search) and plans only once: a usable version re-plans from the current state in the
background (docs/predictive.md).

    python experiments/plan_track.py [--family human] [--scenarios 60] [--seed 0]
        [--budget-s 5] [--baseline]

runs the suite's scenarios in the kinematic simulator and prints, per scenario, the
outcome and whether a plan was found; ``--baseline`` runs `predictive` itself instead.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))

from escape_sampling import Pulled  # noqa: E402

from rwoa.bench import oracle  # noqa: E402
from rwoa.bench.nominal_path import configuration_at, nominal_path  # noqa: E402
from rwoa.control.avoidance import _predictive_kernels as kernels  # noqa: E402
from rwoa.control.avoidance.predictive import Predictive, PredictiveParams  # noqa: E402
from rwoa.obstacles import ConstantVelocity, MovingObstacle  # noqa: E402

PLAN_DT = 0.01
"""[s] between the plan's samples."""


def extrapolated(obstacles) -> list[MovingObstacle]:
    """The snapshots ``obstacles`` moved on at their current linear and angular velocity
    (what `predictive` predicts), as the oracle's moving obstacles."""
    return [
        MovingObstacle(o, ConstantVelocity(o.center, o.linear_velocity, o.angular_velocity,
                                           o.orientation))
        for o in obstacles
    ]  # fmt: skip


class PlanTrack(Pulled):
    """`predictive` tracking a plan made at its first step (module notes)."""

    def __init__(
        self, weight: float = 10.0, gain: float = 5.0, budget_s: float = 5.0,
        duration_s: float = 6.0, ds_gain: float = 1.5, along: bool = False,
    ) -> None:  # fmt: skip
        self.weight, self.gain, self.budget_s = weight, gain, budget_s
        self.along = along
        self.duration_s, self.ds_gain = duration_s, ds_gain
        self.plan_seconds: list[float] = []
        super().__init__(PredictiveParams())

    def reset(self) -> None:
        super().reset()
        self._steps = 0
        self._plan: np.ndarray | None = None
        self._planned = False
        self._pull: np.ndarray | None = None

    def make_plan(self, robot, q, obstacles) -> np.ndarray | None:
        """Joint positions (T, n) every ``PLAN_DT`` from now, or None."""
        goal = self._posture_goal(robot, q)
        params = oracle.OracleParams(budget_s=self.budget_s)
        problem = oracle.make_problem(
            robot, q, goal, extrapolated(obstacles), self.duration_s, params
        )
        nominal = nominal_path(robot, q, self._goal[0], self.ds_gain, self.duration_s)
        times = oracle.knot_times(params.knots, params.arrival_s)[1:-1]
        knots = np.array([configuration_at(nominal, float(t)) for t in times])
        rng = np.random.default_rng(0)
        starts = oracle.initial_guesses(problem, params.knots, rng, params.max_starts, knots)
        found = oracle.search_trajectory(problem, params, lambda interior: True, starts)
        if found.interior is None:
            return None
        samples = np.arange(0.0, self.duration_s + 1e-9, PLAN_DT)
        return oracle.sample_trajectory(problem, params, found.interior, samples)

    def _safety_rows(self, robot, q, dq_prev, obstacles, rows, a_rows, b_rows, weights):
        """With a plan and ``along``: the predicted rows linearized along the plan (the
        arm where the plan puts it at each horizon, moving at the pull), so that a
        clear plan's rows hold along it; otherwise Predictive's."""
        if self._pull is None or not self.along:
            return super()._safety_rows(robot, q, dq_prev, obstacles, rows, a_rows, b_rows, weights)
        plan, elapsed = self._plan_now
        k = np.round((elapsed + self._horizons) / PLAN_DT).astype(int)
        k = np.minimum(k, plan.shape[0] - 1)
        speed, fastest = kernels.obstacle_speeds(rows)
        closest = self._present_rows(robot, q, obstacles, rows, fastest, a_rows, b_rows, weights)
        self._predicted_rows(
            robot, plan[k], self._pull, obstacles, rows, speed, a_rows, b_rows, weights
        )
        return closest

    def plan_at(self, robot, q, obstacles, t: float) -> tuple[np.ndarray, float] | None:
        """The plan to track at ``t`` [s] and the time it starts from, or None: here the
        one plan, made at the first step."""
        if not self._planned:
            self._planned = True
            start = time.perf_counter()
            self._plan = self.make_plan(robot, q, obstacles)
            self.plan_seconds.append(time.perf_counter() - start)
        return None if self._plan is None else (self._plan, 0.0)

    def command(self, robot, params, state, q, dt, obstacles, rows, x_dot):
        t = self._steps * dt
        self._steps += 1
        found = self.plan_at(robot, q, obstacles, t)
        self._pull = None
        if found is not None:
            plan, made = found
            k = min(int(round((t - made) / PLAN_DT)), plan.shape[0] - 2)
            here, after = plan[k], plan[k + 1]
            self._pull = (after - here) / PLAN_DT + self.gain * (here - q)
            self._plan_now = (plan, t - made)
            x_dot = x_dot.copy()
            x_dot[:3] = state.ee_jacobian[:3] @ self._pull
        return super().command(robot, params, state, q, dt, obstacles, rows, x_dot)


def run_scenarios(name, factory, family, seed, indices, describe) -> int:
    """Register ``factory`` as method ``name``, run it on the suite's scenarios
    ``indices`` of ``family`` and ``seed`` (kinematic), print each outcome with
    ``describe()`` (the last strategy made) and return how many succeeded."""
    from rwoa.bench.families import draw_scenario
    from rwoa.bench.suite_config import SuiteConfig
    from rwoa.methods import register_method
    from rwoa.robot import load_robot
    from rwoa.scenario_run import run_scenario

    register_method(
        name, factory, modulate=False, safety=False, measured_reference=True, catch_up=3.0
    )
    robot = load_robot("panda")
    config = SuiteConfig(family=family)
    succeeded = 0
    for index in indices:
        scenario = draw_scenario(robot, seed, index, config)
        metrics = run_scenario(
            scenario.to_scenario("kinematic"), name, "kinematic", robot=robot, progress=False,
            plots=False,
        ).metrics  # fmt: skip
        ok = (not metrics["collision"]) and bool(metrics["reached"])
        succeeded += ok
        print(f"{scenario.scenario_id} {'ok' if ok else 'FAIL'} min clearance "
              f"{metrics['min_clearance_m']:+.3f} m {describe()}", flush=True)  # fmt: skip
    print(f"succeeded {succeeded} of {len(indices)}")
    return succeeded


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--family", choices=("default", "human"), default="human")
    parser.add_argument("--scenarios", type=int, default=60)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--budget-s", type=float, default=5.0)
    parser.add_argument("--baseline", action="store_true", help="run predictive itself")
    parser.add_argument("--along", action="store_true", help="predicted rows along the plan")
    args = parser.parse_args()
    made: list = []

    def factory():
        made.append(
            Predictive() if args.baseline else PlanTrack(budget_s=args.budget_s, along=args.along)
        )
        return made[-1]

    def describe() -> str:
        if args.baseline:
            return ""
        found = "found" if made[-1]._plan is not None else "none"
        return f"plan {found} in {made[-1].plan_seconds[-1]:.2f} s"

    run_scenarios("plan_track", factory, args.family, args.seed, range(args.scenarios), describe)


if __name__ == "__main__":
    main()
