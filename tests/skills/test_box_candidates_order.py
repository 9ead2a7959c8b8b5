"""The box skill's candidates judged in the plan's order (box_candidates): the same candidates kept as judging
every one, with less work — the sticking approaches' linear programs only where no approach along v_M+ holds
the pivot, the post-impact legs and run-ups only until the plan has the candidates it keeps."""

import numpy as np
import pytest

from impactctl.robot import load_robot
from impactctl.sequencer import initial_world
from impactctl.skills import box_candidates, box_slots
from impactctl.skills.base import SkillContext
from impactctl.skills.box import search_impacts
from impactctl.skills.box_candidates import rank
from impactctl.taskfile import parse_taskfile

TALL = """
cell: panda
objects:
  parcel: {size: [0.12, 0.20, 0.20], mass: 0.40, friction: 0.6, restitution: 0.1, pose: {position: [0.62, 0.0, 0.10]}}
fixtures:
  table: {kind: box, size: [0.50, 0.60, 0.02], pose: {position: [0.60, 0.0, -0.01]}}
steps:
  - {skill: box, robot: panda, object: parcel, push_direction: [1.0, 0.0]}
planner: {ik_solutions: IK}
"""

#: Fidelity box_table seed 0 #3: pushed at a stated 0.66 of its height, no approach along v_M+ at that height
#: holds the pivot with a clear run-up; the sticking approaches do.
LOW_HIT = """
cell: panda
objects:
  p: {size: [0.116, 0.269, 0.169], mass: 0.829, friction: 1.0, restitution: 0.09,
      pose: {position: [0.616, 0.076, 0.0845], rpy: [0.0, 0.0, -0.06]}}
fixtures:
  table: {kind: box, size: [0.8, 1.4, 0.02], pose: {position: [0.65, 0.0, -0.01]}}
steps:
  - {skill: box, robot: panda, object: p, push_direction: [0.998, -0.06], impact_height_ratio: 0.66}
planner: {ik_solutions: IK}
"""


@pytest.fixture(scope="module")
def cell():
    return load_robot("panda")


@pytest.fixture
def counted(monkeypatch):
    """Calls of the sticking approach's linear program and of the judging of a candidate."""
    calls = {"lp": 0, "judged": 0}
    lp, judged = box_slots.sticking_approach, box_candidates.judged

    def count_lp(*args, **kwargs):
        calls["lp"] += 1
        return lp(*args, **kwargs)

    def count_judged(*args, **kwargs):
        calls["judged"] += 1
        return judged(*args, **kwargs)

    monkeypatch.setattr(box_slots, "sticking_approach", count_lp)
    monkeypatch.setattr(box_candidates, "judged", count_judged)
    return calls


def kept(text, ik, cell):
    """The search's candidates with ``planner.ik_solutions`` = ``ik``, in the plan's order, the first ``ik``
    (what BoxSkill.plan keeps of a tier with clear run-ups), and the search."""
    task = parse_taskfile(text.replace("IK", str(ik)))
    ctx = SkillContext(cell, task, initial_world(task, cell), 0, np.random.default_rng(0))
    found = search_impacts(task.steps[0], ctx)
    assert found.candidates and all(c.clear_run_up for c in found.candidates)
    q_now = ctx.world.robots["panda"].q
    return sorted(found.candidates, key=lambda c: rank(c, q_now))[:4], found


def same(a, b):
    assert len(a) == len(b) == 4
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x.state.q, y.state.q)
        np.testing.assert_array_equal(x.state.qd, y.state.qd)
        np.testing.assert_array_equal(x.impulse, y.impulse)
        assert x.speed_factor == y.speed_factor and x.run_up == y.run_up


def test_holding_approaches_along_v_M_need_no_linear_program_and_keep_the_plans_candidates(cell, counted):
    """With 4 kept of a tier: no sticking approach solved, fewer candidates judged than with all 64 asked for
    (every candidate judged), and the 4 the plan keeps the same (the IK solutions are the same: one seed)."""
    mine, found = kept(TALL, 4, cell)
    assert counted["lp"] == 0
    judged_4 = counted["judged"]
    everything, found_all = kept(TALL, 64, cell)
    assert counted["lp"] == 0
    assert len(found_all.candidates) > len(found.candidates) >= 4
    assert judged_4 < counted["judged"] - judged_4
    same(mine, everything)


def test_sticking_approaches_are_judged_in_the_plans_order_where_none_along_v_M_holds(cell, counted):
    mine, found = kept(LOW_HIT, 4, cell)
    assert counted["lp"] > 0  # the along-v_M+ tier is empty: every slot's linear program is solved
    lps, judged_4 = counted["lp"], counted["judged"]
    everything, found_all = kept(LOW_HIT, 64, cell)
    assert counted["lp"] - lps == lps  # the same slots (the same IK solutions) either way
    assert len(found_all.candidates) > len(found.candidates)
    assert judged_4 < counted["judged"] - judged_4
    same(mine, everything)
