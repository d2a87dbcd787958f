"""Controllers: the paper's whole-body controller (Section V-VI), composed with an
avoidance strategy (:mod:`rwoa.control.strategy`, :mod:`rwoa.control.avoidance`); the
method names are in :mod:`rwoa.methods`."""

from rwoa.control.controller import StepInfo, WholeBodyController, make_controller
from rwoa.control.params import ControllerParams
from rwoa.control.strategy import AvoidanceStrategy, Command, DistanceNeeds

__all__ = [
    "AvoidanceStrategy",
    "Command",
    "ControllerParams",
    "DistanceNeeds",
    "StepInfo",
    "WholeBodyController",
    "make_controller",
]
