"""The run report: pydantic models, builders from a plan and a simulation, a rich table.

``RunReport`` is what ``impactctl run --report/--json`` writes; ``PlanReport`` is the same shape with the
predicted fields only (no ``tracking``, no measured outcome fields, no simulated/wall times) for
``impactctl plan --json``. Which outcome fields a step shows is declared by its skill
(:attr:`impactctl.skills.base.Skill.outcome_fields`: predicted ``predicted_<name>`` fields next to the
measured ``<name>``), as is its table cell (:meth:`~impactctl.skills.base.Skill.summarize`). Every step
carries the skill's ``warnings``. JSON output holds finite numbers only: the builders turn a non-finite
value into ``null`` and say so in the step's ``message``; the models reject NaN/inf outright.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Protocol

from pydantic import BaseModel, ConfigDict, field_validator

from impactctl.jsonable import to_jsonable
from impactctl.plan_types import ViaPointRecord
from impactctl.skills import registry
from impactctl.skills.base import Skill
from impactctl.skills.lifecycle import OutcomeFields, fmt

TRACKING_KEYS = ("max_position_error_rad", "max_velocity_error_rad_s", "via_point_position_error_m",
                 "via_point_velocity_error_m_s", "free_motion_position_error_rad", "free_motion_velocity_error_rad_s")

Status = Literal["ok", "failed"]


# ---------------------------------------------------------------------------------------------- models


def _reject_non_finite(value: Any, path: str = "") -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        raise ValueError(f"{path or 'value'} = {value} is not finite (use null)")
    if isinstance(value, Mapping):
        for k, v in value.items():
            _reject_non_finite(v, f"{path}.{k}" if path else str(k))
    elif isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            _reject_non_finite(v, f"{path}[{i}]")
    return value


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class ViaPointReport(_Model):
    """A via-point of one arm: when it is passed [s], its joint position [rad] and velocity [rad/s]."""

    robot: str
    time_s: float | None
    q: list[float | None]
    qd: list[float | None]
    event: str | None


class TrackingReport(_Model):
    """Tracking errors of the 1 kHz controller over a step (null when not measurable)."""

    max_position_error_rad: float | None
    max_velocity_error_rad_s: float | None
    via_point_position_error_m: float | None
    via_point_velocity_error_m_s: float | None
    free_motion_position_error_rad: float | None = None
    free_motion_velocity_error_rad_s: float | None = None


class PlanStepReport(_Model):
    """One planned step (predicted fields only)."""

    index: int
    skill: str
    robots: list[str]
    status: Status
    message: str
    via_points: list[ViaPointReport]
    trajectory_duration_s: float | None
    lower_bound_s: float | None
    outcome: dict[str, Any]
    warnings: list[str] = []

    @field_validator("outcome")
    @classmethod
    def _finite_outcome(cls, v: dict[str, Any]) -> dict[str, Any]:
        return _reject_non_finite(v, "outcome")


class StepReport(PlanStepReport):
    """One executed step: the planned fields, the tracking errors and the outcome (predicted + measured)."""

    tracking: TrackingReport | None


class PlanReport(_Model):
    """``impactctl plan --json``."""

    task_file: str
    seed: int | None
    success: bool
    planning_time_s: float
    steps: list[PlanStepReport]

    def to_json(self, indent: int | None = 2) -> str:
        return self.model_dump_json(indent=indent)


class RunReport(_Model):
    """``impactctl run --report`` / ``--json``."""

    task_file: str
    seed: int | None
    success: bool
    planning_time_s: float
    simulated_time_s: float
    wall_time_s: float
    steps: list[StepReport]

    def to_json(self, indent: int | None = 2) -> str:
        return self.model_dump_json(indent=indent)


# ---------------------------------------------------------------------------------------------- inputs


@dataclass(frozen=True)
class StepMeasurement:
    """What the simulation measured for one step.

    Attributes:
        index: Step index (as in ``SequencePlan.steps``).
        tracking: The six :data:`TRACKING_KEYS` [rad, rad/s, m, m/s]; None if not measured.
        outcome: Measured outcome fields (the skill's ``outcome_fields.measured``; more are kept).
        status: ``ok`` when the outcome is within its tolerance, else ``failed``.
        message: Why it failed, or extra information.
    """

    index: int
    tracking: dict[str, float | None] | None = None
    outcome: dict[str, Any] = field(default_factory=dict)
    status: Status = "ok"
    message: str = ""


class SimOutcome(Protocol):
    """What :func:`run_report` needs from a simulation result."""

    @property
    def steps(self) -> Sequence[StepMeasurement]: ...

    @property
    def simulated_time_s(self) -> float: ...


# ---------------------------------------------------------------------------------------------- builders


class _Notes:
    """Collects the non-finite values the builders replaced by null."""

    def __init__(self) -> None:
        self.items: list[str] = []

    def clean(self, value: Any, path: str) -> Any:
        """``value`` as plain JSON data (:func:`impactctl.jsonable.to_jsonable`), each NaN/inf noted."""
        return to_jsonable(value, path=path, on_non_finite=self._note)

    def _note(self, path: str, value: float) -> None:
        self.items.append(f"{path} is {value} (reported as null)")

    def message(self, base: str) -> str:
        parts = [base] if base else []
        return "; ".join(parts + self.items)


def task_file_name(task: Any, task_file: str | Path | None = None) -> str:
    """The task file path for the report: ``task_file`` if given, else ``task.source``, else ``<memory>``."""
    src = task_file if task_file is not None else getattr(task, "source", None)
    return "<memory>" if src is None else str(src)


def _float_or_none(value: Any, path: str, notes: _Notes) -> float | None:
    v = notes.clean(value, path)
    return None if v is None else float(v)


def _via_points(rows: Sequence[ViaPointRecord], path: str, notes: _Notes) -> list[ViaPointReport]:
    out = []
    for k, v in enumerate(rows):
        where = f"{path}.via_points[{k}]"
        out.append(ViaPointReport(robot=str(v.robot), time_s=notes.clean(v.time_s, f"{where}.time_s"),
                                  q=notes.clean(list(v.q), f"{where}.q"), qd=notes.clean(list(v.qd), f"{where}.qd"),
                                  event=v.event))
    return out


def _skill(name: str) -> Skill | None:
    """The registered skill of a step, or None (a report of a plan made with a plugin that is gone)."""
    try:
        return registry.get(name)
    except registry.UnknownSkill:
        return None


def outcome_fields(skill: str) -> OutcomeFields:
    """The outcome fields the skill ``skill`` declares (none for an unknown skill)."""
    found = _skill(skill)
    return OutcomeFields() if found is None else found.outcome_fields


def _plan_outcome(skill: str, prediction: Mapping[str, Any], path: str, notes: _Notes) -> dict[str, Any]:
    fields = outcome_fields(skill)
    measured = set(fields.measured)
    out = {k: notes.clean(v, f"{path}.outcome.{k}") for k, v in prediction.items() if k not in measured}
    for k in fields.predicted:
        if k not in out:
            out[k] = None
            notes.items.append(f"{path}.outcome.{k} was not predicted (null)")
    return out


def _plan_step(step: Any, notes: _Notes) -> dict[str, Any]:
    path = f"steps[{step.index}]"
    return dict(index=int(step.index), skill=str(step.skill), robots=[str(r) for r in step.robots],
                status="ok" if step.status == "ok" else "failed",
                via_points=_via_points(step.via_points, path, notes),
                trajectory_duration_s=_float_or_none(step.trajectory_duration_s, f"{path}.trajectory_duration_s",
                                                     notes),
                lower_bound_s=_float_or_none(step.lower_bound_s, f"{path}.lower_bound_s", notes),
                outcome=_plan_outcome(step.skill, step.prediction, path, notes),
                warnings=[str(w) for w in getattr(step, "warnings", ())])


def plan_report(task: Any, plan: Any, seed: int | None, planning_time_s: float, *,
                task_file: str | Path | None = None) -> PlanReport:
    """The report of ``impactctl plan --json`` from a :class:`impactctl.plan_types.SequencePlan`."""
    steps = []
    for step in plan.steps:
        notes = _Notes()
        fields = _plan_step(step, notes)
        steps.append(PlanStepReport(message=notes.message(step.message), **fields))
    return PlanReport(task_file=task_file_name(task, task_file), seed=seed,
                      success=all(s.status == "ok" for s in steps), planning_time_s=float(planning_time_s),
                      steps=steps)


def run_report(task: Any, plan: Any, sim_result: SimOutcome, seed: int | None, *, planning_time_s: float,
               wall_time_s: float, task_file: str | Path | None = None) -> RunReport:
    """The run report from the plan and the simulation's per-step measurements.

    A step is ``ok`` only if it was planned ``ok`` and measured ``ok``; a planned step without a
    measurement (the run stopped before it) is ``failed`` with a message saying so.
    """
    by_index = {int(m.index): m for m in sim_result.steps}
    steps = []
    for step in plan.steps:
        notes = _Notes()
        path = f"steps[{step.index}]"
        fields = _plan_step(step, notes)
        m = by_index.get(int(step.index))
        messages = [step.message] if step.message else []
        status = fields.pop("status")
        tracking = None
        if m is None:
            status = "failed"
            messages.append("not executed (the simulation stopped before this step)")
        else:
            if m.status != "ok":
                status = "failed"
            if m.message:
                messages.append(m.message)
            if m.tracking is not None:
                tracking = TrackingReport(**{k: _float_or_none(m.tracking.get(k), f"{path}.tracking.{k}", notes)
                                             for k in TRACKING_KEYS})
            for k, v in m.outcome.items():
                fields["outcome"][k] = notes.clean(v, f"{path}.outcome.{k}")
            for k in outcome_fields(step.skill).measured:
                if k not in fields["outcome"]:
                    fields["outcome"][k] = None
                    notes.items.append(f"{path}.outcome.{k} was not measured (null)")
        steps.append(StepReport(status=status, message=notes.message("; ".join(messages)), tracking=tracking,
                                **fields))
    return RunReport(task_file=task_file_name(task, task_file), seed=seed,
                     success=bool(steps) and all(s.status == "ok" for s in steps),
                     planning_time_s=float(planning_time_s),
                     simulated_time_s=float(sim_result.simulated_time_s), wall_time_s=float(wall_time_s),
                     steps=steps)


# ---------------------------------------------------------------------------------------------- table


def _fmt(v: Any, digits: int = 3) -> str:
    return fmt(v, digits)


def outcome_summary(skill: str, outcome: Mapping[str, Any], measured: bool = True) -> str:
    """Key outcome numbers next to their prediction (``measured=False``: the prediction only), as the
    step's skill writes them (:meth:`impactctl.skills.base.Skill.summarize`)."""
    found = _skill(skill)
    if found is None:
        scalars = [f"{k} {fmt(v)}" for k, v in outcome.items() if v is None or isinstance(v, (int, float, bool))]
        return ", ".join(scalars[:4]) or "—"
    return found.summarize(dict(outcome), measured)


def render_table(report: RunReport | PlanReport, console: Any) -> None:
    """Print one row per step on a :class:`rich.console.Console` (index, skill, robots, status, duration,
    lower bound, outcome vs prediction, tracking errors), then a one-line summary."""
    from rich.console import JustifyMethod
    from rich.markup import escape
    from rich.table import Table

    is_run = isinstance(report, RunReport)
    table = Table(title=escape(f"{'run' if is_run else 'plan'}: {report.task_file}"), show_lines=True)
    columns: list[tuple[str, JustifyMethod]] = [
        ("#", "right"), ("skill", "left"), ("robots", "left"), ("status", "left"), ("duration [s]", "right"),
        ("lower bound [s]", "right"), ("outcome (measured / predicted)" if is_run else "predicted outcome", "left")]
    if is_run:
        columns += [("max |e_q| [rad] / |e_q̇| [rad/s] (free motion)", "right"),
                    ("via-point error [m] / [m/s]", "right")]
    for col, justify in columns:
        table.add_column(escape(col), justify=justify)
    for s in report.steps:
        status = "[green]ok[/green]" if s.status == "ok" else "[red]failed[/red]"
        if s.message:
            status += f"\n[dim]{escape(s.message)}[/dim]"
        for w in s.warnings:
            status += f"\n[yellow]warning: {escape(w)}[/yellow]"
        row = [str(s.index), escape(s.skill), escape(", ".join(s.robots)), status, _fmt(s.trajectory_duration_s),
               _fmt(s.lower_bound_s), escape(outcome_summary(s.skill, s.outcome, measured=is_run))]
        if isinstance(s, StepReport):
            t = s.tracking
            free = "" if t is None or t.free_motion_position_error_rad is None else \
                f"\n({_fmt(t.free_motion_position_error_rad)} / {_fmt(t.free_motion_velocity_error_rad_s)})"
            row += ["—" if t is None else
                    f"{_fmt(t.max_position_error_rad)} / {_fmt(t.max_velocity_error_rad_s)}{free}",
                    "—" if t is None else
                    f"{_fmt(t.via_point_position_error_m)} / {_fmt(t.via_point_velocity_error_m_s)}"]
        table.add_row(*row)
    console.print(table)
    verdict = "[green]success[/green]" if report.success else "[red]failed[/red]"
    times = f"planning {report.planning_time_s:.2f} s"
    if isinstance(report, RunReport):
        times += f", simulated {report.simulated_time_s:.2f} s, wall {report.wall_time_s:.2f} s"
    console.print(f"{verdict} — seed {report.seed}, {times}")
