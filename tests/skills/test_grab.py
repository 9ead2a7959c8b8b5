"""The grab skill on dual_panda: symmetric contacts, one synchronised via-point, bounded impact velocity."""

import numpy as np
import pytest

from impactctl.robot import load_robot
from impactctl.sequencer import initial_world
from impactctl.skills.base import SkillContext
from impactctl.skills.geometry import se3_to_matrix
from impactctl.skills.grab import (
    ARRIVAL_TOLERANCE_S,
    IMPACT_SPEED_MARGIN,
    SLIP_TOLERANCE_M,
    GrabSkill,
    effective_mass,
    grab_axis,
    object_velocity,
    velocity_cap,
)
from impactctl.taskfile import parse_taskfile

TASK = """
cell: dual_panda
objects:
  parcel: {size: [0.2, 0.1, 0.15], mass: 0.5, pose: {position: [0.0, 0.0, 0.075]}}
steps:
  - {skill: grab, robots: [left, right], object: parcel, impact_velocity: %s}
"""
C = np.array([0.0, 0.0, 0.075])


@pytest.fixture(scope="module")
def cell():
    return load_robot("dual_panda")


def plan_for(cell, v=0.2, seed=0):
    task = parse_taskfile(TASK % v)
    world = initial_world(task, cell)
    return GrabSkill().plan(task.steps[0], SkillContext(cell, task, world, 0, np.random.default_rng(seed)))


@pytest.fixture(scope="module")
def planned(cell):
    return plan_for(cell)


def test_contacts_are_symmetric_about_the_com_with_opposite_normals(planned):
    p0, p1 = planned.data["contact_points"]
    n0, n1 = planned.data["normals"]
    np.testing.assert_allclose(0.5 * (p0 + p1), C, atol=1e-12)
    np.testing.assert_allclose(n0, -n1, atol=1e-12)
    np.testing.assert_allclose(p0, [0.0, 0.05, 0.075], atol=1e-12)  # left arm (y = +0.45) takes the +y face
    np.testing.assert_allclose(n0, [0.0, -1.0, 0.0], atol=1e-12)  # inward


def test_one_via_point_for_both_arms_tools_normal_to_the_faces(cell, planned):
    contact, lift = planned.via_points
    assert contact.robots == ("left", "right") and contact.event == "contact"
    assert lift.robots == ("left", "right") and lift.event == "lift"
    assert planned.prediction["predicted_arrival_time_difference_s"] == 0.0
    v = planned.prediction["predicted_impact_velocities_m_s"]
    assert v == [0.2, 0.2]
    squeeze = contact.event_data  # the simulation's squeeze: typed, per arm
    assert squeeze.squeeze_force == 20.0
    np.testing.assert_allclose(squeeze.normals["left"], planned.data["normals"][0])
    np.testing.assert_allclose(squeeze.normals["right"], planned.data["normals"][1])
    points, normals = planned.data["contact_points"], planned.data["normals"]
    for cand in contact.candidates:
        per_arm = zip(("left", "right"), np.split(cand.q, 2), np.split(cand.qd, 2), strict=True)
        for k, (arm, q, qd) in enumerate(per_arm):
            A = cell.arms[arm]
            T = A.fk(q)
            np.testing.assert_allclose(T.translation, points[k], atol=1e-6)
            np.testing.assert_allclose(T.rotation[:, 2], normals[k], atol=1e-6)  # tool z = inward normal
            np.testing.assert_allclose(A.twist(q, qd), np.concatenate([v[k] * normals[k], np.zeros(3)]), atol=1e-6)
            assert A.within_limits(q) and np.all(np.abs(qd) <= A.limits.v_max)


def test_lift_keeps_the_grasp_and_raises_the_object(cell, planned):
    contact, lift = planned.via_points
    G = planned.data["tool_T_object"]
    goal = planned.carry_targets[0].pose
    assert goal[2, 3] == pytest.approx(C[2] + 0.1)
    for cand in lift.candidates:
        np.testing.assert_allclose(cand.qd, 0.0)
    # the first lift candidate belongs to the first contact candidate, whose grasp is data["tool_T_object"]
    for arm, q in zip(("left", "right"), np.split(lift.candidates[0].q, 2), strict=True):
        np.testing.assert_allclose(se3_to_matrix(cell.arms[arm].fk(q)) @ G[arm], goal, atol=1e-6)
    for arm, q in zip(("left", "right"), np.split(contact.candidates[0].q, 2), strict=True):
        T_obj = se3_to_matrix(cell.arms[arm].fk(q)) @ G[arm]
        np.testing.assert_allclose(T_obj[:3, 3], C, atol=1e-6)
    after = planned.objects_after["parcel"]
    assert after.held_by == ("left", "right") and not after.resting
    assert planned.retreat == {"left": None, "right": None}


