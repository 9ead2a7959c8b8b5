"""``impactctl plan FILE [--out plan.json] [--json] [--seed N]``: via-points and trajectories, no simulation."""

from __future__ import annotations

import json
import re
import time
from pathlib import Path

import typer

from impactctl.cli.common import console, print_json, table_console
from impactctl.errors import ImpactError, InfeasibleSkill, TaskFileError, UnreachableTarget


def load_and_plan(file: Path, seed: int | None):
    """Validate ``file``, load its cell and plan every step with a progress display on stderr.

    Returns (task, cell, plan, seed, planning_time_s).
    """
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from impactctl.robot import load_robot
    from impactctl.sequencer import Sequencer
    from impactctl.taskfile import load_taskfile

    task = load_taskfile(file)
    cell = load_robot(task.cell_path_or_name(), base_dir=task.base_dir)
    seed = task.planner.seed if seed is None else seed
    t0 = time.perf_counter()
    with Progress(TextColumn("planning"), BarColumn(), TextColumn("{task.description}"), TimeElapsedColumn(),
                  console=console, transient=True, disable=not console.is_terminal) as bar:
        job = bar.add_task("", total=len(task.steps))

        def progress(i: int, n: int, label: str) -> None:
            bar.update(job, completed=i, description=f"step {min(i + 1, n)}/{n} {label}")

        try:
            plan = Sequencer(task, cell, seed, progress).plan()
        except (UnreachableTarget, InfeasibleSkill) as err:
            raise located(file, err) from err
    return task, cell, plan, seed, time.perf_counter() - t0


def located(file: Path, err: ImpactError) -> ImpactError:
    """A skill's bad-input error whose message starts with a YAML path (``steps[2].target: ...``) as a
    ``FILE:LINE:COL: steps[2].target: ...`` task-file error (exit code 2); others unchanged."""
    from impactctl.taskfile import locate

    m = re.match(r"^(steps\[\d+\](?:\.[A-Za-z_][\w]*|\[\d+\])*):? (.*)$", err.message, re.S)
    if m is None:
        return err
    return TaskFileError([locate(file, m.group(1), m.group(2))], hint=err.hint)


def plan(file: Path = typer.Argument(..., help="Task file (YAML)."),
         out: Path | None = typer.Option(None, "--out", help="Write the trajectories (segments + 1 kHz samples)."),
         as_json: bool = typer.Option(False, "--json", help="Print the plan report as one JSON object."),
         seed: int | None = typer.Option(None, "--seed", min=0, help="Random seed (default: planner.seed).")) -> None:
    """Compute every step's via-points and the non-stop joint trajectories (no simulation)."""
    from impactctl.atomic import atomic_write_text
    from impactctl.plan_types import plan_to_dict
    from impactctl.report import plan_report, render_table

    task, cell, seq, seed, planning_time = load_and_plan(file, seed)
    report = plan_report(task, seq, seed, planning_time)
    if out is not None:
        atomic_write_text(out, json.dumps(plan_to_dict(seq), allow_nan=False))
    if as_json:
        print_json(report)
    else:
        render_table(report, table_console)
