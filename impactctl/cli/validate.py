"""``impactctl validate FILE [--json]``: schema and physics checks of a task file, no planning."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer

from impactctl.cli.common import out, print_json
from impactctl.errors import TaskFileError
from impactctl.taskfile import StepModel, TaskCheck


def step_summary(check: TaskCheck) -> list[dict[str, Any]]:
    """``[{"index", "skill", "robots", "object"}]`` of the steps that passed schema validation."""
    return [{"index": cs.index, "skill": cs.step.skill, "robots": list(cs.step.robots_used()),
             "object": (cs.step.objects_used() or (None,))[0]} for cs in check.steps]


def check_json(check: TaskCheck) -> dict[str, Any]:
    """The ``--json`` document of ``validate``."""
    return {"file": check.file, "valid": check.valid,
            "errors": [{"file": e.file, "line": e.line, "column": e.column, "path": e.path, "message": e.message}
                       for e in check.errors],
            "cell": check.cell, "steps": step_summary(check)}


def _detail(step: StepModel) -> str:
    """A few salient parameters of a step for the one-line summary."""
    keys = ("tilt", "impact_velocity", "target", "landing_velocity", "q", "pose", "qd")
    parts = []
    for key in keys:
        value = getattr(step, key, None)
        if value is None:
            continue
        if hasattr(value, "position"):
            value = list(value.position)
        if isinstance(value, (list, tuple)):
            value = "[" + ", ".join(f"{v:g}" for v in value) + "]"
        parts.append(f"{key}={value}")
    return " ".join(parts)


def validate(file: Path = typer.Argument(..., help="Task file (YAML)."),
             as_json: bool = typer.Option(False, "--json", help="Print one JSON object on stdout.")) -> None:
    """Check a task file (schema, names, limits, skill physics) without planning."""
    from impactctl.taskfile import check_taskfile

    check = check_taskfile(file)
    if as_json:
        print_json(check_json(check))
    if not check.valid:
        raise TaskFileError(check.errors, hint="the task file format is described in docs/taskfile.md")
    if as_json:
        return
    task = check.task
    assert task is not None  # check.valid implies a parsed task file
    arms = ", ".join(task.cell_description().arms)
    out(f"{check.file}: valid — cell {task.cell} (arms: {arms}), {len(task.objects)} object(s), "
        f"{len(task.fixtures)} fixture(s), {len(task.steps)} step(s)")
    for cs in check.steps:
        step = cs.step
        who = ",".join(step.robots_used())
        obj = (step.objects_used() or ("-",))[0]
        label = f" ({step.label})" if step.label else ""
        out(f"  [{cs.index}] {step.skill:<5} {who:<11} {obj:<10} {_detail(step)}{label}".rstrip())
