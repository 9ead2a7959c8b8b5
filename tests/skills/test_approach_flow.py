"""A step's first leg after a one-arm release: the skill is told the sequencer flows it on from the moving
release (impactctl.skills.approach.FlowStart, first_leg_time), and the pick's look-ahead scores its approach so."""

from dataclasses import replace

import numpy as np
import pytest

from impactctl.planning.braking import braking_trajectory
from impactctl.robot import load_robot
from impactctl.sequencer import FLOW_BRAKE_S, FlowOn, initial_world
from impactctl.skills import lookahead
from impactctl.skills.approach import FlowStart, first_leg_time, planning_accelerations, planning_limits
from impactctl.skills.base import SkillContext, WorldState
from impactctl.steering.dimit import steer
from impactctl.steering.trajectory import Trajectory
from impactctl.taskfile import parse_taskfile
from impactctl.types import JointState

TASK = """
cell: panda
objects:
  parcel: {size: [0.08, 0.06, 0.05], mass: 0.3, pose: {position: [0.45, 0.1, 0.025]}}
steps:
  - {skill: pick, robot: panda, object: parcel, approach_height: 0.03}
"""


@pytest.fixture(scope="module")
def setup():
    cell = load_robot("panda")
    task = parse_taskfile(TASK)
    arm = cell.arms["panda"]
    # a release swinging the arm away to its left: joint 1 turning at 1.6 rad/s, joint 2 rising
    release = JointState(np.array([1.0, 0.2, 0.0, -1.8, 0.0, 2.0, 0.8]),
                         np.array([1.6, -0.8, 0.3, 0.5, 0.0, -0.4, 0.0]))
    limits = replace(cell.limits(["panda"]), a_max=task.planner.acceleration_fraction * arm.limits.a_max)
    brake = braking_trajectory(release, limits.a_max)
    world = initial_world(task, cell)
    rest = WorldState(1.0, {"panda": JointState(brake.end_state.q)}, world.objects)
    return cell, task, rest, release, brake, limits


def ctx(setup, check=lambda leg: None, step_index=0):
    cell, task, rest, _, brake, _ = setup
    flow = FlowStart(step_index, "panda", brake, tuple(b for b in FLOW_BRAKE_S if b < brake.duration), check)
    return SkillContext(cell, task, rest, 0, np.random.default_rng(0), flow_start=flow)


def leg_s(a: JointState, b: JointState, limits) -> float:
    seg = steer(a, b, limits, check_position_limits=False)
    assert seg is not None
    return float(seg.duration)


#: a goal further along the swing (the way on through the release) and one back the way the arm came (the
#: braking leg, 0.12 s, takes the arm 0.09 rad further on in joint 1)
AHEAD = JointState(np.array([1.9, -0.2, 0.2, -1.5, 0.0, 1.8, 0.8]))
BACK = JointState(np.array([-0.3, 0.5, 0.0, -2.2, 0.0, 2.5, 0.8]))


def test_without_a_flow_the_first_leg_starts_at_the_world_state(setup):
    cell, task, rest, _, _, limits = setup
    plain = SkillContext(cell, task, rest, 0, np.random.default_rng(0))
    for goal in (AHEAD, BACK):
        assert first_leg_time(plain, "panda", goal, limits) == leg_s(rest.robots["panda"], goal, limits)


def test_the_first_leg_flows_on_from_the_release_as_the_sequencer_plans_it(setup):
    _, _, rest, release, brake, limits = setup
    c = ctx(setup)
    offsets = c.flow_start.brake_s
    assert offsets[0] == 0.0 and len(offsets) >= 2
    for goal in (AHEAD, BACK):
        flowing = min(b + leg_s(brake.state_at(b), goal, limits) for b in offsets)
        stopped = brake.duration + leg_s(rest.robots["panda"], goal, limits)
        want = min(flowing, stopped) - brake.duration  # measured from the braking leg's end (the world's time)
        assert first_leg_time(c, "panda", goal, limits) == pytest.approx(want, abs=1e-12)
    # on along the swing, flowing through the release is quicker than braking first; back against it, it is not
    assert first_leg_time(c, "panda", AHEAD, limits) < leg_s(rest.robots["panda"], AHEAD, limits) - 0.1
    assert first_leg_time(c, "panda", BACK, limits) == pytest.approx(leg_s(rest.robots["panda"], BACK, limits),
                                                                     abs=1e-12)


def test_a_flow_the_release_check_refuses_starts_from_rest(setup):
    _, _, rest, _, _, limits = setup
    checked: list[float] = []

    def refuse(leg: Trajectory) -> str:
        checked.append(leg.duration)
        return "the hand meets the flying parcel"

    c = ctx(setup, refuse)
    assert first_leg_time(c, "panda", AHEAD, limits) == leg_s(rest.robots["panda"], AHEAD, limits)
    assert checked  # the flowing legs were asked for, and refused


def test_a_flow_told_for_another_step_or_arm_is_ignored(setup):
    _, _, rest, _, _, limits = setup
    at_rest = leg_s(rest.robots["panda"], AHEAD, limits)
    assert first_leg_time(ctx(setup, step_index=1), "panda", AHEAD, limits) == at_rest
    other = replace(ctx(setup), flow_start=replace(ctx(setup).flow_start, arm="left"))
    assert first_leg_time(other, "panda", AHEAD, limits) == at_rest


def test_the_look_ahead_scores_the_approach_from_the_flow(setup):
    cell, task, rest, _, _, limits = setup
    arm = cell.arms["panda"]
    c = ctx(setup)
    plain = SkillContext(cell, task, rest, 0, np.random.default_rng(0))
    pre, contact = AHEAD.q, AHEAD.q + np.array([0.0, 0.02, 0.0, 0.03, 0.0, 0.01, 0.0])
    a = planning_accelerations(arm, c)
    flowed, up = lookahead._through(arm, "panda", pre, contact, c, a)
    still, _ = lookahead._through(arm, "panda", pre, contact, plain, a)
    down = JointState(pre, lookahead.chord_velocity(arm, pre, contact, a))
    gain = leg_s(rest.robots["panda"], down, limits) - first_leg_time(c, "panda", down, planning_limits(c, ["panda"]))
    assert gain > 0.05
    assert flowed == pytest.approx(still - gain, abs=1e-12)


def test_the_sequencer_tells_the_step_after_a_release_its_flow(setup):
    _, _, _, release, brake, _ = setup
    flow = FlowOn(3, ("panda",), 2.0, brake, lambda leg: None, Trajectory.concat(brake), {}, None)
    told = flow.start(4)
    assert (told.step_index, told.arm, told.brake) == (4, "panda", brake)
    assert told.brake_s == tuple(b for b in FLOW_BRAKE_S if b < brake.duration)
    assert told.check is flow.check
