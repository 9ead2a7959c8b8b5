"""The pick skill on the single-arm panda cell."""

import numpy as np
import pytest

from impactctl.errors import InfeasibleSkill
from impactctl.robot import load_robot
from impactctl.sequencer import initial_world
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
