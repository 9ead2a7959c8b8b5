"""``impactctl plan FILE [--out plan.json] [--json] [--seed N] [--quiet]``: via-points and trajectories, no
simulation.

The work is :func:`impactctl.pipeline.plan_file`; this command checks the output path, shows progress,
prints warnings and the report, and maps a planning failure to exit code 1 (after writing its report).
"""

from __future__ import annotations

import json
from pathlib import Path

import typer

from impactctl.cli.common import QUIET, ProgressDisplay, fail, print_json, table_console, warn
from impactctl.cli.paths import check_writable


def plan(file: Path = typer.Argument(..., help="Task file (YAML)."),
         out: Path | None = typer.Option(None, "--out", help="Write the trajectories (segments + 1 kHz samples); "
                                         "on a planning failure, the plan report (success: false)."),
         as_json: bool = typer.Option(False, "--json", help="Print the plan report as one JSON object."),
         seed: int | None = typer.Option(None, "--seed", min=0, help="Random seed (default: planner.seed)."),
         quiet: bool = QUIET) -> None:
    """Compute every step's via-points and the non-stop joint trajectories (no simulation)."""
    from impactctl.atomic import atomic_write_text
    from impactctl.pipeline import plan_file
    from impactctl.plan_types import plan_to_dict
    from impactctl.report import render_table

    check_writable(out, "--out")
    with ProgressDisplay(quiet) as progress:
        planned = plan_file(file, seed, progress)
    warn(planned.warnings, quiet)
    if out is not None:
        doc = planned.report.model_dump(mode="json") if planned.plan is None else plan_to_dict(planned.plan)
        atomic_write_text(out, json.dumps(doc, allow_nan=False))
    if as_json:
        print_json(planned.report)
    else:
        render_table(planned.report, table_console)
    if planned.failure is not None:
        fail(1, planned.failure.message, hint=planned.failure.hint)
