"""Judging a simulated run: each step's measured outcome against the tolerances of its step.

The simulation measures; each step's skill decides ``ok`` / ``failed`` (:meth:`Skill.judge
<impactctl.skills.base.Skill.judge>`) and says by how much a tolerance was missed; a run the divergence
guard stopped fails the step it stopped in, with when and why. Any failed step makes ``impactctl run``
exit 1.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from impactctl.plan_types import SequencePlan, StepRecord
from impactctl.report import StepMeasurement
from impactctl.sim.outcomes import SimResult, StepResult
from impactctl.skills import registry
from impactctl.skills.lifecycle import Verdict


def judge_step(step: Any, record: StepRecord, result: StepResult) -> Verdict:
    """The verdict of one executed step: its skill's judgement of the measured outcome and tracking."""
    return registry.get(record.skill).judge(step, record, result.measured, result.tracking)


@dataclass(frozen=True)
class SimulatedRun:
    """The judged run handed to the report: per-step measurements and the simulated time [s]."""

    steps: list[StepMeasurement]
    simulated_time_s: float


def measurements(task: Any, plan: SequencePlan, sim_result: SimResult) -> list[StepMeasurement]:
    """Per-step :class:`StepMeasurement` (tracking, outcome, status) for :func:`impactctl.report.run_report`.

    Steps after a divergence were not executed and have no measurement (the report says so).
    """
    records = {s.index: s for s in plan.steps}
    stopped = sim_result.stopped
    out = []
    for r in sim_result.steps:
        verdict = judge_step(task.steps[r.index], records[r.index], r)
        if stopped is not None and r.index == stopped.step_index:
            verdict = Verdict("failed", "; ".join(m for m in (stopped.message, verdict.message) if m))
        out.append(StepMeasurement(index=r.index, tracking=r.tracking.to_dict(), outcome=r.outcome,
                                   status=verdict.status, message=verdict.message))
    return out


def judge_run(task: Any, plan: SequencePlan, sim_result: SimResult) -> SimulatedRun:
    """The judged run (:func:`measurements` and the simulated time) for :func:`impactctl.report.run_report`."""
    return SimulatedRun(measurements(task, plan, sim_result), sim_result.simulated_time_s)


__all__ = ["SimulatedRun", "judge_run", "judge_step", "measurements"]
