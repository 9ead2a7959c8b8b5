"""The planning checker cache (impactctl.planning.world_model.planning_checker): one build per world, views
that a caller may change without changing what anyone else gets, and no stale world."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from impactctl.planning.world_model import PLANNING_MARGIN, build_planning_checker, planning_checker
from impactctl.robot import load_robot
from impactctl.robot.collision import ContainerGeometry
from impactctl.skills.base import ObjectState, Pose, WorldState
from impactctl.types import JointState

DOWN = pin.rpy.rpyToMatrix(np.pi, 0, 0)
BIN = ContainerGeometry("bin", [0.3, 0.3, 0.2], 0.01, pin.SE3(np.eye(3), np.array([0.70, 0.0, 0.1])))
SIZES = {"parcel": (0.1, 0.1, 0.1)}


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


def _held(panda, x: float) -> tuple[np.ndarray, WorldState]:
    """A 0.1 m parcel held below the tool (pointing down) at [x, 0, 0.25]; the bin's -x wall is at x = 0.55."""
    arm = panda.arms["panda"]
    q = arm.ik(pin.SE3(DOWN, np.array([x, 0.0, 0.25])), np.random.default_rng(0), n_solutions=1, q_seed=arm.home)[0]
    tool_T_obj = np.eye(4)
    tool_T_obj[2, 3] = 0.05
    T = arm.fk(q).homogeneous @ tool_T_obj
    obj = ObjectState("parcel", Pose(T[:3, 3], T[:3, :3]), held_by=("panda",), tool_T_object={"panda": tool_T_obj},
                      resting=False)
    return q, WorldState(0.0, {"panda": JointState(q)}, {"parcel": obj})


def _checker(panda, world: WorldState):
    return planning_checker(panda, ["panda"], world, SIZES, [BIN], 0.0, PLANNING_MARGIN)


def test_a_changed_view_leaves_the_cache_and_other_views_alone(panda):
    q, world = _held(panda, 0.502)  # the held parcel is 2 mm into the bin wall
    first, second = _checker(panda, world), _checker(panda, world)
    assert first is not second
    assert first.geometry is second.geometry  # one build
    first.set_attached([])  # e.g. the toss checking its release without the parcel
    assert first.is_valid(q)
    assert not second.is_valid(q)
    assert "parcel" in _checker(panda, world).first_collision(q)


def test_a_view_answers_as_a_fresh_build(panda):
    rng = np.random.default_rng(5)
    q, world = _held(panda, 0.40)
    cached = _checker(panda, world)
    fresh = build_planning_checker(panda, ["panda"], world, SIZES, [BIN], 0.0, PLANNING_MARGIN)
    Q = q + rng.normal(0.0, 0.6, (200, 7))
    answers = [cached.is_valid(x) for x in Q]
    assert answers == [fresh.is_valid(x) for x in Q]
    assert 20 < sum(answers) < 180  # both answers occur


def test_another_world_is_another_checker(panda):
    q_in, in_wall = _held(panda, 0.502)
    q_clear, clear = _held(panda, 0.49)
    assert not _checker(panda, in_wall).is_valid(q_in)
    assert _checker(panda, clear).is_valid(q_clear)
    moved = WorldState(0.0, {"panda": JointState(q_clear)}, {"parcel": in_wall.objects["parcel"]})
    # the same grasp and the arm elsewhere: the held parcel goes with the arm, so it clears the wall too
    assert _checker(panda, moved).is_valid(q_clear)
