"""The move skill on the single-arm panda cell."""

import numpy as np
import pytest

from impactctl.errors import InfeasibleSkill, UnreachableTarget
from impactctl.robot import load_robot
from impactctl.sequencer import initial_world
from impactctl.skills.base import SkillContext
from impactctl.skills.geometry import rpy_to_matrix
from impactctl.skills.move import MoveSkill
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


def test_move_to_pose_fk_matches(env):
    cell, task, _ = env
    plan = MoveSkill().plan(task.steps[1], ctx(env, 1))
    (via,) = plan.via_points
    assert via.event is None and plan.retreat == {"panda": None}
    assert len(via.candidates) >= 2
    R = rpy_to_matrix([3.14159, 0.0, 0.3])
    for c in via.candidates:
        T = cell.arms["panda"].fk(c.q)
        np.testing.assert_allclose(T.translation, [0.4, -0.2, 0.4], atol=1e-6)
        np.testing.assert_allclose(T.rotation, R, atol=1e-6)
        np.testing.assert_allclose(c.qd, 0.0)


def test_move_to_joint_target_with_velocity(env):
    cell, task, _ = env
    plan = MoveSkill().plan(task.steps[2], ctx(env, 2))
    (c,) = plan.via_points[0].candidates
    np.testing.assert_allclose(c.q, task.steps[2].q)
    np.testing.assert_allclose(c.qd, task.steps[2].qd)
    np.testing.assert_allclose(plan.via_points[0].tool_twists[0][0], cell.arms["panda"].twist(c.q, c.qd))


@pytest.mark.parametrize("update,condition", [({"qd": [3.0, 0, 0, 0, 0, 0, 0]}, "velocity limit"),
                                              ({"q": [0, 0, 0, 0.5, 0, 1.6, 0.7]}, "position limit")])
def test_move_refuses_targets_beyond_the_limits(env, update, condition):
    _, task, _ = env
    step = task.steps[2].model_copy(update=update)
    with pytest.raises(InfeasibleSkill) as err:
        MoveSkill().plan(step, ctx(env, 2))
    assert err.value.condition == condition
    issues = MoveSkill().check(step, task)
    assert issues and issues[0].field.startswith("qd[0]" if "qd" in update else "q[3]")


def test_move_unreachable_pose(env):
    _, task, _ = env
    far = task.steps[1].model_copy(update={"pose": task.steps[1].pose.model_copy(update={"position": (2.0, 0, 0.4)})})
    with pytest.raises(UnreachableTarget):
        MoveSkill().plan(far, ctx(env, 1))


