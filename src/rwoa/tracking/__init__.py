"""Real obstacle data: timestamped observations -> tracks (filter, latency compensation,
uncertainty margin, watchdog) -> :class:`rwoa.Obstacle` snapshots; and obstacles from
point sets (minimum-volume enclosing ellipsoids). See ``docs/tracking.md``."""

from rwoa.tracking.tracker import (
    Observation,
    Track,
    TrackedController,
    Tracker,
    TrackerParams,
    TrackEstimate,
    WatchdogState,
)

__all__ = [
    "Observation",
    "Track",
    "TrackEstimate",
    "TrackedController",
    "Tracker",
    "TrackerParams",
    "WatchdogState",
]
