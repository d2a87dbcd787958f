"""A prototype: `predictive` tracking a plan re-made every ``period`` (not a method).

The receding-horizon form of :mod:`plan_track`: every ``--period-s`` (0.2 s) the oracle's
search (:mod:`rwoa.bench.oracle`) re-plans from the arm's current joints *and velocity*
(``make_problem(..., dq0=...)``) to the goal posture, against the obstacles extrapolated
at their current velocities, warm-started from the previous plan, with at most
``--budget-s`` of search. A plan made at ``t`` is used from ``t + period`` on (as if it
had been computed in the background meanwhile; the first one from the start, planned
before the arm moves); until then, and where a re-plan finds nothing, the previous plan
is tracked. The QP tracks the plan (as in :mod:`plan_track`) and keeps all its safety
rows.

Not real-time as written (the re-plan runs inside the step); it tests whether
re-planning does what one plan did not.

    python experiments/replan_track.py [--family human] [--scenarios 60] [--first 0]
        [--seed 0] [--period-s 0.2] [--budget-s 0.3]

prints per scenario the outcome and how many re-plans found a trajectory.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))

from plan_track import PLAN_DT, PlanTrack, extrapolated, run_scenarios  # noqa: E402

from rwoa.bench import oracle  # noqa: E402
from rwoa.bench.nominal_path import configuration_at, nominal_path  # noqa: E402


class ReplanTrack(PlanTrack):
    """`predictive` tracking a plan re-made every ``period_s`` (module notes)."""

    def __init__(self, period_s: float = 0.2, budget_s: float = 0.3, arrival_s: float = 4.5,
                 delay_s: float | None = None, **options) -> None:  # fmt: skip
        self.period_s, self.arrival_s = period_s, arrival_s
        self.delay_s = period_s if delay_s is None else delay_s
        self.found = 0
        self.tried = 0
        super().__init__(budget_s=budget_s, **options)

    def reset(self) -> None:
        super().reset()
        self._plans: list[tuple[float, float, np.ndarray]] = []  # (made at, used from, q)
        self._next = 0.0

    def replan(self, robot, q, dq, obstacles, t: float) -> np.ndarray | None:
        """Joint positions (T, n) every ``PLAN_DT`` from ``t``, or None."""
        goal = self._posture_goal(robot, q)
        arrival = max(self.arrival_s - t, 1.5)
        duration = arrival + 0.5
        params = oracle.OracleParams(
            budget_s=self.budget_s, arrival_s=arrival, max_starts=3, max_iterations=60
        )
        problem = oracle.make_problem(
            robot, q, goal, extrapolated(obstacles), duration, params, dq0=dq
        )
        times = oracle.knot_times(params.knots, arrival)[1:-1]
        starts = []
        if self._plans:  # the previous plan, where it would be at the new knot times
            made, _, previous = self._plans[-1]
            index = np.clip(np.round((t + times - made) / PLAN_DT).astype(int), 0,
                            previous.shape[0] - 1)  # fmt: skip
            starts.append(("previous", previous[index]))
        nominal = nominal_path(robot, q, self._goal[0], self.ds_gain, duration)
        starts.append(("nominal", np.array([configuration_at(nominal, float(s)) for s in times])))
        fraction = np.linspace(0.0, 1.0, params.knots + 2)[1:-1, None]
        starts.append(("straight", q + fraction * (goal - q)))
        found = oracle.search_trajectory(problem, params, lambda interior: True, starts)
        self.tried += 1
        if found.interior is None:
            return None
        self.found += 1
        samples = np.arange(0.0, duration + 1e-9, PLAN_DT)
        return oracle.sample_trajectory(problem, params, found.interior, samples)

    def plan_at(self, robot, q, obstacles, t: float) -> tuple[np.ndarray, float] | None:
        """Re-plan every ``period_s``; the newest plan usable at ``t`` (see the module
        notes) and the time it was made from, or None."""
        if t >= self._next - 1e-9:
            self._next = t + self.period_s
            dq = self._dq_prev if self._dq_prev is not None else np.zeros(robot.dof)
            plan = self.replan(robot, q, dq, obstacles, t)
            if plan is not None:
                self._plans.append((t, t + self.delay_s if self._plans else 0.0, plan))
        usable = [p for p in self._plans if p[1] <= t + 1e-9]
        if not usable:
            return None
        made, _, plan = usable[-1]
        return plan, made


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--family", choices=("default", "human"), default="human")
    parser.add_argument("--scenarios", type=int, default=60)
    parser.add_argument("--first", type=int, default=0, help="index of the first scenario")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--period-s", type=float, default=0.2)
    parser.add_argument("--budget-s", type=float, default=0.3)
    parser.add_argument("--delay-s", type=float, default=None, help="default: the period")
    args = parser.parse_args()
    made: list[ReplanTrack] = []

    def factory():
        made.append(ReplanTrack(args.period_s, args.budget_s, delay_s=args.delay_s))
        return made[-1]

    indices = range(args.first, args.first + args.scenarios)
    run_scenarios(
        "replan_track", factory, args.family, args.seed, indices,
        lambda: f"plans found {made[-1].found} of {made[-1].tried}",
    )  # fmt: skip


if __name__ == "__main__":
    main()
