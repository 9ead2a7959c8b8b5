"""Pick and place choose their IK branch by the way on to the next step (impactctl.skills.lookahead)."""

from dataclasses import replace

import numpy as np
import pytest

from impactctl.errors import InfeasibleSkill
from impactctl.robot import load_robot
from impactctl.sequencer import initial_world
from impactctl.skills import lookahead
from impactctl.skills.approach import chord_velocity, planning_accelerations
from impactctl.skills.base import SkillContext
from impactctl.skills.pick import PickSkill
from impactctl.skills.place import PlaceSkill
from impactctl.taskfile import parse_taskfile
from impactctl.types import JointState

TASK = """
cell: panda
objects:
  parcel: {size: [0.08, 0.06, 0.05], mass: 0.3, pose: {position: [0.45, 0.1, 0.025]}}
fixtures:
  table: {kind: box, size: [0.40, 0.80, 0.02], pose: {position: [0.50, 0.0, -0.01]}}
  bin: {kind: container, size: [0.44, 0.44, 0.12], wall: 0.01, pose: {position: [0.06, 0.72, 0.06]}}
steps:
  - {skill: pick, robot: panda, object: parcel, approach_height: 0.03}
  - {skill: place, robot: panda, object: parcel, target: {position: [0.06, 0.72, 0.035]}, approach_height: 0.03}
  - {skill: pick, robot: panda, object: parcel, approach_height: 0.03}
  - {skill: toss, robot: panda, object: parcel, target: {position: [0.06, 0.72, 0.12]}, objective: cycle}
"""


@pytest.fixture(scope="module")
def env():
    cell = load_robot("panda")
    task = parse_taskfile(TASK)
    return cell, task, initial_world(task, cell)


def ctx(env, i, seed=0, **kw):
    cell, task, world = env
    return SkillContext(cell, task, world, i, np.random.default_rng(seed), **kw)


def scores(arm, c, pairs, ahead):
    """The module doc's score of each pair, computed here from its terms."""
    a = planning_accelerations(arm, c)
    start = c.world.robots["panda"]
    out = []
    for pre, contact in pairs:
        down = JointState(pre, chord_velocity(arm, pre, contact, a))
        up = JointState(pre, chord_velocity(arm, contact, pre, a, at_start=False))
        legs = [(start, down), (down, JointState(contact)), (JointState(contact), up)]
        out.append(sum(lookahead._time(x, y, c, "panda") for x, y in legs)
                   + min(lookahead._time(up, s, c, "panda") for s in ahead))
    return out


def pick_pairs(env, c):
    cell, task, world = env
    arm = cell.arms["panda"]
    plan = PickSkill().plan(task.steps[2], replace(c, step_index=3))  # the last step: nothing ahead, all pairs
    return arm, [(p.q, k.q) for p, k in zip(plan.via_points[0].candidates, plan.via_points[1].candidates,
                                            strict=True)]


def test_pairs_are_ranked_by_the_way_on_and_cut_at_the_slack(env):
    c = ctx(env, 0)
    arm, pairs = pick_pairs(env, c)
    assert len(pairs) >= 3
    ahead = (JointState(pairs[-1][0]), JointState(pairs[-2][0]))  # the next step goes to the last branches
    ranked = lookahead.rank_pairs(arm, "panda", pairs, c, ahead)
    s = scores(arm, c, pairs, ahead)
    best = min(s)
    want = sorted((k for k in range(len(pairs)) if s[k] <= best * (1 + lookahead.WAY_ON_SLACK)), key=lambda k: s[k])
    assert [id(p[0]) for p in ranked] == [id(pairs[k][0]) for k in want]
    assert len(ranked) < len(pairs)  # a branch far from where the next step goes is no candidate
    assert lookahead.rank_pairs(arm, "panda", pairs, c, ()) == pairs  # nothing ahead: the order kept


def test_a_pick_before_a_place_looks_at_the_pre_place(env):
    c = ctx(env, 0)
    states = lookahead.next_states(c, "panda", c.world)
    assert states == ()  # the parcel is not held yet in the world of the pick's start: the place tells nothing
    plan = PickSkill().plan(env[1].steps[0], c)
    after = replace(c.world, objects=plan.objects_after)
    ahead = lookahead.next_states(c, "panda", after)
    assert ahead and all(np.any(s.qd != 0.0) for s in ahead)  # the moving pre-place states
    arm = env[0].arms["panda"]
    for s in ahead:
        assert arm.twist(s.q, s.qd)[2] < -0.1  # passed moving down into the container


def test_a_toss_tells_no_first_states_of_its_own(env):
    """A toss's first states depend on where the pick leaves the arm: it tells them per branch (lookahead.WaysOn,
    tests/skills/test_pick_toss_ahead.py), not as FirstStates of one world."""
    cell, task, world = env
    pick = PickSkill().plan(task.steps[0], ctx(env, 0))
    held = replace(world, objects=pick.objects_after)
    assert lookahead.next_states(ctx(env, 2), "panda", held) == ()


class WallAlongX:
    """A checker whose 'wall' blocks every state with the tool's x-axis along world ±x (the first quarter turn)."""

    def __init__(self, arm, blocked_turns):
        self.arm, self.blocked = arm, blocked_turns

    def _blocked(self, q):
        x = np.asarray(self.arm.fk(q).rotation)[:, 0]
        return any(abs(x @ d) > 0.99 for d in self.blocked)

    def is_valid(self, q):
        return not self._blocked(q)

    def first_collision(self, q):
        return "panda_hand vs wall" if self._blocked(q) else None


def test_a_place_whose_hand_collides_takes_the_next_quarter_turn(env):
    cell, task, world = env
    arm = cell.arms["panda"]
    pick = PickSkill().plan(task.steps[0], ctx(env, 0))
    held = replace(world, robots={"panda": pick.via_points[2].candidates[0]}, objects=pick.objects_after)
    free = PlaceSkill().plan(task.steps[1], SkillContext(cell, task, held, 1, np.random.default_rng(0)))
    x_free = np.asarray(arm.fk(free.via_points[1].candidates[0].q).rotation)[:, 0]
    c = SkillContext(cell, task, held, 1, np.random.default_rng(0), checker=lambda: WallAlongX(arm, [x_free]))
    turned = PlaceSkill().plan(task.steps[1], c)
    for r in turned.via_points[1].candidates:
        assert abs(np.asarray(arm.fk(r.q).rotation)[:, 0] @ x_free) < 0.01  # a quarter turn further
    every = [x_free, np.cross([0.0, 0.0, 1.0], x_free)]
    c = SkillContext(cell, task, held, 1, np.random.default_rng(0), checker=lambda: WallAlongX(arm, every))
    with pytest.raises(InfeasibleSkill, match="collides: panda_hand vs wall"):
        PlaceSkill().plan(task.steps[1], c)