def test_impact_velocity_is_capped_by_momentum_conservation(cell):
    plan = plan_for(cell, v=0.9, seed=3)
    cap = plan.prediction["impact_velocity_cap_m_s"]
    assert cap < 0.9
    # planned IMPACT_SPEED_MARGIN under the bound, so that the tracked speed stays under it too
    assert plan.prediction["predicted_impact_velocities_m_s"] == [pytest.approx((1 - IMPACT_SPEED_MARGIN) * cap)] * 2
    assert len(plan.warnings) == 1 and "clamped" in plan.warnings[0]
    # at the cap, the parcel (0.5 kg, restitution 0.1) hit by the heavier arm alone moves exactly the slip
    # tolerance (1 mm) within the arrival tolerance (2 ms). The collision solved from first principles,
    # momentum m_a v = m_a v_a' + m v_o and restitution v_o - v_a' = e v, as a linear system in (v_a', v_o):
    m_a, m, e = max(plan.prediction["effective_masses_kg"]), 0.5, 0.1
    v_arm, v_o = np.linalg.solve([[m_a, m], [-1.0, 1.0]], [m_a * cap, e * cap])
    assert v_o * 2e-3 == pytest.approx(1e-3, rel=1e-9)
    assert 0.0 < v_arm < cap  # the arm slows down and keeps pushing in the same direction
    assert object_velocity(m_a, m, e, cap) == pytest.approx(v_o, rel=1e-12)
    # by hand: m_a = 5.135 kg (measured) -> v_o / v = 1.1 * 5.135 / 5.635 = 1.0024 -> cap = 1 mm / 2 ms / 1.0024
    assert m_a == pytest.approx(5.135, abs=1e-3)
    assert cap == pytest.approx(0.4988, abs=1e-4)


def test_effective_mass_is_the_response_to_a_unit_impulse(cell):
    arm = cell.arms["right"]
    q = arm.home
    n = np.array([0.0, 1.0, 0.0])
    # an impulse P n at the tool changes the joint velocity by M^-1 J^T n P and the tool speed along n by P / m_eff
    J = arm.jacobian(q)[:3]
    dqd = np.linalg.solve(arm.mass_matrix(q), J.T @ n)
    assert n @ J @ dqd == pytest.approx(1.0 / effective_mass(arm, q, n), rel=1e-10)
    assert velocity_cap(np.inf, 0.5, 0.0) == pytest.approx(SLIP_TOLERANCE_M / ARRIVAL_TOLERANCE_S)


def test_auto_axis_follows_the_line_between_the_bases():
    Rz90 = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    assert grab_axis(np.eye(3), [0, 0.45, 0], [0, -0.45, 0], "auto") == 1
    assert grab_axis(Rz90, [0, 0.45, 0], [0, -0.45, 0], "auto") == 0
    assert grab_axis(np.eye(3), [0, 0.45, 0], [0, -0.45, 0], "x") == 0


def test_check_refuses_a_squeeze_too_weak_to_hold():
    task = parse_taskfile(TASK % 0.2)
    weak = task.steps[0].model_copy(update={"squeeze_force": 2.0})
    issues = GrabSkill().check(weak, task)
    assert issues and issues[0].field == "squeeze_force"


def test_left_out_squeeze_force_is_chosen_from_the_parcel():
    """No squeeze_force: a light parcel gets the 20 N default, a heavy one the force that holds it (1.5 m (g + a)
    / (2 μ) rounded up to 0.5 N); only a parcel no force <= 80 N holds is refused, naming the field."""
    from impactctl.skills.grab import hold_force, squeeze_force_for

    task = parse_taskfile(TASK % 0.2)
    free = task.steps[0].model_copy(update={"squeeze_force": None})
    assert squeeze_force_for(free, 0.3, 0.6) == 20.0
    assert hold_force(1.6, 0.6) == pytest.approx(1.5 * 1.6 * (9.81 + 3.0) / 1.2)
    assert squeeze_force_for(free, 1.6, 0.6) == 26.0  # 25.62 N rounded up
    assert squeeze_force_for(free.model_copy(update={"squeeze_force": 31.0}), 1.6, 0.6) == 31.0
    heavy = task.model_copy(update={"objects": {k: v.model_copy(update={"mass": 1.6})
                                                for k, v in task.objects.items()}})
    assert GrabSkill().check(free, heavy) == []
    slippery = task.model_copy(update={"objects": {k: v.model_copy(update={"mass": 2.0, "friction": 0.2})
                                                   for k, v in task.objects.items()}})
    issues = GrabSkill().check(free, slippery)
    assert [i.field for i in issues] == ["squeeze_force"]
    assert "no squeeze force holds 2.0 kg" in issues[0].message and "96.1 N per pad" in issues[0].message


