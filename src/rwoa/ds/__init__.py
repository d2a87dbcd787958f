"""Dynamical systems ``x_dot = f(x)`` (paper Eq 1-2): linear, user callables, learned ones.

Learned DS: :func:`fit_ds` (every learner), :func:`load_ds` (any model file); SEDS and the
diffeomorphic learner are in their own modules (``docs/ds-learning.md``).
"""

from rwoa.ds.base import CallableDS, DynamicalSystem, LinearDS
from rwoa.ds.demos import Demonstrations, estimate_velocities, load_demonstrations, load_lasa
from rwoa.ds.diffeo import DiffeomorphicDS
from rwoa.ds.diffeo_fit import fit_diffeomorphic
from rwoa.ds.learn import DEFAULT_METHOD, METHODS, fit_ds, load_ds
from rwoa.ds.seds import SEDS, load_seds
from rwoa.ds.seds_fit import fit_seds

__all__ = [
    "DEFAULT_METHOD",
    "METHODS",
    "SEDS",
    "CallableDS",
    "Demonstrations",
    "DiffeomorphicDS",
    "DynamicalSystem",
    "LinearDS",
    "estimate_velocities",
    "fit_diffeomorphic",
    "fit_ds",
    "fit_seds",
    "load_demonstrations",
    "load_ds",
    "load_lasa",
    "load_seds",
]
