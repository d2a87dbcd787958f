"""Controllers: the paper's whole-body controller and its baselines (Section V-VI)."""

from rwoa.control.controller import METHODS, StepInfo, WholeBodyController, make_controller
from rwoa.control.params import ControllerParams

__all__ = ["METHODS", "ControllerParams", "StepInfo", "WholeBodyController", "make_controller"]
