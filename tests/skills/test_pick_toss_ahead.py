"""A pick before a toss chooses its IK branch for the pick and the toss together (impactctl.skills.lookahead's
rank_branches, impactctl.skills.toss_ahead): the toss is planned from each branch's lift, and the plan made for
the branch the planner takes is the toss's plan."""

from dataclasses import replace

import numpy as np
import pytest

from impactctl.robot import load_robot
from impactctl.sequencer import initial_world
from impactctl.skills import lookahead, toss_ahead
from impactctl.skills.base import ObjectState, Pose, SkillContext, WorldState
from impactctl.skills.pick import PickSkill
from impactctl.skills.toss import TossSkill
from impactctl.spatial import se3_to_matrix
from impactctl.taskfile import parse_taskfile
from impactctl.types import JointState

TASK = """
cell: panda
objects:
  parcel: {{size: [0.08, 0.06, 0.05], mass: 0.3, pose: {{position: [0.45, 0.1, 0.025]}}}}
fixtures:
  table: {{kind: box, size: [0.40, 0.80, 0.02], pose: {{position: [0.50, 0.0, -0.01]}}}}
steps:
  - {{skill: pick, robot: panda, object: parcel, approach_height: 0.03}}
  - {{skill: toss, robot: panda, object: parcel, target: {{position: [0.06, 0.72, 0.12]}}{extra}}}
"""


@pytest.fixture(scope="module")
def cell():
    return load_robot("panda")


def env(cell, extra: str):
    task = parse_taskfile(TASK.format(extra=extra))
    return task, initial_world(task, cell)


def ik_pairs(cell, task, world):
    """The pick's IK pairs as it offers them with nothing after it (as the task's last step)."""
    plan = PickSkill().plan(task.steps[0], SkillContext(cell, task, world, 1, np.random.default_rng(0)))
    return [(p.q, k.q) for p, k in zip(plan.via_points[0].candidates, plan.via_points[1].candidates, strict=True)]


def lifted(cell, world, pick_plan, lift: JointState) -> WorldState:
    """The world the sequencer leaves after the pick's legs end at ``lift``: the parcel carried there."""
    held = pick_plan.objects_after["parcel"]
    T = se3_to_matrix(cell.arms["panda"].fk(lift.q)) @ held.tool_T_object["panda"]
    return WorldState(1.0, {"panda": lift}, {"parcel": replace(held, pose=Pose(T[:3, 3], T[:3, :3]))})


def test_rank_branches_scores_the_way_through_the_next_step_for_the_quickest_branches(cell):
    task, world = env(cell, ", objective: cycle")
    arm = cell.arms["panda"]
    pairs = ik_pairs(cell, task, world)
    assert len(pairs) >= 3
    c = SkillContext(cell, task, world, 0, np.random.default_rng(0))
    a = lookahead.planning_accelerations(arm, c)
    through = [lookahead._through(arm, "panda", p, k, c, a) for p, k in pairs]
    order = sorted(range(len(pairs)), key=lambda k: through[k][0])
    quickest = through[order[0]][0]
    asked_want = [k for k in order if through[k][0] <= quickest * (1 + lookahead.BRANCH_WINDOW)][:lookahead.BRANCHES]
    far = JointState(np.array([1.5, 0.3, 0.0, -1.5, 0.0, 1.8, 0.8]))
    asked: list[int] = []

    def ways(up: JointState) -> tuple[lookahead.WayOn, ...]:
        k = next(i for i, t in enumerate(through) if np.array_equal(t[1].q, up.q) and np.array_equal(t[1].qd, up.qd))
        asked.append(k)
        # the quickest branch's next step goes far away; every other one's next step starts where its lift is
        return (lookahead.WayOn(far, 0.5),) if k == order[0] else (lookahead.WayOn(up, 0.1 * k),)

    ranked = lookahead.rank_branches(arm, "panda", pairs, c, ways)
    assert asked == asked_want
    score = {k: through[k][0] + (lookahead._time(through[k][1], far, c, "panda") + 0.5 if k == order[0] else 0.1 * k)
             for k in asked_want}
    best = min(score.values())
    want = sorted((k for k in asked_want if score[k] <= best * (1 + lookahead.WAY_ON_SLACK)), key=score.__getitem__)
    assert [id(p[0]) for p in ranked] == [id(pairs[k][0]) for k in want]
    assert order[0] not in want  # the quickest approach is no candidate: its next step's way is long


def test_rank_branches_keeps_the_pairs_when_no_branch_has_a_way_on(cell):
    task, world = env(cell, "")
    pairs = ik_pairs(cell, task, world)
    c = SkillContext(cell, task, world, 0, np.random.default_rng(0))
    calls: list[JointState] = []
    assert lookahead.rank_branches(cell.arms["panda"], "panda", pairs, c, lambda up: calls.append(up) or ()) == pairs
    assert 1 <= len(calls) <= lookahead.BRANCHES  # every branch in the window asked


