"""The one registry of method names: the CLI, the benchmarks and the docs read it.

Import-light on purpose (no numba, no Pinocchio): ``rwoa --help`` reads it.
"""

from __future__ import annotations

PAPER_METHODS = ("none", "ds", "rwoa")
"""The paper's three methods (Section VI)."""
PEER_METHODS = ("apf", "neo")
"""Peer methods from the literature."""


def method_names() -> tuple[str, ...]:
    """Every registered method name, in registry order."""
    return PAPER_METHODS + PEER_METHODS
