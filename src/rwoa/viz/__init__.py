"""Plots of episodes (matplotlib, headless)."""

from rwoa.viz.plots import (
    plot_clearance,
    plot_comparison,
    plot_ee_position,
    plot_episode,
    plot_joint_velocities,
)

__all__ = [
    "plot_clearance",
    "plot_comparison",
    "plot_ee_position",
    "plot_episode",
    "plot_joint_velocities",
]
