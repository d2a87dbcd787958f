"""Robot models (Pinocchio), named robots and exact link-obstacle distances (coal).

Pinocchio and coal are imported in this package only; everything it returns is numpy.

* :class:`RobotModel` (``from_urdf``): kinematics, Jacobians, limits, the EE / body
  portions, and ``evaluate(q, obstacles, influence_distance)``, the one call per control
  step that returns a :class:`KinematicState`.
* :func:`load_robot` / :func:`list_robots`: the robots shipped by example-robot-data.
* Results: :class:`Pose`, :class:`CriticalPoint`, :class:`PairDistance`,
  :class:`Clearance`.
"""

from rwoa.robot.distance import PairDistance
from rwoa.robot.model import Clearance, CriticalPoint, KinematicState, Pose, RobotModel
from rwoa.robot.robots import RobotInfo, list_robots, load_robot, robot_data_dir

__all__ = [
    "Clearance",
    "CriticalPoint",
    "KinematicState",
    "PairDistance",
    "Pose",
    "RobotInfo",
    "RobotModel",
    "list_robots",
    "load_robot",
    "robot_data_dir",
]
