"""Plots (matplotlib, headless): episodes, method comparisons, suite reports, DS streamlines.

All of rwoa's plotting lives here; the math modules never import matplotlib.
"""

from rwoa.viz.plots import (
    plot_clearance,
    plot_comparison,
    plot_ee_position,
    plot_episode,
    plot_joint_velocities,
)
from rwoa.viz.streamlines import plot_streamlines
from rwoa.viz.suite_plots import plot_suite

__all__ = [
    "plot_clearance",
    "plot_comparison",
    "plot_ee_position",
    "plot_episode",
    "plot_joint_velocities",
    "plot_streamlines",
    "plot_suite",
]
