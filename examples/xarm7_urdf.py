"""Any robot from its URDF: load the UFactory xArm7 by path and run the controller on it.

``RobotModel.from_urdf`` needs the URDF, the folder that ``package://`` URIs resolve
against, the frame that carries the end-effector point and the controlled joints in
order (any others are locked). The xArm7's URDF ships with the installed
``example-robot-data``; its collision shapes are meshes, measured as their convex hulls.
Pass ``--urdf``, ``--package-dir``, ``--ee-frame`` and ``--joints`` for your own robot.

    python examples/xarm7_urdf.py --headless
"""

from __future__ import annotations

import argparse

import numpy as np

from rwoa import LinearDS, Obstacle
from rwoa.control import make_controller
from rwoa.robot import RobotModel, robot_data_dir


def main(argv: list[str] | None = None) -> int:
    robots = robot_data_dir()  # .../example-robot-data/robots
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--headless", action="store_true", help="no windows (always true)")
    parser.add_argument("--urdf", default=str(robots / "xarm_description/urdf/xarm7.urdf"))
    parser.add_argument(
        "--package-dir",
        default=str(robots.parent.parent),  # package://example-robot-data/robots/... resolves
        help="folder that package:// mesh URIs resolve against",
    )
    parser.add_argument("--ee-frame", default="link_eef")
    parser.add_argument("--joints", default=",".join(f"joint{i}" for i in range(1, 8)))
    parser.add_argument("--steps", type=int, default=100, help="control steps at 100 Hz")
    args = parser.parse_args(argv)

    robot = RobotModel.from_urdf(
        args.urdf, args.package_dir, ee_frame=args.ee_frame, joints=args.joints.split(",")
    )
    print(robot)
    print(f"EE portion: {', '.join(robot.ee_links)}; body portion: {', '.join(robot.body_links)}")

    q = np.clip(np.array([0.0, -0.3, 0.0, 0.8, 0.0, 1.1, 0.0]), robot.q_lower, robot.q_upper)
    start = robot.ee_pose(q).position
    target = start + [0.0, 0.2, -0.05]  # [m] 20 cm to the left, 5 cm down
    # A static 10 cm ball just beside the straight path from the start to the target.
    ball = Obstacle(center=start + [0.12, 0.1, 0.0], axes=[0.05, 0.05, 0.05])
    controller = make_controller("rwoa", robot, LinearDS(attractor=target, gain=2.0))

    dt = 0.01  # [s]
    controller.reset()
    min_clearance = np.inf
    for k in range(args.steps):
        q = q + controller.step(q, k * dt, [ball], dt) * dt
        min_clearance = min(min_clearance, robot.clearance(q, [ball]).minimum)

    moved = np.linalg.norm(robot.ee_pose(q).position - start)
    error = np.linalg.norm(robot.ee_pose(q).position - target)
    print(f"{robot.dof} joints, {args.steps} steps: EE moved {moved:.3f} m, {error:.3f} m to go")
    print(f"minimum clearance {min_clearance:.4f} m")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
