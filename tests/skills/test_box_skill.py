"""The box skill on the dual_panda cell: via-point at M with v_M+, check() at validate time, refusals."""

import numpy as np
import pytest

from impactctl.errors import InfeasibleSkill
from impactctl.robot import load_robot
from impactctl.sequencer import initial_world
from impactctl.skills.base import SkillContext
from impactctl.skills.box import BoxSkill
from impactctl.taskfile import parse_taskfile

TASK = """
cell: dual_panda
objects:
  parcel: {{size: {size}, mass: 0.5, friction: {mu}, pose: {{position: [0.0, 0.05, {z}]}}}}
steps:
  - {{skill: box, robot: right, object: parcel{extra}}}
"""


def make(size=(0.2, 0.1, 0.2), mu=0.6, extra="", **step_fields):
    """A parsed task file; ``step_fields`` are swapped in after parsing (parse_taskfile runs check())."""
    task = parse_taskfile(TASK.format(size=list(size), mu=mu, z=size[2] / 2, extra=extra))
    if not step_fields:
        return task
    return task.model_copy(update={"steps": [task.steps[0].model_copy(update=step_fields)]})


def unchecked(size, mu):
    """A task whose parcel violates a condition (built past the validation that would refuse it)."""
    task = make()
    spec = task.objects["parcel"]
    pose = spec.pose.model_copy(update={"position": (0.0, 0.05, size[2] / 2)})
    bad = spec.model_copy(update={"size": tuple(size), "friction": mu, "pose": pose})
    return task.model_copy(update={"objects": {"parcel": bad}})


@pytest.fixture(scope="module")
def cell():
    return load_robot("dual_panda")


@pytest.fixture(scope="module")
def planned(cell):
    task = make()
    ctx = SkillContext(cell, task, initial_world(task, cell), 0, np.random.default_rng(0))
    return task, BoxSkill().plan(task.steps[0], ctx)


def test_via_point_hits_M_with_the_impact_velocity(cell, planned):
    _, plan = planned
    (via,) = plan.via_points
    assert via.event == "impact" and via.robots == ("right",)
    assert len(via.candidates) >= 2  # several IK solutions
    M = np.array(plan.prediction["impact_point"])
    v = np.array(plan.prediction["impact_velocity"])
    assert plan.prediction["tool_velocity_model"] == "sticking"  # the tool moves with v_M+ itself
    np.testing.assert_allclose(v, plan.prediction["contact_point_velocity"], atol=1e-12)
    np.testing.assert_allclose(M, [0.0, 0.0, 0.15], atol=1e-12)  # near face (facing the right arm)
    arm = cell.arms["right"]
    for c in via.candidates:
        T = arm.fk(c.q)
        np.testing.assert_allclose(T.translation, M, atol=1e-6)
        np.testing.assert_allclose(T.rotation[:, 2], [0.0, 1.0, 0.0], atol=1e-6)  # tool z = push direction
        np.testing.assert_allclose(arm.twist(c.q, c.qd), np.concatenate([v, np.zeros(3)]), atol=1e-6)
        assert np.all(np.abs(c.qd) <= arm.limits.v_max)
        assert arm.within_limits(c.q)


def test_prediction_retreat_and_object_after(cell, planned):
    _, plan = planned
    pr = plan.prediction
    assert pr["desired_tilt_rad"] == pytest.approx(np.pi / 2)
    assert pr["omega_plus"] == pytest.approx(3.99740, rel=1e-5)
    assert pr["energy_margin"] == 0.15
    np.testing.assert_allclose(plan.retreat["right"].q, cell.arms["right"].home)
    np.testing.assert_allclose(plan.retreat["right"].qd, 0.0)
    after = plan.objects_after["parcel"]
    assert after.resting and not after.held_by
    np.testing.assert_allclose(after.pose.position, [0.0, 0.2, 0.05], atol=1e-12)


def test_check_reports_conditions_on_fields():
    assert BoxSkill().check(make().steps[0], make()) == []
    flat = unchecked((0.2, 0.15, 0.1), 0.6)
    issues = BoxSkill().check(flat.steps[0], flat)
    assert issues and issues[0].field == "impact_height_ratio" and issues[0].message.startswith("eq. 20")
    half = make(tilt=3.14159)
    issues = BoxSkill().check(half.steps[0], half)
    assert [i.field for i in issues][:1] == ["tilt"]


@pytest.mark.parametrize("size,mu,condition", [((0.2, 0.15, 0.1), 0.6, "eq. 20"),
                                               ((0.2, 0.1, 0.2), 0.05, "eq. 14 (no sliding)")])
def test_plan_refuses_infeasible_parcels(cell, size, mu, condition):
    task = unchecked(size, mu)
    ctx = SkillContext(cell, task, initial_world(task, cell), 0, np.random.default_rng(0))
    with pytest.raises(InfeasibleSkill) as err:
        BoxSkill().plan(task.steps[0], ctx)
    assert err.value.condition == condition


def test_validation_runs_the_check():
    from impactctl.errors import TaskFileError

    with pytest.raises(TaskFileError) as err:
        make(size=(0.2, 0.15, 0.1))
    assert "steps[0].impact_height_ratio" in str(err.value) and "eq. 20" in str(err.value)


def test_push_direction_override(cell):
    task = make(extra=", push_direction: [1.0, 0.0]", size=(0.1, 0.2, 0.2))
    ctx = SkillContext(cell, task, initial_world(task, cell), 0, np.random.default_rng(1))
    plan = BoxSkill().plan(task.steps[0], ctx)
    np.testing.assert_allclose(plan.data["push_direction"], [1.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(plan.prediction["impact_point"], [-0.05, 0.05, 0.15], atol=1e-12)


def test_normal_velocity_fallback_close_to_the_base():
    """tasks/box.yaml: M is 0.44 m from the base, where the arm cannot produce v_M+ but its normal part."""
    from pathlib import Path

    from impactctl.taskfile import load_taskfile

    task = load_taskfile(Path(__file__).parents[2] / "tasks" / "box.yaml")
    cell = load_robot(task.cell)
    ctx = SkillContext(cell, task, initial_world(task, cell), 0, np.random.default_rng(0))
    plan = BoxSkill().plan(task.steps[0], ctx)
    pr = plan.prediction
    v_M, v_tool = np.array(pr["contact_point_velocity"]), np.array(pr["impact_velocity"])
    u = plan.data["push_direction"]
    height = pr["impact_point"][2]  # the table top is z = 0
    assert pr["tool_velocity_model"] == "normal"  # the full v_M+ is out of the arm's reach here
    assert np.linalg.norm(v_M - (v_M @ u) * u) > 0.25  # measured 0.55 m/s upwards: the fallback drops it
    np.testing.assert_allclose(v_tool, (v_M @ u) * u, atol=1e-12)
    assert v_tool @ u == pytest.approx(height * pr["omega_plus"])  # the normal speed sets w+ = v_n / l
    arm = cell.arms["panda"]
    for c in plan.via_points[0].candidates:
        np.testing.assert_allclose(arm.twist(c.q, c.qd)[:3], v_tool, atol=1e-6)
