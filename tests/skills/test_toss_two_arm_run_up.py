"""A two-arm toss plans its run-up once (skills/toss_two_arm.py, planning/run_up.py): the release check plans
the run-up of every candidate it accepts, hands it to the sequencer through the via-point (``run_ups``), and
the sequencer only collision-checks it."""

from twoarm import OFF_PLANE_TOSS

from impactctl.pipeline import plan_loaded
from impactctl.planning import run_up as run_up_module
from impactctl.robot import load_robot
from impactctl.taskfile import parse_taskfile


def test_the_sequencer_uses_the_run_up_the_release_check_planned(monkeypatch):
    planned, checked = [], []
    real = run_up_module.run_up

    def recording(*args, checker=None, **kwargs):
        res = real(*args, checker=checker, **kwargs)
        (planned if checker is None else checked).append(res)
        return res

    monkeypatch.setattr(run_up_module, "run_up", recording)
    plan = plan_loaded(parse_taskfile(OFF_PLANE_TOSS), load_robot("dual_panda"), 0)
    assert plan.failure is None
    assert planned and checked == []  # the skill's run-ups only: none planned again by the sequencer
    run = next(p.trajectory for p in plan.plan.pieces["left"] if p.step_index == 1 and p.phase == "release parcel")
    assert run.dof == 14
    assert any(r.trajectory is run for r in planned)  # the very run-up the release check accepted
