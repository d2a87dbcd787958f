"""A plain control loop: the Panda reaches past one moving obstacle, no simulator.

The whole API in a dozen lines: a robot, a dynamical system for the end effector, an
obstacle with a motion model, and ``controller.step(q, t, obstacles, dt)`` at 100 Hz. The
loop integrates the commanded joint velocity itself (``q += dq * dt``, a perfect
velocity-controlled robot) and measures the true clearance at every step.

    python examples/panda_moving_obstacle.py --headless
    python examples/panda_moving_obstacle.py --method ds   # EE avoidance only
"""

from __future__ import annotations

import argparse

import numpy as np

from rwoa import ConstantVelocity, LinearDS, MovingObstacle, Obstacle
from rwoa.control import ControllerParams, make_controller
from rwoa.robot import load_robot

Q0 = np.array([0.0, -0.47, 0.0, -2.5, 0.0, 2.03, 0.785])  # hand down, EE at (0.40, 0, 0.35)
TARGET = np.array([0.399, 0.6, 0.295])  # [m] 0.6 m to the left, 5 cm down


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--headless", action="store_true", help="no windows (always true)")
    parser.add_argument("--method", default="rwoa", help="none, ds, rwoa, apf or neo")
    parser.add_argument("--duration", type=float, default=3.0, help="[s]")
    args = parser.parse_args(argv)

    robot = load_robot("panda")
    ds = LinearDS(attractor=TARGET, gain=1.5)  # xi_dot = -1.5 (xi - xi*) [m/s]
    params = ControllerParams(influence_distance=0.35, max_ee_speed=0.35)
    controller = make_controller(args.method, robot, ds, params)
    # A 16 x 16 x 19 cm ellipsoid crossing the EE's straight path at 1 m/s along -x;
    # margin is the modulation's safety factor eta (Eq 8), the true shape is unchanged.
    obstacle = MovingObstacle(
        Obstacle(center=np.zeros(3), axes=[0.08, 0.08, 0.096], margin=3.6),
        ConstantVelocity(start=[1.2, 0.28, 0.303], velocity=[-1.0, 0.0, 0.0]),
    )

    dt = 0.01  # [s], 100 Hz
    q = Q0.copy()
    controller.reset()
    min_clearance = np.inf
    for k in range(int(round(args.duration / dt))):
        t = k * dt
        obstacles = [obstacle.at(t)]  # the obstacle's pose and velocity at t
        dq = controller.step(q, t, obstacles, dt)  # (7,) [rad/s]
        q = q + dq * dt
        clearance = robot.clearance(q, [obstacle.at(t + dt)])  # signed [m], < 0: collision
        min_clearance = min(min_clearance, clearance.minimum)

    error = np.linalg.norm(robot.ee_pose(q).position - TARGET)
    print(f"method {args.method}: minimum clearance {min_clearance:.4f} m")
    print(f"final EE distance to the target {error:.4f} m")
    print("collision" if min_clearance < 0 else "no collision")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
