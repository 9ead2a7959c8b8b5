"""The divergence guard: a run that leaves the stated physical bounds stops, and the report says where,
when and why."""

from __future__ import annotations

import json

import numpy as np
import pytest
from simkit import CosineMove, simple_plan, task_text

from impactctl.judge import judge_run
from impactctl.report import run_report
from impactctl.sim.outcomes import MAX_TRACKING_ERROR_RAD
from impactctl.sim.runner import run_sequence
from impactctl.sim.world import build_world
from impactctl.taskfile import parse_taskfile


def test_a_reference_the_arm_cannot_follow_stops_the_run(panda_cell):
    task = parse_taskfile(task_text("panda", settle=0.5))
    q0 = panda_cell.arms["panda"].home
    # 1 rad at 20 rad/s: 400 rad/s² asked of joint 1, far beyond what the tracker may command
    traj = CosineMove(q0, [1.0, 0, 0, 0, 0, 0, 0], [20.0, 0, 0, 0, 0, 0, 0], 2.0)
    plan = simple_plan(panda_cell, {"panda": traj})
    res = run_sequence(task, panda_cell, plan)
    assert res.stopped is not None and res.stopped.step_index == 0
    assert 0.0 < res.stopped.time_s < 0.5 and res.simulated_time_s == pytest.approx(res.stopped.time_s)
    assert res.stopped.reason.startswith("tracking error |e_q| of panda joint 1 = ")
    assert f"> {MAX_TRACKING_ERROR_RAD} rad" in res.stopped.reason
    report = run_report(task, plan, judge_run(task, plan, res), 0, planning_time_s=0.0, wall_time_s=0.0)
    step = json.loads(report.to_json())["steps"][0]
    assert not report.success and step["status"] == "failed"
    assert step["message"].startswith(f"the simulation diverged at t = {res.stopped.time_s:.3f} s and was stopped: "
                                      "tracking error")


def test_a_tracked_run_is_not_stopped(panda_cell):
    task = parse_taskfile(task_text("panda", settle=0.1))
    q0 = panda_cell.arms["panda"].home
    traj = CosineMove(q0, [0.3, 0.2, 0, 0.2, 0, 0, 0], [3.0, 3.0, 0, 3.0, 0, 0, 0], 1.0)
    res = run_sequence(task, panda_cell, simple_plan(panda_cell, {"panda": traj}))
    assert res.stopped is None and res.ticks == pytest.approx(1100, abs=1)


def test_largest_contact_force_names_the_bodies(panda_cell):
    objects = "  parcel: {size: [0.2, 0.15, 0.1], mass: 0.5, pose: {position: [0.6, 0.0, 0.05]}}\n"
    fixtures = "  table: {kind: box, size: [0.5, 0.5, 0.02], pose: {position: [0.6, 0.0, -0.01]}}\n"
    task = parse_taskfile(task_text("panda", objects=objects, fixtures=fixtures))
    with build_world(task, panda_cell) as world:
        for _ in range(300):
            world.step()
        force, a, b = world.largest_contact_force()
    assert {a, b} == {"parcel", "table"}
    assert force == pytest.approx(0.5 * 9.81, rel=0.05)  # the parcel's weight, at rest
    assert np.isfinite(force)
