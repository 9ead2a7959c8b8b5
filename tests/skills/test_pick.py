"""The pick skill on the single-arm panda cell."""

import numpy as np
import pytest

from impactctl.errors import InfeasibleSkill
from impactctl.robot import load_robot
from impactctl.sequencer import initial_world
from impactctl.skills.approach import SHARE
from impactctl.skills.base import SkillContext
from impactctl.skills.geometry import se3_to_matrix
from impactctl.skills.pick import PickSkill, suction_grasp
from impactctl.taskfile import parse_taskfile

TASK = """
cell: panda
objects:
  parcel: {size: [0.2, 0.15, 0.1], mass: 0.5, pose: {position: [0.5, 0.1, 0.05], rpy: [0.0, 0.0, 0.4]}}
steps:
  - {skill: pick, robot: panda, object: parcel}
  - {skill: move, robot: panda, pose: {position: [0.4, -0.2, 0.4], rpy: [3.14159, 0.0, 0.3]}}
  - {skill: move, robot: panda, q: [0.1, -0.5, 0.0, -2.0, 0.0, 1.6, 0.7], qd: [0.5, 0, 0, 0, 0, 0, 0]}
"""


@pytest.fixture(scope="module")
def env():
    cell = load_robot("panda")
    task = parse_taskfile(TASK)
    return cell, task, initial_world(task, cell)


def ctx(env, i, seed=0):
    cell, task, world = env
    return SkillContext(cell, task, world, i, np.random.default_rng(seed))


def test_pick_reaches_the_top_face_and_attaches(env):
    cell, task, world = env
    plan = PickSkill().plan(task.steps[0], ctx(env, 0))
    pre, contact, lift = plan.via_points
    assert (pre.event, contact.event, lift.event) == (None, "attach", None)
    arm = cell.arms["panda"]
    T_obj = world.objects["parcel"].pose.as_matrix()
    top = T_obj[:3, 3] + [0.0, 0.0, 0.05]
    G = plan.objects_after["parcel"].tool_T_object["panda"]
    for c in contact.candidates:
        T = arm.fk(c.q)
        np.testing.assert_allclose(T.translation, top, atol=1e-6)  # tool point on the top face centre
        np.testing.assert_allclose(T.rotation[:, 2], [0.0, 0.0, -1.0], atol=1e-6)  # pointing down
        np.testing.assert_allclose(se3_to_matrix(T) @ G, T_obj, atol=1e-6)
        np.testing.assert_allclose(c.qd, 0.0)
    for c in pre.candidates + lift.candidates:
        np.testing.assert_allclose(arm.fk(c.q).translation, top + [0.0, 0.0, 0.10], atol=1e-6)
    after = plan.objects_after["parcel"]
    assert after.held_by == ("panda",) and not after.resting
    assert plan.retreat == {"panda": None}


def test_suction_grasp_matches_a_pick_of_an_aligned_object():
    G = suction_grasp([0.2, 0.15, 0.1])
    np.testing.assert_allclose(G[:3, 3], [0.0, 0.0, 0.05])
    np.testing.assert_allclose(G[:3, :3] @ [0.0, 0.0, 1.0], [0.0, 0.0, -1.0])  # object up = tool backwards
    with pytest.raises(InfeasibleSkill):
        suction_grasp([0.2, 0.0, 0.1])


def test_a_pick_whose_every_pre_grasp_collides_is_refused_naming_the_collision():
    """Fidelity pick_toss: a container's floor over the approach made every pre-grasp state collide; the
    planner failed (GOAL_INVALID, exit 1). The skill now offers only collision-free pre-grasps (the
    planner's world) and refuses naming what collides when none is left."""
    from impactctl.sequencer import Sequencer

    task = parse_taskfile("""
cell: panda
objects:
  p: {size: [0.08, 0.08, 0.06], mass: 0.3, pose: {position: [0.45, 0.0, 0.03]}}
fixtures:
  table: {kind: box, size: [0.40, 0.60, 0.02], pose: {position: [0.5, 0.0, -0.01]}}
  shelf: {kind: box, size: [0.40, 0.40, 0.02], pose: {position: [0.45, 0.0, 0.16]}}
steps:
  - {skill: pick, robot: panda, object: p}
""")
    with pytest.raises(InfeasibleSkill) as exc:
        Sequencer(task, load_robot("panda"), 0).plan()
    assert exc.value.exit_code == 2
    assert "every pre-grasp state above p collides" in str(exc.value) and "shelf" in str(exc.value)


def test_the_pick_passes_its_pre_grasp_moving_down_and_its_lift_moving_up(env):
    """The paper's via-points with velocities, chained non-stop: only the contact is a stop."""
    cell, task, _ = env
    arm = cell.arms["panda"]
    plan = PickSkill().plan(task.steps[0], ctx(env, 0))
    pre, contact, lift = plan.via_points
    a_plan = task.planner.acceleration_fraction * arm.limits.a_max
    for p, c, up in zip(pre.candidates, contact.candidates, lift.candidates, strict=True):
        dq = c.q - p.q
        assert np.all(np.abs(p.qd) > 0) and np.allclose(np.cross(p.qd[:3], dq[:3]), 0.0, atol=1e-9)
        v_down, v_up = arm.twist(p.q, p.qd)[:3], arm.twist(up.q, up.qd)[:3]
        # down onto the face and up from it, along the joint-space chord of the 10 cm approach (the leg a stop
        # at the pre-grasp ran along too): measured 7-9.5 deg off the tool axis (0.12-0.17 of the speed)
        assert v_down[2] < -0.1 and np.linalg.norm(v_down[:2]) < 0.2 * abs(v_down[2])
        assert v_up[2] > 0.1 and np.linalg.norm(v_up[:2]) < 0.2 * v_up[2]
        stop = p.qd**2 / (2 * SHARE * a_plan)  # every joint stops within its share of the descent
        assert np.all(stop <= np.abs(dq) + 1e-12) and np.isclose(np.max(stop / np.abs(dq)), 1.0) or \
            np.max(np.abs(p.qd) / arm.limits.v_max) <= SHARE + 1e-9


def test_a_pick_whose_arm_stays_idle_next_ends_at_rest():
    task = parse_taskfile(TASK.split("  - {skill: move")[0])  # the pick alone: the last step
    cell = load_robot("panda")
    plan = PickSkill().plan(task.steps[0], SkillContext(cell, task, initial_world(task, cell), 0,
                                                        np.random.default_rng(0)))
    assert all(np.all(c.qd == 0.0) for c in plan.via_points[2].candidates)


def test_the_planned_descent_and_lift_run_straight_along_the_face_normal(env):
    """The legs between the moving pre-grasp / lift and the contact at rest: the tool stays on the vertical
    through the contact (measured 3.0 mm off over the default 10 cm approach, the joint-space chord; 0.2-0.4 mm
    over 3 cm) and never below the face (no overshoot into the parcel)."""
    from impactctl.sequencer import plan_task

    cell, task, _ = env
    plan = plan_task(task, cell, seed=0)
    arm = cell.arms["panda"]
    legs = [p for p in plan.pieces["panda"] if p.step_index == 0 and p.phase in ("attach", "lift")]
    assert len(legs) == 2
    contact = arm.fk(legs[0].trajectory.end_state.q).translation
    for leg in legs:
        ts = np.linspace(0.0, leg.trajectory.duration, 80)
        path = np.array([arm.fk(leg.trajectory.at_time(t)[0]).translation for t in ts]) - contact
        assert np.max(np.linalg.norm(path[:, :2], axis=1)) < 4e-3
        assert np.min(path[:, 2]) > -1e-6
