"""The grab's check of a contact candidate is the whole truth (skills/grab_lift.py): the arms lift the parcel from
it, the squeeze's static torques fit the budget there, and the lift leg's torques fit it (or the limits, when no
candidate's lift fits the budget). A contact leg that reaches a candidate over the torque budget is planned again to
one that fits, and the grab is refused, naming the arm, joint and torque, only when no candidate fits.

The cases: tasks/grab.yaml with a 6 kg parcel (the two arms' payload) on grippy pads, moved out to x = 0.724 /
0.73 m, where the right arm's shoulder (panda_joint2, budget 78.3 N m) holds it near its budget and the contact
candidates differ by a few N m there (found by a search over squeeze force and parcel position)."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import yaml

import impactctl.skills.grab as grab
import impactctl.skills.grab_lift as grab_lift
from impactctl.errors import PlanningError, TaskFileError
from impactctl.pipeline import PlannedTask, plan_file
from impactctl.planning.torque import (
    TORQUE_FRACTION,
    TorqueExcess,
    held_loads,
    holding_torque,
    loaded_model,
    torque_excess,
)
from impactctl.robot import Cell, load_robot
from impactctl.sequencer import Sequencer
from impactctl.skills.base import Preference, SkillPlan, ViaPoint
from impactctl.skills.grab_lift import LiftChecks
from impactctl.spatial import se3_to_matrix
from impactctl.types import JointState

ROOT = Path(__file__).resolve().parents[2]


def _heavy_grab(tmp_path: Path, squeeze_force: float, x: float) -> Path:
    """tasks/grab.yaml with 6 kg on friction 5, squeezed with ``squeeze_force`` [N], the parcel at ``x`` [m]."""
    doc = yaml.safe_load((ROOT / "tasks" / "grab.yaml").read_text())
    doc["objects"]["parcel"].update(mass=6.0, friction=5.0)
    doc["objects"]["parcel"]["pose"]["position"][0] = x
    doc["steps"][0]["squeeze_force"] = squeeze_force
    path = tmp_path / f"heavy_grab_{squeeze_force:g}_{x:g}.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


class Recorded:
    """What one plan's grab made and was asked: its SkillPlan, its LiftChecks and the planner's goal checks
    (candidate, refusal) in the order the sequencer ran them."""

    def __init__(self) -> None:
        self.plans: list[SkillPlan] = []
        self.lifts: list[LiftChecks] = []
        self.asked: list[tuple[int, str | None]] = []


@pytest.fixture
def recorded(monkeypatch: pytest.MonkeyPatch) -> Recorded:
    rec = Recorded()
    real_plan, real_checks = grab.GrabSkill.plan, LiftChecks.checks

    def plan(self: grab.GrabSkill, step: grab.GrabStep, ctx: grab.SkillContext) -> SkillPlan:
        splan = real_plan(self, step, ctx)
        rec.plans.append(splan)
        return splan

    def checks(self: LiftChecks) -> tuple:
        rec.lifts.append(self)

        def asked(j: int) -> str | None:
            refusal = self.refusal(j)
            rec.asked.append((j, refusal))
            return refusal

        return tuple((lambda j=j: asked(j)) for j in range(len(real_checks(self))))

    monkeypatch.setattr(grab.GrabSkill, "plan", plan)
    monkeypatch.setattr(LiftChecks, "checks", checks)
    return rec


def _squeeze_ratio(cell: Cell, planned: PlannedTask, q: np.ndarray, grasps: dict[str, np.ndarray]) -> float:
    """The largest static squeeze torque |Jᵀ F n| + |g(q)| (g with each arm's share of the parcel at its pad) at the
    contact state ``q`` over the budget, computed here from planning.torque and the grab's data."""
    spec, data = planned.task.objects["parcel"], planned.plan.steps[0].data
    force = float(data["squeeze_force"])
    shares = {ld.arm: ld for ld in held_loads(grasps, spec.mass, spec.principal_inertia(), spec.size, force)}
    worst = 0.0
    for arm, qa, n in zip(("left", "right"), np.split(q, 2), data["normals"], strict=True):
        A = cell.arms[arm]
        tau = np.abs(A.jacobian(qa)[:3].T @ (force * np.asarray(n, float)))
        tau += np.abs(holding_torque(loaded_model(A, [shares[arm]]), JointState(qa)))
        worst = max(worst, float(np.max(tau / (TORQUE_FRACTION * np.asarray(A.limits.tau_max, float)))))
    return worst


def _grasps_at(cell: Cell, planned: PlannedTask, q: np.ndarray) -> dict[str, np.ndarray]:
    """The parcel (at its contact pose) in each tool's frame at the stacked state ``q``."""
    T_obj = np.eye(4)
    T_obj[:3, 3] = planned.task.objects["parcel"].pose.position
    return {a: np.linalg.inv(se3_to_matrix(cell.arms[a].fk(qa))) @ T_obj
            for a, qa in zip(("left", "right"), np.split(q, 2), strict=True)}


def _contact_state(planned: PlannedTask) -> np.ndarray:
    return np.concatenate([np.asarray(v.q) for v in planned.plan.steps[0].via_points if v.event == "contact"])


def _lift_leg_excess(cell: Cell, planned: PlannedTask, fraction: float) -> TorqueExcess | None:
    """The planned lift leg's worst sample over ``fraction`` of the torque limits, with the shares and the squeeze
    of the grasp it starts from (the sequencer's, after the squeeze)."""
    (lift,) = [p for p in planned.plan.pieces["left"] if p.phase == "lift"]
    spec = planned.task.objects["parcel"]
    grasps = _grasps_at(cell, planned, lift.trajectory.start_state.q)
    loads = held_loads(grasps, spec.mass, spec.principal_inertia(), spec.size,
                       float(planned.plan.steps[0].data["squeeze_force"]))
    return torque_excess([cell.arms[a] for a in lift.robots], lift.trajectory, loads, fraction=fraction)


def test_a_contact_leg_reaching_a_squeeze_over_the_budget_is_planned_again_to_a_candidate_that_fits(
        tmp_path: Path, recorded: Recorded) -> None:
    """30 N at x = 0.724 m: the first-ranked candidates (and the first two the contact leg reaches) squeeze with
    79.0 N m at right/panda_joint2, over its 78.3 N m budget (1.009); two others fit (0.981). The previous main planned
    the step through the first candidate reached (its checks asked only whether it lifts) and took the first-ranked
    one's lift and grasp; now the leg is planned again to one that fits, and the lift via-point and the grasp are
    those of the best-ranked candidate that fits."""
    cell = load_robot("dual_panda")
    planned = plan_file(str(_heavy_grab(tmp_path, 30.0, 0.724)), seed=0)
    assert planned.plan is not None
    first, refusal = recorded.asked[0]
    assert refusal is not None and "the squeeze needs 79.0 N m at panda_joint2 of right" in refusal
    assert "over its budget (90% of the limit) of 78.3 N m" in refusal
    assert recorded.asked[-1][1] is None and len(recorded.asked) >= 2
    q = _contact_state(planned)
    assert _squeeze_ratio(cell, planned, q, _grasps_at(cell, planned, q)) <= 1.0
    # the skill's own choice (lift via-point, tool_T_object): the best-ranked candidate that passes, which fits too
    (splan,), (lifts,) = recorded.plans, recorded.lifts
    contact = splan.via_points[0].candidates
    grasp = splan.data["tool_T_object"]
    lifted = splan.via_points[1].candidates[0].q
    chosen = next(j for j in range(len(contact))
                  if (state := lifts.lift(j).state) is not None and np.array_equal(state.q, lifted))
    assert chosen == lifts.choice() and chosen > 0 and lifts.refusal(0) is not None
    assert _squeeze_ratio(cell, planned, contact[chosen].q, grasp) <= 1.0


def test_a_contact_leg_reaching_a_lift_over_the_limits_is_planned_again(tmp_path: Path, recorded: Recorded) -> None:
    """40 N at x = 0.73 m: six candidates squeeze over the budget and their lifts ask right/panda_joint2 for 87.3 N m
    of its 87.0 N m limit; the previous main reached one of them and refused the step ("the two-arm leg to lift
    needs 1.00 x the torque limit ... at every candidate state"). The two others lift over the budget but within the
    limits (79.0 N m) and no candidate lifts within the budget: the sequencer keeps such a lift, so the check passes
    them, and the step is planned through one, its lift leg within the limits."""
    cell = load_robot("dual_panda")
    planned = plan_file(str(_heavy_grab(tmp_path, 40.0, 0.73)), seed=0)
    assert planned.plan is not None, planned.failure
    (lifts,) = recorded.lifts
    refused = [lifts.lift(j) for j, r in recorded.asked if r is not None]
    assert refused and all(v.lift_limit is not None and v.lift_limit.torque_nm > 87.0 for v in refused)
    assert recorded.asked[-1][1] is None
    assert _lift_leg_excess(cell, planned, fraction=1.0) is None
    kept = _lift_leg_excess(cell, planned, fraction=TORQUE_FRACTION)
    assert kept is not None and kept.joint == "right/panda_joint2"  # over the budget: no candidate lifts within it
    assert not any(lifts.lift(j).fits for j in range(len(lifts)))


def test_a_lift_over_the_budget_is_refused_while_another_candidate_lifts_within_it(tmp_path: Path,
                                                                                  recorded: Recorded) -> None:
    """20 N at x = 0.722 m: candidates 3-5 squeeze within the budget but lift over it (1.01), 6 and 7 lift within
    it: the check refuses 3-5 saying so, and the skill's choice is 6."""
    planned = plan_file(str(_heavy_grab(tmp_path, 20.0, 0.722)), seed=0)
    assert planned.plan is not None
    (lifts,) = recorded.lifts
    soft = [j for j in range(len(lifts)) if lifts.lift(j).passes and not lifts.lift(j).fits]
    fits = [j for j in range(len(lifts)) if lifts.lift(j).fits]
    assert soft == [3, 4, 5] and fits == [6, 7] and lifts.choice() == 6
    for j in soft:
        refusal = lifts.refusal(j)
        assert refusal is not None and refusal.startswith("another contact state lifts the parcel within the torque")
        assert "the lift needs" in refusal and "panda_joint2 of right along the lift leg" in refusal


def test_a_grab_whose_lifts_are_over_the_limits_at_every_candidate_is_refused_naming_the_joint(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """tasks/grab.yaml with 6 kg squeezed at 50 N (tests/planning/test_two_arm_torque.py), its static squeeze check
    off: every lift asks left/panda_joint6 for 13.4 N m of its 12 N m limit (the sequencer's own check measured the
    same on the leg it planned), and the grab refuses the step itself (at the task file's squeeze_force, exit 2)
    before the planner plans a contact leg."""
    doc = yaml.safe_load((ROOT / "tasks" / "grab.yaml").read_text())
    doc["objects"]["parcel"].update(mass=6.0, friction=5.0)
    doc["steps"][0]["squeeze_force"] = 50.0
    path = tmp_path / "heavy_grab_50.yaml"
    path.write_text(yaml.safe_dump(doc))
    monkeypatch.setattr(grab_lift, "squeeze_over", lambda *args: None)
    with pytest.raises(TaskFileError) as err:
        plan_file(str(path), seed=0)
    text = str(err.value)
    assert "heavy_grab_50.yaml:" in text
    assert "steps[0].squeeze_force: lifting parcel by 0.15 m squeezed with 50.0 N per pad needs 13.4 N m" in text
    assert "at panda_joint6 of left, over its limit of 12.0 N m, from every contact state" in text
    assert "lighter parcel" in text and "smaller squeeze_force" in text


def _legs_to(reached: list[int | None], checks: dict[int, str | None]) -> tuple[list[int], object]:
    """A stub sequencer whose contact legs reach the candidates ``reached`` in turn (None: the leg fails), and the
    via-point of three candidates with the goal ``checks``; returns (the candidates of each leg asked, stub)."""
    asked: list[list[int]] = []

    def birrt(i: int, k: int, label: str, start: JointState, goals: list[JointState], *rest: object) -> object:
        asked.append([int(g.q[0]) for g in goals])
        target = reached[len(asked) - 1]
        if target is None:
            raise PlanningError("steps[0]: no trajectory to contact", status="TIMEOUT")
        return SimpleNamespace(goal_index=asked[-1].index(target))

    vp = ViaPoint(("left", "right"), tuple(JointState(np.full(14, float(j))) for j in range(3)), "contact", "contact",
                  goal_checks=tuple((lambda j=j: checks.get(j)) for j in range(3)))
    return asked, SimpleNamespace(_birrt=birrt, vp=vp)


def test_a_candidate_only_dispreferred_is_kept_when_the_leg_reaches_no_other() -> None:
    """A lift over the budget but within the limits (a Preference) is dropped only while the contact leg reaches
    another candidate; a hard refusal (a squeeze over the budget) is dropped for good."""
    soft, hard = Preference("another contact state lifts the parcel within the torque budget"), "the squeeze needs"
    start = JointState(np.zeros(14))
    asked, stub = _legs_to([0, 1, None], {0: soft, 1: hard})
    res, c = Sequencer._checked_birrt(stub, 0, 0, stub.vp, start, ("left", "right"), None, ())  # type: ignore[arg-type]
    assert c == 0 and res.goal_index == 0 and asked == [[0, 1, 2], [1, 2], [2]]
    asked, stub = _legs_to([0, 2], {0: soft})
    _, c = Sequencer._checked_birrt(stub, 0, 0, stub.vp, start, ("left", "right"), None, ())  # type: ignore[arg-type]
    assert c == 2 and asked == [[0, 1, 2], [1, 2]]  # another candidate reached: the preferred one
    asked, stub = _legs_to([0, None], {0: hard})
    with pytest.raises(PlanningError, match="no trajectory to contact") as err:
        Sequencer._checked_birrt(stub, 0, 0, stub.vp, start, ("left", "right"), None, ())  # type: ignore[arg-type]
    assert "the contact states it reached before were refused: the squeeze needs" in str(err.value)  # the cause
    assert err.value.status == "TIMEOUT"
