"""Dynamical systems ``x_dot = f(x)`` (paper Eq 1-2): linear, user callables, SEDS."""

from rwoa.ds.base import CallableDS, DynamicalSystem, LinearDS
from rwoa.ds.demos import Demonstrations, estimate_velocities, load_demonstrations, load_lasa
from rwoa.ds.seds import SEDS, load_seds
from rwoa.ds.seds_fit import fit_seds

__all__ = [
    "SEDS",
    "CallableDS",
    "Demonstrations",
    "DynamicalSystem",
    "LinearDS",
    "estimate_velocities",
    "fit_seds",
    "load_demonstrations",
    "load_lasa",
    "load_seds",
]
