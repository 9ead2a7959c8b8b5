"""Steering functions (DIMIT acceleration-limited, Ruckig jerk-limited) and trajectory types."""

from impactctl.steering.trajectory import Segment, Trajectory

__all__ = ["Segment", "Trajectory"]
