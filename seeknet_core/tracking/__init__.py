"""Multi-person tracking through occlusion, its metrics and its evaluation (ROS-free)."""

from seeknet_core.tracking.tracker import (
    SortConfig,
    SortTracker,
    Tracker,
    TrackerConfig,
    TrackerOutput,
)

__all__ = ["SortConfig", "SortTracker", "Tracker", "TrackerConfig", "TrackerOutput"]
