"""The one registry of method names: the CLI, the benchmarks and the docs read it, and
``rwoa.control.make_controller`` builds a controller from it.

A method is a controller configuration: an avoidance strategy (``rwoa.control.strategy``)
plus whether the EE's DS is modulated (Eq 3) and whether the safety velocity (Eq 25) is
on. Built-in strategies are named by import path (``"module:attribute"``) so that this
module stays import-light (no numba, no Pinocchio): ``rwoa --help`` reads it. A user's
method gives the strategy factory itself (:func:`register_method`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from rwoa.errors import InvalidInput


@dataclass(frozen=True)
class Method:
    """How a method name is built."""

    name: str
    """The name used by the CLI, the benchmarks and ``make_controller``."""
    strategy: str | Callable[[], Any]
    """A zero-argument factory of the avoidance strategy, or its import path
    ``"package.module:attribute"`` (the built-ins)."""
    modulate: bool
    """Whether the EE's DS is modulated around the obstacles (Eq 3)."""
    safety: bool
    """Whether the safety velocity of Eq 25-27 pushes the EE out of the margin."""
    summary: str
    """One line for ``--help`` and the docs."""
    measured_reference: bool = False
    """Whether the task velocity is computed at the measured EE position each step
    instead of at the integrated reference ``xi_d`` of Eq 2 (for strategies that may
    leave the DS path: the DS then resumes from where the EE is)."""
    catch_up: float = 1.0
    """Most pace factor of the DS after a detour (``WholeBodyController.catch_up``; 1: off)."""


_AVOIDANCE = "rwoa.control.avoidance"
_BUILT_IN = (
    Method("none", f"{_AVOIDANCE}.nullspace:TaskOnly", False, False,
           "tracking of the unmodulated DS, no avoidance (paper, Section VI)"),
    Method("ds", f"{_AVOIDANCE}.nullspace:TaskOnly", True, False,
           "modulated DS at the EE only (the paper's [25])"),
    Method("rwoa", f"{_AVOIDANCE}.nullspace:NullSpaceAvoidance", True, True,
           "the paper's method: modulated DS, safety velocity, null-space body avoidance"),
    Method("apf", f"{_AVOIDANCE}.potential_field:PotentialField", False, False,
           "peer: Khatib's potential field at every near pair"),
    Method("neo", f"{_AVOIDANCE}.velocity_damper:VelocityDamper", False, False,
           "peer: NEO's velocity-damper QP (qpsolvers)"),
    Method("predictive", f"{_AVOIDANCE}.predictive:Predictive", False, False,
           "a QP over joint velocities: the DS as its objective, predicted distances of "
           "every near pair, self and floor as rows; joint position, velocity and "
           "acceleration limits", measured_reference=True, catch_up=3.0),
)  # fmt: skip

PAPER_METHODS = ("none", "ds", "rwoa")
"""The paper's three methods (Section VI)."""
PEER_METHODS = ("apf", "neo")
"""Peer methods from the literature."""
NEW_METHODS = ("predictive",)
"""Methods of this project beyond the paper (``docs/predictive.md``)."""

_REGISTRY: dict[str, Method] = {method.name: method for method in _BUILT_IN}


def method_names() -> tuple[str, ...]:
    """Every registered method name, in registry order (the built-ins first:
    ``none, ds, rwoa, apf, neo, predictive``)."""
    return tuple(_REGISTRY)


def method(name: str) -> Method:
    """The registered method ``name``; InvalidInput naming the known ones otherwise."""
    entry = _REGISTRY.get(name) if isinstance(name, str) else None  # a list: unhashable
    if entry is None:
        raise InvalidInput("name", name, f"a method name, one of {list(_REGISTRY)}")
    return entry


def register_method(
    name: str,
    strategy: Callable[[], Any],
    *,
    modulate: bool,
    safety: bool,
    summary: str = "",
    measured_reference: bool = False,
    catch_up: float = 1.0,
) -> Method:
    """Register a user's method: ``make_controller(name, ...)`` then builds a controller
    with ``strategy()`` (an ``rwoa.control.AvoidanceStrategy``); ``measured_reference``
    and ``catch_up``: see :attr:`Method.measured_reference`, :attr:`Method.catch_up`. A
    built-in name cannot be replaced; registering a user's name again replaces it."""
    if not isinstance(name, str) or not name.isidentifier():
        raise InvalidInput("name", name, "a method name (letters, digits, underscores)")
    if name in {m.name for m in _BUILT_IN}:
        raise InvalidInput(
            "name", name, f"a name other than the built-in {method_names()[: len(_BUILT_IN)]}"
        )
    if not callable(strategy):
        raise InvalidInput("strategy", strategy, "a zero-argument factory of a strategy")
    entry = Method(
        name, strategy, bool(modulate), bool(safety), summary, bool(measured_reference),
        checked_catch_up(catch_up),
    )  # fmt: skip
    _REGISTRY[name] = entry
    return entry


def checked_catch_up(value: Any) -> float:
    """``value`` as a catch-up factor (:attr:`Method.catch_up`): a number in [1, 10]."""
    if not (isinstance(value, int | float) and math.isfinite(value) and 1 <= value <= 10):
        raise InvalidInput("catch_up", value, "a number in [1, 10]")
    return float(value)


def unregister_method(name: str) -> None:
    """Remove a user's method registered with :func:`register_method`."""
    if not isinstance(name, str) or name not in _REGISTRY or name in {m.name for m in _BUILT_IN}:
        raise InvalidInput(
            "name", name, f"a user's method, one of {method_names()[len(_BUILT_IN) :]}"
        )
    del _REGISTRY[name]
