"""The arm flows on after a one-arm release (Sequencer._flow_on) and objective: cycle estimates that way on."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from impactctl.pipeline import plan_file
from impactctl.robot import load_robot
from impactctl.sequencer import initial_world
from impactctl.skills.base import SkillContext
from impactctl.skills.pick import PickSkill
from impactctl.skills.toss_cycle import cycle_estimate, next_goals
from impactctl.taskfile import parse_taskfile
from impactctl.types import JointState

TASKS = Path(__file__).resolve().parents[2] / "tasks"

PICK_TOSS = """
cell: panda
objects:
  a: {size: [0.08, 0.06, 0.05], mass: 0.3, pose: {position: [0.45, -0.1, 0.025]}}
  b: {size: [0.08, 0.06, 0.05], mass: 0.3, pose: {position: [0.45, 0.1, 0.025]}}
fixtures:
  table: {kind: box, size: [0.40, 0.60, 0.02], pose: {position: [0.50, 0.0, -0.01]}}
steps:
  - {skill: pick, robot: panda, object: a, approach_height: 0.03}
  - {skill: toss, robot: panda, object: a, target: {position: [0.05, 0.70, 0.12]}}
  - {skill: pick, robot: panda, object: b, approach_height: 0.03}
  - {skill: move, robot: panda, q: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]}
"""


@pytest.fixture(scope="module")
def cell():
    return load_robot("panda")


def test_the_step_after_a_toss_flows_on_from_the_moving_release():
    """tasks/toss.yaml: the first two tosses are followed by a pick of the same arm; at least one of them ends
    at (or within 100 ms after) its release, moving, and the next step starts there, where the plan is
    continuous; the released parcel's flight is never met (checked by the skill, refused legs fall back)."""
    plan = plan_file(TASKS / "toss.yaml", seed=0).plan
    assert plan is not None
    pieces = plan.pieces["panda"]
    flowed = 0
    for step in plan.steps:
        if step.skill != "toss" or step.index + 1 >= len(plan.steps):
            continue
        nxt = plan.steps[step.index + 1]
        assert nxt.t_start_s == pytest.approx(step.t_end_s, abs=1e-12)
        release = next(v for v in step.via_points if v.event == "release")
        first = next(p for p in pieces if p.step_index == nxt.index)
        if np.any(np.abs(first.trajectory.start_state.qd) > 1e-9):  # flowed on
            flowed += 1
            assert step.t_end_s - release.time_s <= 0.1 + 1e-9
            assert "landing_dispersion_m_per_s" in step.prediction  # recomputed with the motion that follows
    assert flowed >= 1
    for a, b in zip(pieces[:-1], pieces[1:], strict=True):  # contiguous, continuous in q and qd
        assert b.t0_s == pytest.approx(a.t0_s + a.trajectory.duration, abs=1e-9)
        np.testing.assert_allclose(a.trajectory.end_state.q, b.trajectory.start_state.q, atol=1e-6)
        np.testing.assert_allclose(a.trajectory.end_state.qd, b.trajectory.start_state.qd, atol=1e-6)


def test_a_pick_s_first_goals_are_its_pre_grasp_configurations_above_the_object(cell):
    task = parse_taskfile(PICK_TOSS)
    world = initial_world(task, cell)
    ctx = SkillContext(cell, task, world, 2, np.random.default_rng(0))
    goals = PickSkill().first_goals(task.steps[2], ctx)
    assert goals
    arm = cell.arms["panda"]
    for q in goals:
        M = arm.fk(q)
        np.testing.assert_allclose(M.translation, [0.45, 0.1, 0.05 + 0.03], atol=1e-3)
        assert M.rotation[2, 2] < -0.999  # the tool axis points down onto the top face
    # the toss before it (step 1) looks ahead to them; a move's goal is its q
    ahead = next_goals(replace(ctx, step_index=1), "panda")
    assert ahead and all(np.allclose(arm.fk(q).translation, [0.45, 0.1, 0.08], atol=1e-3) for q in ahead)
    move_goals = next_goals(replace(ctx, step_index=2), "panda")
    np.testing.assert_allclose(move_goals[0], task.steps[3].q)


def test_a_refused_way_on_is_estimated_with_the_braking_leg_first(cell):
    lim = cell.limits(["panda"])
    start = JointState(np.array(cell.arms["panda"].home, dtype=float))
    release = JointState(start.q + 0.4, np.array([0.8, -0.8, 0.8, -0.8, 0.8, -0.8, 0.8]))  # some back already
    flowing = cycle_estimate(start, release, lim)
    assert cycle_estimate(start, release, lim, clear=lambda leg: True) == pytest.approx(flowing)
    assert cycle_estimate(start, release, lim, clear=lambda leg: False) > flowing
    assert cycle_estimate(start, release, lim, goals=(release.q,)) < flowing  # the way on ends near the release
