"""Controllers: the paper's whole-body controller and its baselines (Section V-VI)."""

from rwoa.control.controller import (
    ALL_METHODS,
    METHODS,
    StepInfo,
    WholeBodyController,
    make_controller,
)
from rwoa.control.params import ControllerParams

__all__ = [
    "ALL_METHODS",
    "METHODS",
    "ControllerParams",
    "StepInfo",
    "WholeBodyController",
    "make_controller",
]
