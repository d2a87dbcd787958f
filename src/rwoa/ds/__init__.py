"""Dynamical systems ``x_dot = f(x)`` (paper Eq 1-2)."""

from rwoa.ds.base import CallableDS, DynamicalSystem, LinearDS

__all__ = ["CallableDS", "DynamicalSystem", "LinearDS"]
