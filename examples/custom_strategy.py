"""Plug your own avoidance strategy into the controller (public names only).

The strategy below, "brake", runs the paper's task solution and slows the whole arm down
as the closest link-obstacle pair gets near (a speed limit that grows linearly from 0
at ``stop`` to 1 at ``free``). A controller is composed of robot + DS + strategy +
parameters; the strategy says which distances it needs and maps the task velocity x_dot
(6,) to joint velocities. Panda, one obstacle moving toward the arm, a plain loop of a
few steps, no simulator.

    python examples/custom_strategy.py [--headless] [--steps 60]
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

import numpy as np

from rwoa import LinearDS, Obstacle
from rwoa.control import (
    Command,
    ControllerParams,
    DistanceNeeds,
    WholeBodyController,
    make_controller,
)
from rwoa.control.avoidance import TaskOnly
from rwoa.control.limits import bounded
from rwoa.methods import register_method
from rwoa.robot import KinematicState, RobotModel, load_robot


class Brake:
    """Slow the task solution down near obstacles: ``dq = clip((d - stop)/(free - stop),
    0, 1) J^# x_dot`` with d the smallest link-obstacle distance [m]."""

    def __init__(self, stop: float = 0.02, free: float = 0.15):
        self.stop, self.free = stop, free
        self.task = TaskOnly()  # the damped task solution with the joint limits

    def distances(self, params: ControllerParams) -> DistanceNeeds:
        """Every pair within ``free`` [m]."""
        return DistanceNeeds(self.free, pairs=True)

    def command(
        self,
        robot: RobotModel,
        params: ControllerParams,
        state: KinematicState,
        q: np.ndarray,
        dt: float,
        obstacles: Sequence[Obstacle],
        rows: np.ndarray,
        x_dot: np.ndarray,
    ) -> Command:
        """The task solution, scaled by the distance of the closest pair."""
        plain = self.task.command(robot, params, state, q, dt, obstacles, rows, x_dot)
        closest = min(state.pairs or (), key=lambda pair: pair.distance, default=None)
        if closest is None:
            return plain
        factor = float(np.clip((closest.distance - self.stop) / (self.free - self.stop), 0, 1))
        limited = bounded(robot, params, q, factor * plain.joint_velocity, dt)
        return Command(
            limited.joint_velocity, limited.saturated, factor * limited.scale, closest,
            0.0, 0.0, 0.0, plain.damping,
        )  # fmt: skip


def main(argv: list[str] | None = None) -> float:
    """Run the loop; returns the smallest link-obstacle clearance [m] seen."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--headless", action="store_true", help="print only (no plots)")
    parser.add_argument("--steps", type=int, default=60, help="control steps at 100 Hz")
    args = parser.parse_args(argv)

    robot = load_robot("panda")
    q = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785])
    target = robot.ee_position(q) + np.array([0.0, 0.25, 0.0])
    ds = LinearDS(target, 1.5)
    # compose a controller directly ...
    controller = WholeBodyController(robot, ds, Brake(), modulate=True, safety=True, name="brake")
    # ... or register the strategy under a method name (rwoa.methods) and build it by name
    register_method("brake", Brake, modulate=True, safety=True, summary="slow down near obstacles")
    controller = make_controller("brake", robot, ds)

    elbow = robot.frame_pose(q, "panda_link4").position
    start, velocity = elbow + np.array([0.0, 0.0, 0.35]), np.array([0.0, 0.0, -0.3])
    dt, closest = 0.01, np.inf
    for k in range(args.steps):  # the obstacle's snapshot at t = k dt
        now = Obstacle(center=start + velocity * k * dt, axes=[0.06] * 3, linear_velocity=velocity)
        dq = controller.step(q, k * dt, [now], dt)
        q = q + dq * dt
        clearance = robot.clearance(q, [now]).minimum
        closest = min(closest, clearance)
        if k % 10 == 0:
            factor, speed = controller.last.velocity_scale, np.linalg.norm(dq)
            print(
                f"t={k * dt:4.2f} s  clearance {clearance:6.3f} m  "
                f"speed factor {factor:4.2f}  |dq| {speed:5.2f} rad/s"
            )
    error = np.linalg.norm(robot.ee_position(q) - target)
    print(f"smallest clearance {closest:.3f} m, EE {error:.3f} m from the target")
    return closest


if __name__ == "__main__":
    main()
