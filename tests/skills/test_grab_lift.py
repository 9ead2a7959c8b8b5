"""The grab's lift carried per contact candidate when asked (skills/grab_lift.py), the planner's check of the
candidate its contact leg reaches (ViaPoint.goal_checks), and the impact prediction of the chosen candidate."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from impactctl.planning.carry import carry
from impactctl.robot import load_robot
from impactctl.sequencer import initial_world, plan_task
from impactctl.skills import grab as grab_module
from impactctl.skills.base import SkillContext
from impactctl.skills.grab import GrabSkill
from impactctl.skills.grab_impact import joint_velocity_jump, settle_time
from impactctl.skills.grab_lift import LiftChecks
from impactctl.skills.grab_outcome import TRACKING_TOLERANCE_RAD
from impactctl.taskfile import load_taskfile

GRAB = Path(__file__).resolve().parents[2] / "tasks" / "grab.yaml"


@pytest.fixture(scope="module")
def setup():
    task = load_taskfile(GRAB)
    cell = load_robot(task.cell)
    plan = GrabSkill().plan(task.steps[0], SkillContext(cell, task, initial_world(task, cell), 0,
                                                        np.random.default_rng(0)))
    return task, cell, plan


def test_the_contact_candidates_that_cannot_lift_are_refused_by_their_check(setup):
    """tasks/grab.yaml: low grasps fold joint 4 and some IK branches cannot follow the lift; their checks say
    why, the others pass, and the lift via-point is the lifted state of the best-ranked one that lifts."""
    _, _, plan = setup
    contact, lift = plan.via_points
    assert len(contact.goal_checks) == len(contact.candidates) == 8
    refusals = [check() for check in contact.goal_checks]
    refused = [j for j, r in enumerate(refusals) if r is not None]
    assert refused == [1, 7]  # measured: the right arm loses its IK branch on the way up
    assert all("cannot lift the parcel" in refusals[j] and "cannot follow" in refusals[j] for j in refused)
    assert len(lift.candidates) == 1
    first = next(j for j, r in enumerate(refusals) if r is None)
    assert first == 0
    np.testing.assert_allclose(lift.candidates[0].qd, 0.0)


def test_a_lift_is_carried_once_and_is_the_carry_itself(setup, monkeypatch):
    """LiftChecks keeps a candidate's answer (asked twice, carried once), and the lifted state is the end of
    the carry planned directly from that contact state."""
    task, cell, plan = setup
    contact = plan.via_points[0].candidates
    T_obj = np.eye(4)
    T_obj[:3, 3] = task.objects["parcel"].pose.position
    T_lift = T_obj.copy()
    T_lift[2, 3] += task.steps[0].lift_height
    grasps = plan.data["tool_T_object"]
    calls = []

    def counted(*args, **kwargs):
        calls.append(1)
        return carry(*args, **kwargs)

    monkeypatch.setattr("impactctl.skills.grab_lift.carry", counted)
    lifts = LiftChecks(cell, ("left", "right"), [grasps] * len(contact), contact, T_obj, T_lift,
                       np.random.default_rng(0))
    first, again = lifts.lift(0), lifts.lift(0)
    assert first is again and len(calls) == 1 and first.failure is None
    direct = carry(cell, ("left", "right"), grasps, dataclasses.replace(contact[0], qd=np.zeros(14)), T_obj, T_lift,
                   rng=np.random.default_rng(0))
    np.testing.assert_array_equal(first.state.q, direct.trajectory.end_state.q)
    np.testing.assert_allclose(plan.via_points[1].candidates[0].q, first.state.q, atol=0.0)
    with pytest.raises(ValueError, match="one each"):
        LiftChecks(cell, ("left", "right"), [grasps], contact, T_obj, T_lift, np.random.default_rng(0))


def test_each_candidate_predicts_its_own_impact_transient(setup):
    """The jump and the settle time are those of the candidate's own contact state (the one the run executes
    when the planner picks it), not a maximum over the candidates."""
    task, cell, plan = setup
    contact = plan.via_points[0]
    n0, n1 = plan.data["normals"]
    v = plan.prediction["predicted_impact_velocities_m_s"][0]
    e = task.objects["parcel"].restitution
    jumps = []
    for cand, pred in zip(contact.candidates, contact.candidate_predictions, strict=True):
        q0, q1 = np.split(cand.q, 2)
        jump = max(np.abs(joint_velocity_jump(cell.arms["left"], q0, n0, v, e)).max(),
                   np.abs(joint_velocity_jump(cell.arms["right"], q1, n1, v, e)).max())
        assert pred["impact_joint_velocity_jump_rad_s"] == pytest.approx(jump, rel=1e-12)
        assert pred["data"]["impact_settle_s"] == settle_time(jump, task.controller.kp, task.controller.kd,
                                                              TRACKING_TOLERANCE_RAD)
        jumps.append(jump)
    assert max(jumps) > min(jumps) * 1.01  # the candidates differ: a maximum would not describe the chosen one
    assert "impact_joint_velocity_jump_rad_s" not in plan.prediction and "impact_settle_s" not in plan.data


def _chosen(plan, contact):
    """Index of the contact candidate the planned step passes through."""
    q = np.concatenate([np.asarray(v.q) for v in plan.steps[0].via_points if v.event == "contact"])
    return next(j for j, c in enumerate(contact.candidates) if np.allclose(c.q, q, atol=1e-9))


def test_the_planner_replans_the_contact_leg_when_the_reached_candidate_cannot_lift(setup, monkeypatch):
    """The sequencer asks the candidate its contact leg reaches; refused, it plans the leg again to the others,
    and the step's prediction and data are those of the candidate finally reached."""
    task, cell, _ = setup
    real = GrabSkill.plan
    asked: list[int] = []
    refuse: set[int] = set()

    def plan_with_refusal(self, step, ctx):
        splan = real(self, step, ctx)
        contact = splan.via_points[0]

        def check(j):
            asked.append(j)
            return "refused for the test" if j in refuse else contact.goal_checks[j]()

        checks = tuple((lambda j=j: check(j)) for j in range(len(contact.candidates)))
        return dataclasses.replace(splan, via_points=(dataclasses.replace(contact, goal_checks=checks),
                                                      *splan.via_points[1:]))

    monkeypatch.setattr(grab_module.GrabSkill, "plan", plan_with_refusal)
    plain = plan_task(task, cell, seed=0)
    splan = real(GrabSkill(), task.steps[0], SkillContext(cell, task, initial_world(task, cell), 0,
                                                          np.random.default_rng(0)))
    via = splan.via_points[0]
    first = _chosen(plain, via)
    assert asked == [first]  # the plain plan asks only about the candidate it reaches
    refuse.add(first)
    asked.clear()
    replanned = plan_task(task, cell, seed=0)
    second = _chosen(replanned, via)
    assert asked[0] == first and asked[-1] == second and second != first
    record = replanned.steps[0]
    pred = via.candidate_predictions[second]
    assert record.prediction["impact_joint_velocity_jump_rad_s"] == pred["impact_joint_velocity_jump_rad_s"]
    assert record.data["impact_settle_s"] == pred["data"]["impact_settle_s"]
