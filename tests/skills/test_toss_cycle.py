"""The toss release chosen for the shortest cycle (``objective: cycle``, impactctl.skills.toss_cycle)."""

from dataclasses import replace

import numpy as np
import pytest

from impactctl.errors import TaskFileError
from impactctl.robot import load_robot
from impactctl.skills.base import ObjectState, Pose, SkillContext, WorldState
from impactctl.skills.geometry import se3_to_matrix
from impactctl.skills.toss import TossSkill
from impactctl.skills.toss_cycle import cycle_estimate
from impactctl.skills.toss_nlp import ThrowCriterion
from impactctl.skills.toss_release import GOOD_TOL_M, ReleaseSolver
from impactctl.taskfile import parse_taskfile
from impactctl.types import JointState

GRASP = np.eye(4)
GRASP[2, 3] = 0.03  # the CoM 3 cm below the tool point (a 6 cm parcel held by its top face)

TASK = """
cell: panda
objects:
  parcel: {{size: [0.08, 0.06, 0.06], mass: 0.3, held_by: panda}}
steps:
  - {{skill: toss, robot: panda, object: parcel, target: {{position: [0.05, 0.70, 0.12]}}{extra}}}
  - {{skill: move, robot: panda, q: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]}}
"""


@pytest.fixture(scope="module")
def cell():
    return load_robot("panda")


def _plan(cell, extra: str):
    task = parse_taskfile(TASK.format(extra=extra))
    arm = cell.arms["panda"]
    q = np.array([0.0, 0.1, 0.0, -2.2, 0.0, 2.3, 0.785])  # above a table in front of the arm
    T = se3_to_matrix(arm.fk(q)) @ GRASP
    world = WorldState(0.0, {"panda": JointState(q)},
                       {"parcel": ObjectState("parcel", Pose(T[:3, 3], T[:3, :3]), ("panda",), {"panda": GRASP},
                                              resting=False)})
    step = task.steps[0]
    plan = TossSkill().plan(step, SkillContext(cell, task, world, 0, np.random.default_rng(0)))
    limits = cell.limits(["panda"])
    limits = replace(limits, a_max=task.planner.acceleration_fraction * limits.a_max)
    return plan, min(cycle_estimate(world.robots["panda"], c, limits) for c in plan.via_points[0].candidates)


def test_the_cycle_objective_shortens_the_estimated_cycle_and_still_lands_on_target(cell):
    landing, t_landing = _plan(cell, "")
    quick, t_quick = _plan(cell, ", objective: cycle")
    assert t_quick < t_landing  # run-up + braking + return
    assert quick.prediction["predicted_landing_error_m"] <= GOOD_TOL_M
    release = np.array(quick.prediction["predicted_release_position"])
    assert np.linalg.norm(release[:2] - [0.05, 0.70]) >= 0.2 - 1e-6  # the throw's criterion still holds


def test_turned_arcs_fill_a_farther_release_with_throws_towards_the_target_in_several_directions(cell):
    """The farther releases' solves start from arcs turned by ``THROW_TURNS_DEG``: their candidates are found on
    those arcs (thrown towards the target) before the aimed and random guesses are needed."""
    arm = cell.arms["panda"]
    q = np.array([0.0, 0.1, 0.0, -2.2, 0.0, 2.3, 0.785])
    target = np.array([0.05, 0.70, 0.12])
    tool = arm.fk(q).translation
    straight = np.degrees(np.arctan2(target[1] - tool[1], target[0] - tool[0]))

    def directions(turns: tuple[float, ...]) -> np.ndarray:
        sol = ReleaseSolver([arm]).solve([q.copy()], np.random.default_rng(0), GRASP, target, np.zeros(3),
                                         (1000.0, 0.0, 0.0), np.array([5e-4, 8e-4, 1.1e-3]), None,
                                         throw=ThrowCriterion(30.0, 1.0, 0.3), turns_deg=turns, max_candidates=8)
        assert len(sol.candidates) == 8 and all(c.position_error_m <= GOOD_TOL_M for c in sol.candidates)
        v = np.array([c.landing.velocity for c in sol.candidates])
        return (np.degrees(np.arctan2(v[:, 1], v[:, 0])) - straight + 180.0) % 360.0 - 180.0

    alone, fanned = directions((0.0,)), directions((0.0, 20.0, -20.0, 40.0, -40.0))
    assert np.all(np.abs(fanned) <= 45.0)  # every one from the arcs: thrown towards the target
    assert np.count_nonzero(np.abs(alone) <= 45.0) < fanned.size  # alone, the random guesses fill the rest


def test_cycle_estimate_grows_with_the_run_up(cell):
    lim = cell.limits(["panda"])
    start = JointState(np.array(cell.arms["panda"].home, dtype=float))
    near = JointState(start.q + 0.1, np.full(7, 0.5))
    far = JointState(start.q + 0.6, np.full(7, 0.5))
    assert 0 < cycle_estimate(start, near, lim) < cycle_estimate(start, far, lim)


def test_validate_refuses_the_cycle_objective_with_a_landing_velocity():
    with pytest.raises(TaskFileError) as exc:
        parse_taskfile(TASK.format(extra=", objective: cycle, landing_velocity: [0.0, 1.0, -2.0]"))
    assert "steps[0].objective" in str(exc.value) and "remove landing_velocity" in str(exc.value)

