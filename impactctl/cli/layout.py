"""``impactctl layout [--robot CELL] > impactctl.json``: a Foxglove layout for the logs of a cell."""

from __future__ import annotations

import json
import sys

import typer


def layout(robot: str = typer.Option("dual_panda", "--robot",
                                     help="Built-in cell name or a cell description path (its arms get plots).")
           ) -> None:
    """Print a Foxglove layout (3D panel, joint velocities [rad/s] against their limits, events) on stdout."""
    from impactctl.recording.layout import foxglove_layout
    from impactctl.robot import load_robot

    sys.stdout.write(json.dumps(foxglove_layout(load_robot(robot)), indent=2) + "\n")
