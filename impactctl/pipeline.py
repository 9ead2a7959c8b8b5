"""The library pipeline: task file → skills → sequencer → planner → simulation → judge → report.

The stable Python API of impactctl (``impactctl plan`` and ``impactctl run`` are thin shells around it)::

    from impactctl.pipeline import plan_file, run_file

    planned = plan_file("tasks/toss.yaml", seed=0)      # PlannedTask: task, cell, plan, report
    outcome = run_file("tasks/toss.yaml", seed=0, log="run.mcap")   # RunOutcome: + simulation, judged report
    print(outcome.report.success, outcome.report.to_json())

Outcomes are values, bad input is an exception:

- A **planning failure** (a planner query TIMEOUT or GOAL_INVALID, a carry that leaves the limits, ...) is
  an expected outcome: the result has ``plan = None``, a :class:`PlanFailure` naming the step, the
  planner's status and the reason, and a report with ``success: false`` (the steps planned before the
  failed one as they were, then the failed step).
- **Bad input** raises :class:`~impactctl.errors.TaskFileError` (exit code 2 in the CLI), located at
  ``FILE:LINE:COL`` — also a skill's refusal found while planning (a target outside the tossing
  workspace): its ``yaml_path`` field (``steps[2].target``) is looked up in the task file.

Progress is reported through the small :class:`Progress` protocol (planning: step i of n with a label;
simulation: the fraction simulated); :data:`NO_PROGRESS` reports nothing.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

from impactctl.errors import PlanningError, StepError, TaskFileError
from impactctl.judge import SimulatedRun, measurements
from impactctl.plan_types import SequencePlan, StepRecord
from impactctl.report import PlanReport, PlanStepReport, RunReport, StepReport, plan_report, run_report
from impactctl.robot import Cell, load_robot
from impactctl.sequencer import Sequencer
from impactctl.taskfile import TaskFile, load_taskfile, locate

if TYPE_CHECKING:
    from impactctl.sim.outcomes import Recorder
    from impactctl.sim.runner import SimResult

__all__ = ["NO_PROGRESS", "PlanFailure", "PlannedTask", "Progress", "RunOutcome", "StepWarning", "plan_file",
           "plan_loaded", "run_file", "run_planned"]


class Progress(Protocol):
    """Where the pipeline reports how far it got (e.g. a progress bar; the CLI's is on stderr)."""

    def planning(self, step: int, n_steps: int, label: str) -> None:
        """Planning step ``step`` (0-based) of ``n_steps``, a ``label`` such as the skill name;
        called once more with ``step == n_steps`` when planning is done."""

    def simulating(self, fraction: float) -> None:
        """The fraction in [0, 1] of the plan's duration simulated so far."""


class _NoProgress:
    def planning(self, step: int, n_steps: int, label: str) -> None:
        pass

    def simulating(self, fraction: float) -> None:
        pass


#: A :class:`Progress` that reports nothing.
NO_PROGRESS: Progress = _NoProgress()


@dataclass(frozen=True)
class StepWarning:
    """Something a step could not do as asked but planned anyway (e.g. a landing velocity out of reach)."""

    step_index: int
    skill: str
    message: str

    def __str__(self) -> str:
        return f"steps[{self.step_index}] ({self.skill}): {self.message}"


@dataclass(frozen=True)
class PlanFailure:
    """Why planning stopped.

    Attributes:
        step_index: The step whose plan failed.
        skill: Its skill.
        robots: Its arms.
        status: The planner's status (``TIMEOUT``, ``GOAL_INVALID``, ``START_INVALID``, ``NO_GOAL``), or
            None when the failure was not a planner query (e.g. a carry leaving the joint limits).
        message: What failed.
        hint: How to fix it, or None.
        planned: The records of the steps planned before the failed one, as they were.
    """

    step_index: int
    skill: str
    robots: tuple[str, ...]
    status: str | None
    message: str
    hint: str | None
    planned: tuple[StepRecord, ...]

    @classmethod
    def of(cls, err: PlanningError, task: TaskFile) -> PlanFailure:
        """The failure the sequencer raised as ``err`` (whose ``step_index`` and ``planned`` it set)."""
        index = len(err.planned) if err.step_index is None else err.step_index
        step = task.steps[index] if index < len(task.steps) else None
        return cls(index, "" if step is None else step.skill, () if step is None else tuple(step.robots_used()),
                   err.status, err.message, err.hint, tuple(err.planned))

    @property
    def reason(self) -> str:
        """The message and the hint, as the report's ``message`` of the failed step."""
        return f"{self.message} (hint: {self.hint})" if self.hint else self.message


@dataclass(frozen=True)
class PlannedTask:
    """The result of planning a task file.

    Attributes:
        task: The validated task file.
        cell: The loaded cell it names.
        seed: The seed used (``--seed`` or ``planner.seed``).
        plan: The non-stop plan, or None when planning failed (see ``failure``).
        planning_time_s: Wall time of planning [s].
        report: The plan report (``impactctl plan --json``); ``success`` is False when planning failed.
        failure: Why planning failed, or None.
    """

    task: TaskFile
    cell: Cell
    seed: int
    plan: SequencePlan | None
    planning_time_s: float
    report: PlanReport
    failure: PlanFailure | None = None

    @property
    def success(self) -> bool:
        """Every step was planned."""
        return self.plan is not None and self.report.success

    @property
    def records(self) -> tuple[StepRecord, ...]:
        """The steps planned (all of them, or those before the failed one)."""
        if self.plan is not None:
            return tuple(self.plan.steps)
        return () if self.failure is None else self.failure.planned

    @property
    def warnings(self) -> tuple[StepWarning, ...]:
        """The planned steps' warnings, in step order."""
        return tuple(StepWarning(r.index, r.skill, str(w)) for r in self.records
                     for w in getattr(r, "warnings", ()))


@dataclass(frozen=True)
class RunOutcome:
    """The result of running a task file: the planned task, the simulation and the judged run report.

    Attributes:
        planned: What :func:`plan_file` returned (task, cell, seed, plan, planning time, plan report).
        result: The simulation's measurements, or None when planning failed.
        report: The run report (``impactctl run --report``); ``success`` is False when planning failed or
            a step missed its tolerance.
    """

    planned: PlannedTask
    result: SimResult | None
    report: RunReport

    @property
    def success(self) -> bool:
        """Every step was planned, executed and within its tolerances."""
        return self.report.success

    @property
    def task(self) -> TaskFile:
        return self.planned.task

    @property
    def cell(self) -> Cell:
        return self.planned.cell

    @property
    def plan(self) -> SequencePlan | None:
        return self.planned.plan

    @property
    def seed(self) -> int:
        return self.planned.seed

    @property
    def failure(self) -> PlanFailure | None:
        return self.planned.failure


# ---------------------------------------------------------------------------------------------- planning


def plan_file(path: str | Path, seed: int | None = None, progress: Progress | None = None) -> PlannedTask:
    """Validate the task file at ``path``, load its cell and plan every step (no simulation).

    Args:
        path: The task file (YAML).
        seed: Seed of the planner's random generator; default ``planner.seed`` of the task file.
        progress: Told which step is being planned.

    Raises:
        TaskFileError: The task file is invalid, or a skill refused a step (located at FILE:LINE:COL).
    """
    task = load_taskfile(path)
    cell = load_robot(task.cell_path_or_name(), base_dir=task.base_dir)
    return _plan(task, cell, seed, progress, path)


def plan_loaded(task: TaskFile, cell: Cell, seed: int | None = None,
                progress: Progress | None = None) -> PlannedTask:
    """:func:`plan_file` for a task file already loaded (``task.source`` locates a skill's refusal)."""
    return _plan(task, cell, seed, progress, task.source)


def _plan(task: TaskFile, cell: Cell, seed: int | None, progress: Progress | None,
          source: str | Path | None) -> PlannedTask:
    progress = progress or NO_PROGRESS
    seed = task.planner.seed if seed is None else int(seed)
    t0 = time.perf_counter()
    try:
        plan = Sequencer(task, cell, seed, progress.planning).plan()
    except StepError as err:
        raise _located(source, err) from err
    except PlanningError as err:
        failure = PlanFailure.of(err, task)
        elapsed = time.perf_counter() - t0
        return PlannedTask(task, cell, seed, None, elapsed, _failed_plan_report(task, failure, seed, elapsed),
                           failure)
    elapsed = time.perf_counter() - t0
    return PlannedTask(task, cell, seed, plan, elapsed, plan_report(task, plan, seed, elapsed))


def _located(source: str | Path | None, err: StepError) -> TaskFileError:
    """A skill's refusal as a task-file error at the FILE:LINE:COL of its ``yaml_path`` in ``source``."""
    where = "<memory>" if source is None else source
    return TaskFileError([locate(where, err.yaml_path or "steps", err.message)], hint=err.hint)


@dataclass(frozen=True)
class _Planned:
    """The part of a plan :func:`impactctl.report.plan_report` reads: the step records."""

    steps: Sequence[StepRecord]


def _failed_step(failure: PlanFailure) -> dict[str, Any]:
    return dict(index=failure.step_index, skill=failure.skill, robots=list(failure.robots), status="failed",
                message=failure.reason, via_points=[], trajectory_duration_s=None, lower_bound_s=None, outcome={})


def _failed_plan_report(task: TaskFile, failure: PlanFailure, seed: int, planning_time_s: float) -> PlanReport:
    """``success: false``: the steps planned before the failure as they were, then the failed step."""
    before = plan_report(task, _Planned(failure.planned), seed, planning_time_s)
    return PlanReport(task_file=before.task_file, seed=seed, success=False, planning_time_s=planning_time_s,
                      steps=[*before.steps, PlanStepReport(**_failed_step(failure))])


# ---------------------------------------------------------------------------------------------- running


def run_file(path: str | Path, seed: int | None = None, log: str | Path | None = None,
             progress: Progress | None = None, *, gui: bool = False) -> RunOutcome:
    """Plan the task file at ``path``, simulate it (PyBullet, 1 kHz tracker), judge and report every step.

    Args:
        path: The task file (YAML).
        seed: Planner seed; default ``planner.seed``.
        log: Write an MCAP log here (atomically: nothing under this name unless the run completes).
        progress: Told which step is being planned and how much has been simulated.
        gui: Open the PyBullet GUI (also when the task file sets ``sim.gui``).

    Raises:
        TaskFileError: Bad input (see :func:`plan_file`).
        TrackingError, SimulationError: The simulation could not continue.
    """
    return run_planned(plan_file(path, seed, progress), log, progress, gui=gui)


def run_planned(planned: PlannedTask, log: str | Path | None = None, progress: Progress | None = None, *,
                gui: bool = False, recorder: Recorder | None = None) -> RunOutcome:
    """Simulate, judge and report a :class:`PlannedTask` (a failed plan gives its failure report).

    ``recorder`` is told every tick and event (:class:`~impactctl.sim.outcomes.Recorder`), e.g. to follow
    the objects; it cannot be combined with ``log`` (which records through its own recorder).
    """
    from impactctl.sim.runner import run_sequence

    progress = progress or NO_PROGRESS
    task, cell, plan, seed = planned.task, planned.cell, planned.plan, planned.seed
    t0 = time.perf_counter()
    if plan is None:
        return RunOutcome(planned, None, _failed_run_report(planned, planned.planning_time_s))
    with contextlib.ExitStack() as stack:
        if log is not None and recorder is not None:
            raise ValueError("give either log (an MCAP file) or recorder, not both")
        if log is not None:
            from impactctl.recording.mcap_ import McapRecorder

            recorder = stack.enter_context(McapRecorder(log, cell, task, plan, seed=seed))
        result = run_sequence(task, cell, plan, gui=gui or bool(task.sim.gui), progress=progress.simulating,
                              recorder=recorder)
    judged = SimulatedRun(measurements(task, plan, result), result.simulated_time_s)
    report = run_report(task, plan, judged, seed, planning_time_s=planned.planning_time_s,
                        wall_time_s=planned.planning_time_s + time.perf_counter() - t0)
    return RunOutcome(planned, result, report)


def _failed_run_report(planned: PlannedTask, wall_time_s: float) -> RunReport:
    """The run report of a plan that failed: nothing simulated, the plan report's steps as they were."""
    failure = planned.failure
    assert failure is not None
    note = f"not simulated: planning failed at steps[{failure.step_index}]"
    steps = []
    for s in planned.report.steps:
        fields = s.model_dump()
        if s.index != failure.step_index:
            fields["message"] = "; ".join(m for m in (s.message, note) if m)
        steps.append(StepReport(**fields, tracking=None))
    return RunReport(task_file=planned.report.task_file, seed=planned.seed, success=False,
                     planning_time_s=planned.planning_time_s, simulated_time_s=0.0, wall_time_s=wall_time_s,
                     steps=steps)
