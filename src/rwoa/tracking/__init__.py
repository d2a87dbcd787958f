"""Real obstacle data: timestamped observations -> tracks (filter, latency compensation,
uncertainty margin, watchdog) -> obstacle snapshots (packed rows, or :class:`rwoa.Obstacle`
s); and obstacles from point sets (minimum-volume enclosing ellipsoids). See
``docs/tracking.md``."""

from rwoa.tracking.observation import Observation
from rwoa.tracking.snapshot import PackedSnapshot, TrackedObstacle
from rwoa.tracking.tracker import (
    Track,
    TrackedController,
    Tracker,
    TrackerParams,
    TrackEstimate,
    WatchdogState,
)

__all__ = [
    "Observation",
    "PackedSnapshot",
    "Track",
    "TrackEstimate",
    "TrackedController",
    "TrackedObstacle",
    "Tracker",
    "TrackerParams",
    "WatchdogState",
]
