"""A third-party skill gets the whole lifecycle through its entry point alone: validated, planned,
simulated, monitored, judged and reported (fields in the run report and the table), nothing else changed.

The plugin lives in a package written to a temporary directory, with a real ``*.dist-info`` whose
``entry_points.txt`` registers it in the ``impactctl.skills`` group; the directory is put on ``sys.path``
and the registry's cache is cleared, exactly as if the package had been pip-installed.
"""

from __future__ import annotations

import io
import json
import textwrap

import pytest
from rich.console import Console

from impactctl.errors import ImpactError, TaskFileError
from impactctl.judge import judge_run
from impactctl.report import plan_report, render_table, run_report
from impactctl.robot import load_robot
from impactctl.sequencer import Sequencer
from impactctl.sim.runner import run_sequence
from impactctl.skills import registry
from impactctl.taskfile import load_taskfile

PLUGIN = textwrap.dedent('''
    """A test plugin: reach a joint target and measure where the tool ends up."""
    from typing import Literal

    import numpy as np

    from impactctl.skills.base import Skill, SkillPlan, StepIssue, StepModel, ViaPoint
    from impactctl.skills.lifecycle import Monitor, OutcomeFields, Verdict
    from impactctl.types import JointState


    class ReachStep(StepModel):
        skill: Literal["reach_and_check"] = "reach_and_check"
        robot: str
        q: list[float]
        tolerance_m: float = 0.01


    class ToolOutcome:
        def __init__(self, position):
            self.position = position

        def to_dict(self):
            return {"tool_position": None if self.position is None else [float(x) for x in self.position],
                    "samples_seen": SAMPLES[0]}


    SAMPLES = [0]


    class ToolMonitor(Monitor):
        def __init__(self, robot, t_end):
            self.robot, self.t_end, self.position = robot, t_end, None

        @property
        def done(self):
            return self.position is not None

        def sample(self, t, view):
            SAMPLES[0] += 1
            if t >= self.t_end and self.position is None:
                self.position = view.arm(self.robot).tool_position.copy()

        def result(self):
            return ToolOutcome(self.position)


    class ReachAndCheck(Skill):
        name = "reach_and_check"
        summary = "reach a joint target, then measure the tool position"
        Step = ReachStep
        outcome_fields = OutcomeFields(predicted=("predicted_tool_position",),
                                       measured=("tool_position", "samples_seen"))

        def check(self, step, task):
            return [StepIssue("tolerance_m", "tolerance_m must be > 0 m")] if step.tolerance_m <= 0 else []

        def plan(self, step, ctx):
            arm = ctx.cell.arms[step.robot]
            q = np.asarray(step.q, float)
            via = ViaPoint((step.robot,), (JointState(q),), None, "reach")
            tool = arm.fk(q).translation
            return SkillPlan((via,), {step.robot: None}, {"predicted_tool_position": tool.tolist()}, {},
                             {"robot": step.robot}, warnings=("a plugin warning",))

        def monitor(self, record, ctx):
            return ToolMonitor(record.data["robot"], record.t_end_s)

        def judge(self, step, record, outcome, tracking):
            got = outcome.position
            want = np.asarray(record.prediction["predicted_tool_position"])
            err = float(np.linalg.norm(got - want))
            return Verdict.of([] if err <= step.tolerance_m else [f"tool off by {err:.4f} m"])

        def summarize(self, outcome, measured):
            return "tool at " + str(outcome.get("tool_position" if measured else "predicted_tool_position"))
''')

TASK = """\
cell: panda
steps:
  - {skill: reach_and_check, robot: panda, q: [0.2, -0.6, 0.1, -2.2, 0.0, 1.7, 0.8]}
  - {skill: reach_and_check, robot: panda, q: [0.2, -0.6, 0.1, -2.2, 0.0, 1.7, 0.8], tolerance_m: 1.0e-9}
sim: {settle_time_s: 0.2}
"""


@pytest.fixture()
def plugin(tmp_path, monkeypatch):
    pkg = tmp_path / "site"
    (pkg / "reach_plugin").mkdir(parents=True)
    (pkg / "reach_plugin" / "__init__.py").write_text(PLUGIN)
    info = pkg / "reach_plugin-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: reach-plugin\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[impactctl.skills]\nreach_and_check = reach_plugin:ReachAndCheck\n")
    monkeypatch.syspath_prepend(str(pkg))
    registry.refresh()
    yield tmp_path
    registry.refresh()


def test_a_plugin_with_malformed_outcome_fields_is_refused_at_once(plugin):
    pkg = plugin / "site"
    (pkg / "bad_plugin.py").write_text(PLUGIN.replace(
        'outcome_fields = OutcomeFields(predicted=("predicted_tool_position",),',
        'outcome_fields = dict(predicted=("predicted_tool_position",),'))
    info = pkg / "bad_plugin-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: bad-plugin\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[impactctl.skills]\nbad = bad_plugin:ReachAndCheck\n")
    registry.refresh()
    with pytest.raises(ImpactError, match="skill 'bad' .*outcome_fields is .* not an OutcomeFields"):
        registry.available()


def test_entry_point_skill_is_validated_planned_monitored_judged_and_reported(plugin):
    assert "reach_and_check" in registry.available()
    bad = plugin / "bad.yaml"
    bad.write_text(TASK.replace("tolerance_m: 1.0e-9", "tolerance_m: -1.0"))
    with pytest.raises(TaskFileError, match="tolerance_m must be > 0 m"):  # the plugin's check, at validation
        load_taskfile(bad)

    path = plugin / "task.yaml"
    path.write_text(TASK)
    task = load_taskfile(path)
    cell = load_robot("panda")
    plan = Sequencer(task, cell, seed=0).plan()
    assert [s.warnings for s in plan.steps] == [("a plugin warning",)] * 2
    planned = json.loads(plan_report(task, plan, 0, 0.0).to_json())
    assert planned["steps"][0]["outcome"]["predicted_tool_position"] is not None
    assert planned["steps"][0]["warnings"] == ["a plugin warning"]
    assert "tool_position" not in planned["steps"][0]["outcome"]

    result = run_sequence(task, cell, plan)
    report = run_report(task, plan, judge_run(task, plan, result), 0, planning_time_s=0.0, wall_time_s=0.0)
    doc = json.loads(report.to_json())
    first, second = doc["steps"]
    assert first["status"] == "ok", first["message"]
    pred, meas = first["outcome"]["predicted_tool_position"], first["outcome"]["tool_position"]
    assert max(abs(a - b) for a, b in zip(pred, meas, strict=True)) < 0.01  # measured in the simulation, near the plan
    assert first["outcome"]["samples_seen"] > 100  # fed every tick
    assert second["status"] == "failed" and "tool off by" in second["message"]  # judged by the plugin
    assert not doc["success"]

    buf = io.StringIO()
    render_table(report, Console(file=buf, width=240))
    assert "tool at [" in buf.getvalue() and "reach_and_check" in buf.getvalue()