def test_rank_branches_passes_over_a_quickest_branch_without_a_way_on(cell):
    """The toss from the quickest branch's lift finds no release: the look-ahead still ranks the others (it does
    not fall back to taking every pair in IK order, the failing branch first)."""
    task, world = env(cell, "")
    pairs = ik_pairs(cell, task, world)
    c = SkillContext(cell, task, world, 0, np.random.default_rng(0))
    calls: list[JointState] = []

    def ways(up: JointState) -> tuple[lookahead.WayOn, ...]:
        calls.append(up)
        return () if len(calls) == 1 else (lookahead.WayOn(up, 0.0),)

    kept = lookahead.rank_branches(cell.arms["panda"], "panda", pairs, c, ways)
    assert len(calls) >= 2  # this parcel's pick has more than one branch in the window
    # the quickest branch: the pair whose contact state its lift leaves from (the lift is 3 cm long)
    quickest = min(range(len(pairs)), key=lambda k: float(np.linalg.norm(pairs[k][1] - calls[0].q)))
    assert kept
    assert all(not np.array_equal(pre, pairs[quickest][0]) for pre, _ in kept)


def test_a_pick_before_a_landing_toss_offers_its_ik_pairs_as_before(cell):
    """A toss without objective: cycle tells no release states: the pick's candidates are those of its IK alone,
    and nothing is planned ahead."""
    task, world = env(cell, "")
    before = len(toss_ahead._kept)
    pick = PickSkill().plan(task.steps[0], SkillContext(cell, task, world, 0, np.random.default_rng(0)))
    assert [(p.q.tolist(), k.q.tolist()) for p, k in zip(pick.via_points[0].candidates,
                                                          pick.via_points[1].candidates, strict=True)] == \
        [(p.tolist(), k.tolist()) for p, k in ik_pairs(cell, task, world)]
    assert len(toss_ahead._kept) == before


def test_a_pick_before_a_cycle_toss_chooses_its_branch_with_the_toss_planned_from_it(cell, monkeypatch):
    task, world = env(cell, ", objective: cycle")
    pairs = ik_pairs(cell, task, world)
    ctx = SkillContext(cell, task, world, 0, np.random.default_rng(0))
    asked: list[TossSkill] = []  # held, so that no two live instances share an id
    ways_on = TossSkill.ways_on

    def counted(self, step, c):
        asked.append(self)
        return ways_on(self, step, c)

    monkeypatch.setattr(TossSkill, "ways_on", counted)
    pick = PickSkill().plan(task.steps[0], ctx)
    assert len({id(t) for t in asked}) == len(asked) >= 2  # every branch asks a toss instance of its own
    chosen = pick.via_points[0].candidates
    assert 1 <= len(chosen) < len(pairs)
    for s in chosen:  # a subset of the IK pairs
        assert any(np.array_equal(s.q, p) for p, _ in pairs)
    # the toss in the world of a candidate's lift is the plan the pick scored it with, not solved again
    lift = pick.via_points[2].candidates[0]
    toss_ctx = SkillContext(cell, task, lifted(cell, world, pick, lift), 1, np.random.default_rng(7))
    kept = toss_ahead.planned_ahead(task.steps[1], toss_ctx)
    assert kept is not None
    assert TossSkill().plan(task.steps[1], toss_ctx) is kept
    assert kept.via_points[0].event == "release" and all(np.any(c.qd != 0) for c in kept.via_points[0].candidates)
    moved = JointState(lift.q + 1e-6, lift.qd)  # another world: planned afresh
    assert toss_ahead.planned_ahead(task.steps[1], replace(toss_ctx, world=lifted(cell, world, pick, moved))) is None
    other = parse_taskfile(TASK.format(extra=", objective: cycle"))  # another task object with the same steps
    assert toss_ahead.planned_ahead(other.steps[1], replace(toss_ctx, task=other)) is None


def test_same_world_compares_every_arm_and_object_state():
    q = np.array([0.1, -0.2, 0.3, -2.0, 0.0, 1.8, 0.7])
    obj = ObjectState("p", Pose(np.array([0.4, 0.0, 0.2])), ("panda",), {"panda": np.eye(4)}, resting=False)
    a = WorldState(0.0, {"panda": JointState(q, np.ones(7))}, {"p": obj})
    assert toss_ahead.same_world(a, replace(a, time=3.0))  # the time aside
    assert toss_ahead.same_world(a, replace(a, robots={"panda": JointState(q + 1e-12, np.ones(7))}))
    assert not toss_ahead.same_world(a, replace(a, robots={"panda": JointState(q, np.ones(7) + 1e-6)}))
    assert not toss_ahead.same_world(a, replace(a, objects={"p": replace(obj, pose=Pose(np.array([0.4, 0.0, 0.21])))}))
    assert not toss_ahead.same_world(a, replace(a, objects={"p": replace(obj, held_by=())}))
    T = np.eye(4)
    T[2, 3] = 0.03
    assert not toss_ahead.same_world(a, replace(a, objects={"p": replace(obj, tool_T_object={"panda": T})}))
    assert not toss_ahead.same_world(a, replace(a, objects={}))



def test_a_plan_leaves_no_toss_planned_ahead_behind(cell, monkeypatch):
    """The sequencer's own toss step is the plan the pick scored its branch with (one hit), and the kept plans
    serve the plan that made them: a later plan in the process never sees them."""
    from impactctl.sequencer import Sequencer

    hits: list[bool] = []
    planned_ahead = toss_ahead.planned_ahead

    def counted(step, c):
        kept = planned_ahead(step, c)
        hits.append(kept is not None)
        return kept

    monkeypatch.setattr(toss_ahead, "planned_ahead", counted)
    task = parse_taskfile(TASK.format(extra=", objective: cycle"))
    plan = Sequencer(task, cell, 0).plan()
    assert [r.skill for r in plan.steps] == ["pick", "toss"]
    assert hits[-1] is True  # the sequencer's plan of the toss: the kept one
    assert len(toss_ahead._kept) == 0
