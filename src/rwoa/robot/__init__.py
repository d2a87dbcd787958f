"""Robot models (Pinocchio), named robots and exact link–obstacle distances (coal).

Pinocchio and coal are imported in this package only; everything it returns is numpy.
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
