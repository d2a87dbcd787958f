"""Simulation: MuJoCo and kinematic simulators, the episode runner, metrics, trajectory logs.

MuJoCo is imported only in this package. Pinocchio and coal are imported (lazily) only
by :func:`recompute_clearances`, the independent check of a saved trajectory.
"""

from rwoa.sim.base import Clearance, PhysicsLog, SimOptions, SimState, Simulator
from rwoa.sim.episode import Episode, EpisodeSetup, run_episode
from rwoa.sim.kinematic import KinematicSimulator
from rwoa.sim.metrics import METRIC_FIELDS, Tolerances, compute_metrics, write_metrics
from rwoa.sim.mujoco_sim import MujocoSimulator
from rwoa.sim.scenario import Scenario, list_scenarios, load_scenario, scenario_path
from rwoa.sim.trajectory import (
    RecomputedClearances,
    Trajectory,
    load_trajectory,
    recompute_clearances,
    save_trajectory,
)

__all__ = [
    "METRIC_FIELDS",
    "Clearance",
    "Episode",
    "EpisodeSetup",
    "KinematicSimulator",
    "MujocoSimulator",
    "PhysicsLog",
    "RecomputedClearances",
    "Scenario",
    "SimOptions",
    "SimState",
    "Simulator",
    "Tolerances",
    "Trajectory",
    "compute_metrics",
    "list_scenarios",
    "load_scenario",
    "load_trajectory",
    "recompute_clearances",
    "run_episode",
    "save_trajectory",
    "scenario_path",
    "write_metrics",
]
