"""One Monte Carlo sample: the nominal plan executed in a perturbed world, judged as ``impactctl run`` would.

A :class:`SweepJob` is what every worker needs (the task, the plan, the perturbation, the sweep seed); it is
pickled once per worker. The cell (Pinocchio models) is loaded in the worker from the task's cell name.
Sample ``i`` draws from ``np.random.SeedSequence(seed, spawn_key=(i,))`` — the ``i``-th child of the sweep
seed — so a sample's result does not depend on which worker runs it, or on how many there are.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from impactctl.errors import ImpactError
from impactctl.plan_types import SequencePlan
from impactctl.robot import Cell, load_robot
from impactctl.sweep.perturbation import Perturbation, draw_sample, perturbed_plan, perturbed_task
from impactctl.taskfile import TaskFile

__all__ = ["SampleResult", "StepSample", "SweepJob", "Worker", "sample_generator"]


@dataclass(frozen=True)
class SweepJob:
    """The work shared by every sample: the nominal task and plan, what to perturb, the sweep seed."""

    task: TaskFile
    plan: SequencePlan
    perturbation: Perturbation
    seed: int


@dataclass(frozen=True)
class StepSample:
    """One step of one sample.

    Attributes:
        index: Step index in the task.
        ok: The step's judged status was ``ok``.
        landing_position: Measured landing CoM position [m], when the step measures one and it landed.
        flags: The step's measured boolean outcome fields (e.g. ``tilted``, ``held``).
    """

    index: int
    ok: bool
    landing_position: tuple[float, float, float] | None
    flags: dict[str, bool]


@dataclass(frozen=True)
class SampleResult:
    """What one sample measured; ``error`` when its simulation stopped (every step then counts as failed)."""

    index: int
    steps: tuple[StepSample, ...]
    error: str | None = None


def sample_generator(seed: int, index: int) -> np.random.Generator:
    """The generator of sample ``index`` of a sweep seeded with ``seed`` (the ``index``-th spawned child)."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(index,)))


def _landing(outcome: dict[str, Any]) -> tuple[float, float, float] | None:
    value = outcome.get("landing_position")
    if value is None:
        return None
    point = tuple(float(v) for v in value)
    if len(point) != 3 or not all(math.isfinite(v) for v in point):
        return None
    return (point[0], point[1], point[2])


class Worker:
    """Executes samples of one job; loads the cell once."""

    def __init__(self, job: SweepJob) -> None:
        self.job = job
        self.cell: Cell = load_robot(job.task.cell_path_or_name(), base_dir=job.task.base_dir)

    def run(self, index: int) -> SampleResult:
        """Simulate sample ``index`` (deterministic: the same index gives the same result)."""
        from impactctl.judge import measurements
        from impactctl.sim.runner import run_sequence

        job = self.job
        draw = draw_sample(index, sample_generator(job.seed, index), job.perturbation, job.task, job.plan)
        plan = perturbed_plan(job.plan, draw)
        try:
            result = run_sequence(job.task, self.cell, plan, world_task=perturbed_task(job.task, draw))
        except ImpactError as err:  # a diverged or untrackable sample is a failed sample, not a failed sweep
            steps = tuple(StepSample(s.index, False, None, {}) for s in job.plan.steps)
            return SampleResult(index, steps, error=f"{type(err).__name__}: {err.message}")
        judged = {m.index: m for m in measurements(job.task, plan, result)}
        rows: list[StepSample] = []
        for record in job.plan.steps:
            m = judged.get(record.index)
            if m is None:
                rows.append(StepSample(record.index, False, None, {}))
                continue
            flags = {k: bool(v) for k, v in m.outcome.items() if isinstance(v, (bool, np.bool_))}
            rows.append(StepSample(record.index, m.status == "ok", _landing(m.outcome), flags))
        return SampleResult(index, tuple(rows))