def test_mirror_image_arms_get_mirrored_contact_pairs(cell):
    """dual_panda's arms are mirror images about y = 0 and the parcel sits on that plane: every contact
    candidate is a mirrored pair (q_right = signs * q_left, up to a constant last-joint offset), and the
    lift (an object-space carry) keeps it mirrored."""
    from impactctl.skills.mirror import PANDA_MIRROR, mirror_plane

    plane = mirror_plane(cell, "left", "right")
    assert plane is not None
    np.testing.assert_allclose(np.abs(plane.normal), [0.0, 1.0, 0.0], atol=1e-12)
    task = parse_taskfile((TASK % 0.2).replace("position: [0.0, 0.0, 0.075]", "position: [0.55, 0.0, 0.075]"))
    plan = GrabSkill().plan(task.steps[0], SkillContext(cell, task, initial_world(task, cell), 0,
                                                        np.random.default_rng(0)))
    contact, lift = plan.via_points
    for via in (contact, lift):
        for cand in via.candidates:
            q_l, q_r = np.split(cand.q, 2)
            qd_l, qd_r = np.split(cand.qd, 2)
            np.testing.assert_allclose((q_r - PANDA_MIRROR * q_l)[:6], 0.0, atol=1e-6)
            np.testing.assert_allclose(qd_r, PANDA_MIRROR * qd_l, atol=1e-6)


def test_the_right_arm_takes_the_mirror_images_of_the_left_arms_contact_states(cell, monkeypatch):
    """Mirrored arms and contacts (the parcel on dual_panda's symmetry plane): the right arm's contact states
    are S q_left, which solve its contact pose exactly, so it runs no IK of its own (no restarts drawn); off
    the plane the contacts are no mirror images and it solves its own IK."""
    from impactctl.robot.model import Arm
    from impactctl.skills.grab_mirror import mirror_images
    from impactctl.skills.mirror import PANDA_MIRROR

    calls = {"left": 0, "right": 0}
    real_ik = Arm.ik

    def counted(self, pose, rng, **kwargs):
        calls["left" if self is cell.arms["left"] else "right"] += 1
        return real_ik(self, pose, rng, **kwargs)

    monkeypatch.setattr(Arm, "ik", counted)
    task = parse_taskfile((TASK % 0.2).replace("position: [0.0, 0.0, 0.075]", "position: [0.55, 0.0, 0.075]"))
    plan = GrabSkill().plan(task.steps[0], SkillContext(cell, task, initial_world(task, cell), 0,
                                                        np.random.default_rng(0)))
    assert calls == {"left": 4, "right": 0}
    p1, n1 = plan.data["contact_points"][1], plan.data["normals"][1]
    left = [np.split(c.q, 2)[0] for c in plan.via_points[0].candidates]
    images = mirror_images(cell, "left", "right", [(q, np.eye(3)) for q in left], p1, n1)
    assert len(images) == len(left)
    for q_l, (q_r, R) in zip(left, images, strict=True):
        np.testing.assert_array_equal(q_r, PANDA_MIRROR * q_l)
        T = cell.arms["right"].fk(q_r)
        np.testing.assert_allclose(T.translation, p1, atol=1e-7)
        np.testing.assert_allclose(R, T.rotation, atol=0.0)
        np.testing.assert_allclose(R[:, 2], n1, atol=1e-7)
    assert mirror_images(cell, "left", "right", [(q, np.eye(3)) for q in left], p1 + [0.0, 0.01, 0.0], n1) == []
    calls.update(left=0, right=0)
    task = parse_taskfile((TASK % 0.2).replace("position: [0.0, 0.0, 0.075]", "position: [0.55, 0.05, 0.075]"))
    GrabSkill().plan(task.steps[0], SkillContext(cell, task, initial_world(task, cell), 0, np.random.default_rng(0)))
    assert calls == {"left": 4, "right": 4}
