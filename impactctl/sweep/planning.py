"""The sweep's one planning run (the nominal plan every sample executes)."""

from __future__ import annotations

import time
from pathlib import Path

from impactctl.plan_types import SequencePlan
from impactctl.robot import load_robot
from impactctl.sequencer import Sequencer
from impactctl.taskfile import TaskFile, load_taskfile

__all__ = ["plan_task"]


def plan_task(path: Path, seed: int | None) -> tuple[TaskFile, SequencePlan, int, float]:
    """(task, plan, seed, planning time [s]) of the task file ``path``, planned with ``seed`` (default: the
    file's ``planner.seed``)."""
    task = load_taskfile(path)
    cell = load_robot(task.cell_path_or_name(), base_dir=task.base_dir)
    seed = task.planner.seed if seed is None else seed
    t0 = time.perf_counter()
    plan = Sequencer(task, cell, seed, None).plan()
    return task, plan, seed, time.perf_counter() - t0
