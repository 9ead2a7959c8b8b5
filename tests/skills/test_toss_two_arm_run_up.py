"""A two-arm toss plans its run-up once (skills/toss_two_arm.py, planning/run_up.py): the release check plans
the run-up of every candidate it accepts, hands it to the sequencer through the via-point (``run_ups``), and
the sequencer only collision-checks it."""

from impactctl.pipeline import plan_loaded
from impactctl.planning import run_up as run_up_module
from impactctl.robot import load_robot
from impactctl.taskfile import parse_taskfile

TOSS = """
cell: dual_panda
objects:
  parcel: {size: [0.13, 0.22, 0.14], mass: 0.34, friction: 0.6, restitution: 0.1,
           pose: {position: [0.39, -0.03, 0.07], rpy: [0.0, 0.0, -0.1]}}
fixtures:
  table: {kind: box, size: [0.25, 0.6, 0.02], pose: {position: [0.375, 0.0, -0.01]}}
  floor: {kind: box, size: [1.0, 1.6, 0.02], pose: {position: [1.02, 0.0, -0.31]}}
steps:
  - {skill: grab, robots: [left, right], object: parcel, lift_height: 0.1}
  - {skill: toss, robots: [left, right], object: parcel, target: {position: [0.62, -0.16, -0.1]}, tolerance_m: 0.03}
"""


def test_the_sequencer_uses_the_run_up_the_release_check_planned(monkeypatch):
    planned, checked = [], []
    real = run_up_module.run_up

    def recording(*args, checker=None, **kwargs):
        res = real(*args, checker=checker, **kwargs)
        (planned if checker is None else checked).append(res)
        return res

    monkeypatch.setattr(run_up_module, "run_up", recording)
    plan = plan_loaded(parse_taskfile(TOSS), load_robot("dual_panda"), 0)
    assert plan.failure is None
    assert planned and checked == []  # the skill's run-ups only: none planned again by the sequencer
    run = next(p.trajectory for p in plan.plan.pieces["left"] if p.step_index == 1 and p.phase == "release parcel")
    assert run.dof == 14
    assert any(r.trajectory is run for r in planned)  # the very run-up the release check accepted
