"""Robot models (Pinocchio), named robots and exact link-obstacle distances (coal).

Pinocchio and coal are imported in this package only; everything it returns is numpy.

* :class:`RobotModel` (``from_urdf``): kinematics, Jacobians, limits, the EE / body
  portions, and ``evaluate(q, obstacles, influence_distance)``, the one call per control
  step that returns a :class:`KinematicState`.
* :func:`load_robot` / :func:`list_robots`: the robots shipped by example-robot-data.
* Results (:mod:`rwoa.robot.results`): :class:`Pose`, :class:`CriticalPoint`,
  :class:`PairDistance`, :class:`PortionClearance`.

Modules: ``model`` (the class), ``portions`` (EE / body split from the URDF tree),
``shapes`` (the coal shapes of robot and obstacles), ``distance`` (brute-force exact
distances, the reference), ``_evaluator`` + ``_compiled`` (the compiled evaluation, on
``_kinematics`` and ``_gjk``; array layouts in ``_kernel_layout``), ``robots``, ``ik``.
"""

from rwoa.robot.model import RobotModel
from rwoa.robot.results import CriticalPoint, KinematicState, PairDistance, PortionClearance, Pose
from rwoa.robot.robots import RobotInfo, list_robots, load_robot, robot_data_dir

__all__ = [
    "CriticalPoint",
    "KinematicState",
    "PairDistance",
    "PortionClearance",
    "Pose",
    "RobotInfo",
    "RobotModel",
    "list_robots",
    "load_robot",
    "robot_data_dir",
]
