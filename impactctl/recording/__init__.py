"""MCAP logging of runs (Foxglove-readable channels, the cell's URDF with embedded meshes); see ``docs/logging.md``."""

from impactctl.recording.layout import foxglove_layout
from impactctl.recording.mcap_ import McapRecorder, layout_path
from impactctl.recording.reading import LogReadError, RunLog, read_log
from impactctl.recording.urdf import RobotModel, build_robot_model

__all__ = ["LogReadError", "McapRecorder", "RobotModel", "RunLog", "build_robot_model", "foxglove_layout",
           "layout_path", "read_log"]
