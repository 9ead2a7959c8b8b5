"""MCAP logging of runs (Foxglove-readable channels); see ``docs/logging.md``."""

from impactctl.recording.mcap_ import McapRecorder

__all__ = ["McapRecorder"]
