"""A pick tells the pre-grasp states its plan offers whatever its random restarts find, and a toss with
``objective: cycle`` estimates the way back with them (PickSkill.offered_first_states, toss_cycle.offered_after).
The pick here is followed by a landing toss: before a cycle toss the pick ranks its branches by the way through
that toss and may cut them (tests/skills/test_pick_toss_ahead.py)."""

from dataclasses import replace

import numpy as np
import pytest

from impactctl.planning.braking import braking_trajectory
from impactctl.robot import load_robot
from impactctl.sequencer import initial_world
from impactctl.skills.base import SkillContext, WorldState
from impactctl.skills.pick import PickSkill
from impactctl.skills.toss_cycle import offered_after
from impactctl.taskfile import parse_taskfile
from impactctl.types import JointState

TASK = """
cell: panda
objects:
  parcel: {size: [0.08, 0.06, 0.05], mass: 0.3, held_by: panda}
  next: {size: [0.08, 0.06, 0.05], mass: 0.3, pose: {position: [0.45, 0.1, 0.025]}}
fixtures:
  table: {kind: box, size: [0.40, 0.80, 0.02], pose: {position: [0.50, 0.0, -0.01]}}
steps:
  - {skill: toss, robot: panda, object: parcel, target: {position: [0.06, 0.72, 0.12]}, objective: cycle}
  - {skill: pick, robot: panda, object: next, approach_height: 0.03}
  - {skill: toss, robot: panda, object: next, target: {position: [0.06, -0.72, 0.12]}}
  - {skill: move, robot: panda, q: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]}
"""


@pytest.fixture(scope="module")
def env():
    cell = load_robot("panda")
    task = parse_taskfile(TASK)
    return cell, task, initial_world(task, cell)


def at(world: WorldState, q: np.ndarray) -> WorldState:
    return replace(world, robots={**world.robots, "panda": JointState(q)})


@pytest.mark.parametrize("q", [np.array([0.9, -0.3, 0.4, -2.0, 0.2, 2.0, 0.8]),
                               np.array([-0.6, 0.1, -0.3, -1.9, -0.1, 2.3, 0.5])])
def test_the_offered_states_are_among_the_plans_candidates_whatever_the_generator(env, q):
    cell, task, world = env
    step = task.steps[1]
    offered = PickSkill().offered_first_states(step, SkillContext(cell, task, at(world, q), 1,
                                                                  np.random.default_rng(5)))
    assert offered
    for seed in (0, 1, 2):  # other random restarts: the offered states are still offered
        plan = PickSkill().plan(step, SkillContext(cell, task, at(world, q), 1, np.random.default_rng(seed)))
        candidates = plan.via_points[0].candidates
        for s in offered:
            assert min(max(np.abs(c.q - s.q).max(), np.abs(c.qd - s.qd).max()) for c in candidates) < 1e-9


def test_the_toss_asks_for_them_where_the_arm_stops_braking_from_the_release(env):
    cell, task, world = env
    limits = cell.limits(["panda"])
    limits = replace(limits, a_max=task.planner.acceleration_fraction * limits.a_max)
    release = JointState(np.array([0.5, -0.5, 0.5, -1.9, 0.3, 1.9, 0.8]),
                         np.array([1.2, -0.8, 1.0, -0.5, 1.5, -0.9, 1.2]))
    ctx = SkillContext(cell, task, world, 0, np.random.default_rng(0))
    offered = offered_after(ctx, "panda", limits)
    assert offered is not None
    rest = braking_trajectory(release, limits.a_max).end_state.q
    expected = PickSkill().offered_first_states(task.steps[1], SkillContext(cell, task, at(world, rest), 1,
                                                                            np.random.default_rng(0)))
    got = offered(release)
    assert len(got) == len(expected) > 0
    for a, b in zip(got, expected, strict=True):
        np.testing.assert_allclose(a.q, b.q, atol=1e-12)
        np.testing.assert_allclose(a.qd, b.qd, atol=1e-12)
    assert offered_after(replace(ctx, step_index=1), "panda", limits) is None  # a toss offers none
