"""The library pipeline: plan_file / run_file on a small task, a failed plan as a value, located errors."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

import impactctl.sequencer as sequencer
from impactctl.errors import TaskFileError, UnreachableTarget
from impactctl.pipeline import PlannedTask, RunOutcome, plan_file, run_file
from impactctl.planning import BiRRT, PlanResult, PlanStatus

DATA = Path(__file__).parent / "cli" / "data"
SMALL = DATA / "small_toss.yaml"


class RecordingProgress:
    """A :class:`impactctl.pipeline.Progress` that keeps every call."""

    def __init__(self) -> None:
        self.planning_calls: list[tuple[int, int, str]] = []
        self.fractions: list[float] = []

    def planning(self, step: int, n_steps: int, label: str) -> None:
        self.planning_calls.append((step, n_steps, label))

    def simulating(self, fraction: float) -> None:
        self.fractions.append(fraction)


def timeout_from_step(monkeypatch: pytest.MonkeyPatch, progress: RecordingProgress, failing_step: int) -> None:
    """Make every planner query TIMEOUT once the sequencer has started step ``failing_step``."""

    class FailingBiRRT(BiRRT):
        def plan(self, start, goals, rng) -> PlanResult:  # noqa: ANN001 — BiRRT.plan's signature
            current = progress.planning_calls[-1][0] if progress.planning_calls else 0
            if current < failing_step:
                return super().plan(start, goals, rng)
            return PlanResult(PlanStatus.TIMEOUT, None, math.inf, math.inf, 0.0, 1, 1, 0, None, None)

    monkeypatch.setattr(sequencer, "BiRRT", FailingBiRRT)


def test_plan_file_plans_every_step_and_reports_progress_per_step():
    progress = RecordingProgress()
    planned = plan_file(SMALL, seed=1, progress=progress)
    assert isinstance(planned, PlannedTask)
    assert planned.success and planned.failure is None and planned.plan is not None
    assert planned.seed == 1 and planned.report.seed == 1
    assert [s.skill for s in planned.report.steps] == ["pick", "toss"]
    assert all(s.status == "ok" for s in planned.report.steps)
    assert planned.report.planning_time_s == planned.planning_time_s > 0.0
    assert [c[:2] for c in progress.planning_calls] == [(0, 2), (1, 2), (2, 2)]
    assert [c[2] for c in progress.planning_calls[:2]] == ["pick", "toss"]
    assert progress.fractions == []  # planning only


def test_plan_file_is_deterministic_under_a_seed():
    a, b = plan_file(SMALL, seed=3), plan_file(SMALL, seed=3)
    assert a.report.model_dump(exclude={"planning_time_s"}) == b.report.model_dump(exclude={"planning_time_s"})
    assert a.plan is not None and b.plan is not None and a.plan.duration_s == b.plan.duration_s


def test_run_file_simulates_judges_and_reports(tmp_path):
    progress = RecordingProgress()
    log = tmp_path / "run.mcap"
    outcome = run_file(SMALL, seed=1, log=log, progress=progress)
    assert isinstance(outcome, RunOutcome)
    assert outcome.success and outcome.report.success and outcome.result is not None
    assert outcome.plan is outcome.planned.plan and outcome.seed == 1
    assert [s.status for s in outcome.report.steps] == ["ok", "ok"]
    assert outcome.report.steps[1].outcome["landing_error_m"] <= 0.02
    assert outcome.report.simulated_time_s == outcome.result.simulated_time_s
    assert progress.fractions and progress.fractions[-1] == 1.0
    assert all(0.0 <= f <= 1.0 for f in progress.fractions)
    assert log.stat().st_size > 0


def test_a_planning_failure_is_a_value_with_a_report_saying_where(monkeypatch):
    good = plan_file(SMALL, seed=1).report.steps[0]  # before the planner is made to fail
    progress = RecordingProgress()
    timeout_from_step(monkeypatch, progress, failing_step=1)
    planned = plan_file(SMALL, seed=1, progress=progress)
    assert planned.plan is None and not planned.success
    failure = planned.failure
    assert failure is not None
    assert (failure.step_index, failure.skill, failure.status) == (1, "toss", "TIMEOUT")
    assert "raise planner.time_budget_s" in (failure.hint or "")
    assert "time budget" in failure.message
    report = planned.report
    assert report.success is False
    assert [(s.index, s.skill, s.status) for s in report.steps] == [(0, "pick", "ok"), (1, "toss", "failed")]
    assert "TIMEOUT" in report.steps[1].message
    # the step planned before the failure is reported as it was
    assert report.steps[0].model_dump() == good.model_dump()
    json.loads(report.to_json())  # finite, serialisable


def test_run_file_after_a_planning_failure_reports_without_simulating(monkeypatch, tmp_path):
    progress = RecordingProgress()
    timeout_from_step(monkeypatch, progress, failing_step=1)
    log = tmp_path / "run.mcap"
    outcome = run_file(SMALL, seed=1, log=log, progress=progress)
    assert outcome.result is None and not outcome.success
    assert outcome.failure is not None and outcome.failure.step_index == 1
    rep = outcome.report
    assert rep.success is False and rep.simulated_time_s == 0.0
    assert [s.status for s in rep.steps] == ["ok", "failed"]
    assert all(s.tracking is None for s in rep.steps)
    assert "not simulated" in rep.steps[0].message
    assert progress.fractions == [] and not log.exists()


def test_goal_in_collision_names_what_collides(tmp_path):
    lead = tmp_path / "lead.yaml"  # a tool pose on the table top: every IK goal puts the fingers into it
    lead.write_text(
        "cell: dual_panda\n"
        "fixtures:\n"
        "  table: {kind: box, size: [0.50, 0.50, 0.02], pose: {position: [0.0, 0.0, -0.01]}}\n"
        "steps:\n"
        "  - {skill: move, robot: right, pose: {position: [0.0, 0.0, 0.0], rpy: [3.14159, 0.0, 0.0]}}\n"
        "planner: {steering: dimit, seed: 0}\n")
    planned = plan_file(lead)
    assert planned.failure is not None and planned.failure.status == "GOAL_INVALID"
    assert "<->" in planned.failure.message  # the colliding pair
    assert "time_budget" not in (planned.failure.hint or "")


def test_a_skill_refusal_is_a_located_task_file_error_with_fields():
    with pytest.raises(TaskFileError) as info:
        plan_file(DATA / "far_toss.yaml")
    (loc,) = info.value.errors
    assert (loc.path, loc.line, loc.column) == ("steps[0].target", 12, 13)
    assert loc.file == str(DATA / "far_toss.yaml")
    assert loc.message.startswith("landing target")  # the path is a field, not repeated in the message
    cause = info.value.__cause__
    assert isinstance(cause, UnreachableTarget)
    assert (cause.field, cause.yaml_path) == ("target", "steps[0].target")
    assert cause.closest is not None and len(cause.closest) == 3
