"""``impactctl run FILE [--report report.json] [--log run.mcap] [--seed N] [--gui]``.

Plans every step (non-stop), runs the whole sequence in one PyBullet simulation with the 1 kHz QP tracker,
measures the outcomes, prints the per-step table, and writes the report and the MCAP log — each under a
temporary name, renamed when complete. Exit 1 when a step misses its tolerance.
"""

from __future__ import annotations

import contextlib
import json
import time
from pathlib import Path

import typer

from impactctl.cli.common import console, print_json, table_console


def run(file: Path = typer.Argument(..., help="Task file (YAML)."),
        report: Path | None = typer.Option(None, "--report", help="Write the run report (JSON)."),
        log: Path | None = typer.Option(None, "--log", help="Write an MCAP log (open it in Foxglove)."),
        seed: int | None = typer.Option(None, "--seed", min=0, help="Random seed (default: planner.seed)."),
        gui: bool = typer.Option(False, "--gui", help="Show the PyBullet GUI (needs a display)."),
        as_json: bool = typer.Option(False, "--json", help="Print the run report as one JSON object.")) -> None:
    """Plan, simulate headless (PyBullet DIRECT), measure and log the whole task."""
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from impactctl.atomic import atomic_write_text
    from impactctl.cli.plan import load_and_plan
    from impactctl.judge import SimulatedRun, measurements
    from impactctl.report import render_table, run_report
    from impactctl.sim.runner import run_sequence

    wall0 = time.perf_counter()
    task, cell, plan, seed, planning_time = load_and_plan(file, seed)
    with contextlib.ExitStack() as stack:
        recorder = None
        if log is not None:
            from impactctl.recording.mcap_ import McapRecorder

            recorder = stack.enter_context(McapRecorder(log, cell, task, plan, seed=seed))
        with Progress(TextColumn("simulating"), BarColumn(), TextColumn("{task.completed:.2f}/{task.total:.2f} s"),
                      TimeElapsedColumn(), console=console, transient=True,
                      disable=not console.is_terminal) as bar:
            job = bar.add_task("", total=plan.duration_s)
            result = run_sequence(task, cell, plan, gui=gui or task.sim.gui,
                                  progress=lambda t: bar.update(job, completed=t), recorder=recorder)
    judged = SimulatedRun(measurements(task, plan, result), result.simulated_time_s)
    rep = run_report(task, plan, judged, seed, planning_time_s=planning_time,
                     wall_time_s=time.perf_counter() - wall0)
    if report is not None:
        atomic_write_text(report, json.dumps(rep.model_dump(mode="json"), indent=2, allow_nan=False))
    if as_json:
        print_json(rep)
    else:
        render_table(rep, table_console)
    if not rep.success:
        raise typer.Exit(1)
