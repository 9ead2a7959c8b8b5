"""``impactctl run FILE [--report report.json] [--log run.mcap] [--json] [--seed N] [--gui] [--quiet]``.

The work is :func:`impactctl.pipeline.run_file`: plan every step (non-stop), run the whole sequence in one
PyBullet simulation with the 1 kHz QP tracker, measure and judge the outcomes. This command checks the
output paths before any work, shows progress, prints warnings and the per-step table (or the JSON report),
and writes the report — under a temporary name, renamed when complete (the MCAP log likewise). Exit 1
when planning failed (the report says where, with ``success: false``) or a step missed its tolerance.
"""

from __future__ import annotations

import json
from pathlib import Path

import typer

from impactctl.cli.common import QUIET, ProgressDisplay, fail, print_json, table_console, warn
from impactctl.cli.paths import check_writable


def run(file: Path = typer.Argument(..., help="Task file (YAML)."),
        report: Path | None = typer.Option(None, "--report", help="Write the run report (JSON)."),
        log: Path | None = typer.Option(None, "--log", help="Write an MCAP log (open it in Foxglove)."),
        seed: int | None = typer.Option(None, "--seed", min=0, help="Random seed (default: planner.seed)."),
        gui: bool = typer.Option(False, "--gui", help="Show the PyBullet GUI (needs a display)."),
        as_json: bool = typer.Option(False, "--json", help="Print the run report as one JSON object."),
        quiet: bool = QUIET) -> None:
    """Plan, simulate headless (PyBullet DIRECT), measure and log the whole task."""
    from impactctl.atomic import atomic_write_text
    from impactctl.pipeline import plan_file, run_planned
    from impactctl.report import render_table

    check_writable(report, "--report")
    check_writable(log, "--log")
    with ProgressDisplay(quiet) as progress:
        planned = plan_file(file, seed, progress)
        warn(planned.warnings, quiet)
        outcome = run_planned(planned, log, progress, gui=gui)
    rep = outcome.report
    if report is not None:
        atomic_write_text(report, json.dumps(rep.model_dump(mode="json"), indent=2, allow_nan=False))
    if as_json:
        print_json(rep)
    else:
        render_table(rep, table_console)
    if outcome.failure is not None:
        fail(1, outcome.failure.message, hint=outcome.failure.hint)
    if not rep.success:
        raise typer.Exit(1)
