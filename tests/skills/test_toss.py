"""The toss skill (paper sec. IV, eq. 12): release states that land where and how they were asked to.

Every check uses the robot's numeric (Pinocchio) FK/Jacobian and the numpy ballistics, not the CasADi graph.
"""

import numpy as np
import pytest

from impactctl.errors import InfeasibleSkill, UnreachableTarget
from impactctl.robot import load_robot
from impactctl.skills.ballistics import landing, landing_time, rigid_body_orientation
from impactctl.skills.base import ObjectState, Pose, SkillContext, WorldState
from impactctl.skills.geometry import se3_to_matrix
from impactctl.skills.steps import TossStep
from impactctl.skills.toss import TossSkill
from impactctl.skills.toss_nlp import Q_MARGIN, QD_FRACTION
from impactctl.skills.toss_release import GOOD_TOL_M, ReleaseSolver, object_release_state
from impactctl.taskfile import parse_taskfile
from impactctl.types import JointState

INERTIA = np.array([0.0005, 0.0008, 0.0011])
GRASP = np.eye(4)
GRASP[2, 3] = 0.05  # object CoM 5 cm below the tool point along the tool z-axis


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda").arms["panda"]


def _random_release(arm, rng, z_range=(-0.3, 0.3)):
    """A random feasible release state (inside every NLP bound) and its landing at a random height."""
    lim = arm.limits
    while True:
        q = rng.uniform(lim.q_min + Q_MARGIN + 0.05, lim.q_max - Q_MARGIN - 0.05)
        qd = rng.uniform(-0.8 * lim.v_max, 0.8 * lim.v_max)
        tw = arm.twist(q, qd)
        qd = qd / max(1.0, np.linalg.norm(tw[:3]) / (0.95 * arm.ee_v_max),
                      np.linalg.norm(tw[3:]) / (0.95 * arm.ee_w_max))
        T, twist, _, _ = object_release_state([arm], [q], [qd], GRASP)
        z = rng.uniform(*z_range)
        t = landing_time(T[:3, 3], twist[:3], z)
        if t is not None and t > 0.15:
            return q, qd, landing(T[:3, 3], twist[:3], z)


def _check_bounds(arm, state: JointState):
    lim = arm.limits
    assert np.all(state.q >= lim.q_min + Q_MARGIN - 1e-9) and np.all(state.q <= lim.q_max - Q_MARGIN + 1e-9)
    assert np.all(np.abs(state.qd) <= QD_FRACTION * lim.v_max + 1e-9)
    tw = arm.twist(state.q, state.qd)
    assert np.linalg.norm(tw[:3]) <= arm.ee_v_max + 1e-6
    assert np.linalg.norm(tw[3:]) <= arm.ee_w_max + 1e-6


def test_release_states_hit_random_reachable_targets(panda):
    rng = np.random.default_rng(7)
    solver = ReleaseSolver([panda])
    n_ok = 0
    for _ in range(20):
        _, _, want = _random_release(panda, rng)
        sol = solver.solve([panda.home.copy()], rng, GRASP, want.position, want.velocity, (1000.0, 0.0, 1.0),
                           INERTIA, None)
        assert sol.candidates, f"no release found for {want.position}"
        for cand in sol.candidates:
            _check_bounds(panda, cand.state)
            T, twist, _, _ = object_release_state([panda], [cand.state.q], [cand.state.qd], GRASP)
            got = landing(T[:3, 3], twist[:3], want.position[2])  # numpy re-evaluation from Pinocchio FK
            assert np.linalg.norm(got.position - want.position) <= GOOD_TOL_M
        best = sol.candidates[0]
        T, twist, _, _ = object_release_state([panda], [best.state.q], [best.state.qd], GRASP)
        got = landing(T[:3, 3], twist[:3], want.position[2])
        assert np.linalg.norm(got.velocity - want.velocity) <= 0.02 * np.linalg.norm(want.velocity)
        n_ok += 1
    assert n_ok == 20


def test_orientation_term_reduces_the_landing_orientation_error(panda):
    rng = np.random.default_rng(11)
    q, qd, want = _random_release(panda, rng, z_range=(-0.2, 0.0))
    T, twist, _, _ = object_release_state([panda], [q], [qd], GRASP)
    R_want = rigid_body_orientation(T[:3, :3], twist[3:], INERTIA, want.time_s).rotation
    errors = {}
    for w2 in (0.0, 10.0):
        solver = ReleaseSolver([panda])
        sol = solver.solve([panda.home.copy()], np.random.default_rng(3), GRASP, want.position, want.velocity,
                           (1000.0, w2, 0.1), INERTIA, R_want)
        assert sol.candidates
        best = sol.candidates[0]
        R = rigid_body_orientation(best.object_pose[:3, :3], best.object_twist[3:], INERTIA,
                                   best.landing.time_s).rotation
        errors[w2] = np.sqrt(max(0.0, (3.0 - np.trace(R_want.T @ R)) / 4.0))  # |e_o| of eq. 11
        assert best.position_error_m <= GOOD_TOL_M
    assert errors[10.0] < 0.5 * errors[0.0], errors
    assert errors[10.0] < 0.05, errors


def _panda_task(target, velocity=None, extra=""):
    lv = "" if velocity is None else f", landing_velocity: {list(velocity)}"
    return parse_taskfile(f"""
cell: panda
objects:
  parcel: {{size: [0.10, 0.08, 0.06], mass: 0.3, held_by: panda}}
steps:
  - {{skill: toss, robot: panda, object: parcel, target: {{position: {list(target)}}}{lv}, release_delay_s: 0.2{extra}}}
""")


def _panda_world(cell):
    arm = cell.arms["panda"]
    T = se3_to_matrix(arm.fk(arm.home)) @ GRASP
    obj = ObjectState("parcel", Pose(T[:3, 3], T[:3, :3]), ("panda",), {"panda": GRASP}, resting=False)
    return WorldState(0.0, {"panda": JointState(arm.home)}, {"parcel": obj})


def test_skill_plan_fields():
    cell = load_robot("panda")
    task = _panda_task([0.9, 0.3, 0.1], [1.0, 0.3, -2.5])  # the parcel lands above the ground (z = 0)
    step = task.steps[0]
    skill = TossSkill()
    assert skill.check(step, task) == []
    plan = skill.plan(step, SkillContext(cell, task, _panda_world(cell), 0, np.random.default_rng(0)))
    (vp,) = plan.via_points
    assert vp.event == "release" and vp.robots == ("panda",) and vp.event_delay_s == 0.2
    assert len(vp.candidates) >= 1 and len(vp.tool_twists) == len(vp.candidates)
    p = plan.prediction
    for key in ("target_position", "predicted_landing_position", "desired_landing_velocity",
                "predicted_landing_velocity", "predicted_flight_time_s", "predicted_release_position",
                "predicted_release_velocity"):
        assert key in p
    assert np.linalg.norm(np.subtract(p["predicted_landing_position"], [0.9, 0.3, 0.1])) <= GOOD_TOL_M
    assert plan.data["arc"].shape == (50, 3)
    np.testing.assert_allclose(plan.data["arc"][0], p["predicted_release_position"])
    np.testing.assert_allclose(plan.data["arc"][-1], p["predicted_landing_position"], atol=1e-9)
    rel = plan.carry_targets
    assert len(rel) == len(vp.candidates) and rel[0].pose.shape == (4, 4) and rel[0].twist.shape == (6,)
    after = plan.objects_after["parcel"]
    assert after.held_by == () and not after.resting
    # where the parcel rests for the later steps: dropped from its landing onto the surface underneath (no
    # fixtures here: the ground at z = 0), its lowest corner on it, then slid on along the landing direction
    # (toss_rest; tests/skills/test_toss_rest.py checks the distances)
    np.testing.assert_allclose(after.pose.position, p["predicted_rest_position"])
    v_h = np.asarray(p["predicted_landing_velocity"][:2])
    moved = after.pose.position[:2] - np.asarray(p["predicted_landing_position"][:2])
    assert float(moved @ v_h) > 0.0 and abs(float(moved[0] * v_h[1] - moved[1] * v_h[0])) < 1e-9  # along v_h
    half = 0.5 * np.asarray(task.objects["parcel"].size)
    assert after.pose.position[2] == pytest.approx(float((np.abs(after.pose.rotation) @ half)[2]), abs=1e-12)
    np.testing.assert_allclose(plan.retreat["panda"].q, cell.arms["panda"].home)
    assert np.all(plan.retreat["panda"].qd == 0)


def test_target_outside_the_workspace_names_the_closest_point():
    cell = load_robot("panda")
    task = _panda_task([2.0, 0.0, 0.0])  # passes the cheap check, outside the real workspace
    with pytest.raises(UnreachableTarget) as exc:
        TossSkill().plan(task.steps[0], SkillContext(cell, task, _panda_world(cell), 0, np.random.default_rng(0)))
    closest = np.asarray(exc.value.closest)
    assert closest.shape == (3,) and closest[2] == pytest.approx(0.0, abs=1e-9)
    assert 0.8 < np.linalg.norm(closest[:2]) < 2.0  # as far as the arm throws, towards the target
    assert closest[0] > 0.7
    assert "closest reachable" in str(exc.value) and exc.value.exit_code == 2


def test_object_must_be_held_by_the_tossing_arm():
    cell = load_robot("panda")
    task = _panda_task([0.9, 0.3, 0.0])
    world = _panda_world(cell)
    free = WorldState(0.0, world.robots, {"parcel": ObjectState("parcel", world.objects["parcel"].pose)})
    with pytest.raises(InfeasibleSkill):
        TossSkill().plan(task.steps[0], SkillContext(cell, task, free, 0, np.random.default_rng(0)))


def test_check_flags_impossible_requests():
    skill = TossSkill()
    task = _panda_task([0.8, 0.0, 0.0])

    def fields(**kw):
        step = TossStep(skill="toss", robot="panda", object="parcel", **kw)
        return [i.field for i in skill.check(step, task)]

    assert fields(target={"position": (0.8, 0.0, 0.0)}) == []
    assert fields(target={"position": (0.5, 0.0, 3.0)}) == ["target.position"]
    assert fields(target={"position": (8.0, 0.0, 0.0)}) == ["target.position"]
    assert fields(target={"position": (0.8, 0.0, 0.0)}, landing_velocity=(1.0, 0.0, 1.0)) == ["landing_velocity"]
    assert fields(target={"position": (0.8, 0.0, 0.0)}, landing_velocity=(20.0, 0.0, -1.0)) == ["landing_velocity"]


def test_dual_arm_release_keeps_the_rigid_grasp():
    cell = load_robot("dual_panda")
    left, right = cell.arms["left"], cell.arms["right"]
    TL, TR = se3_to_matrix(left.fk(left.home)), se3_to_matrix(right.fk(right.home))
    T_obj = np.eye(4)
    T_obj[:3, 3] = 0.5 * (TL[:3, 3] + TR[:3, 3])
    grasps = {"left": np.linalg.inv(TL) @ T_obj, "right": np.linalg.inv(TR) @ T_obj}
    obj = ObjectState("parcel", Pose(T_obj[:3, 3], T_obj[:3, :3]), ("left", "right"), grasps, resting=False)
    world = WorldState(0.0, {"left": JointState(left.home), "right": JointState(right.home)}, {"parcel": obj})
    task = parse_taskfile("""
cell: dual_panda
objects:
  parcel: {size: [0.20, 0.15, 0.10], mass: 0.5, pose: {position: [0.0, 0.0, 0.05]}}
steps:
  - {skill: grab, robots: [left, right], object: parcel}
  - {skill: toss, robots: [left, right], object: parcel, target: {position: [0.6, 0.0, 0.2]}}
""")
    plan = TossSkill().plan(task.steps[1], SkillContext(cell, task, world, 1, np.random.default_rng(0)))
    (vp,) = plan.via_points
    assert vp.robots == ("left", "right")
    for cand, rel in zip(vp.candidates, plan.carry_targets, strict=True):
        assert cand.dof == 14
        (qL, qR), (qdL, qdR) = np.split(cand.q, 2), np.split(cand.qd, 2)
        _check_bounds(left, JointState(qL, qdL))
        _check_bounds(right, JointState(qR, qdR))
        T = se3_to_matrix(left.fk(qL)) @ grasps["left"]
        np.testing.assert_allclose(T, rel.pose, atol=1e-9)
        # fk_R(q_R) = T_obj obj_T_toolR and J_R q̇_R = the tool twist induced by the object twist.
        np.testing.assert_allclose(se3_to_matrix(right.fk(qR)), T @ np.linalg.inv(grasps["right"]), atol=1e-6)
        v, w = rel.twist[:3], rel.twist[3:]
        pR = right.fk(qR).translation
        want = np.concatenate([v + np.cross(w, pR - T[:3, 3]), w])
        np.testing.assert_allclose(right.twist(qR, qdR), want, atol=1e-6)
        got = landing(T[:3, 3], v, 0.2)
        assert np.linalg.norm(got.position - [0.6, 0.0, 0.2]) <= GOOD_TOL_M


def test_two_mirror_image_arms_release_in_mirror_mode():
    """A parcel held between dual_panda's mirror-image arms, tossed to a target on their symmetry plane:
    the release states are mirrored pairs (toss_nlp mirror mode) and the parcel moves in that plane."""
    import dataclasses

    from impactctl.robot import load_robot
    from impactctl.sequencer import initial_world
    from impactctl.skills.base import SkillContext, WorldState
    from impactctl.skills.grab import GrabSkill
    from impactctl.skills.mirror import PANDA_MIRROR
    from impactctl.skills.toss import TossSkill
    from impactctl.taskfile import parse_taskfile
    from impactctl.types import JointState

    cell = load_robot("dual_panda")
    task = parse_taskfile("""
cell: dual_panda
objects:
  parcel: {size: [0.16, 0.2, 0.10], mass: 0.5, pose: {position: [0.58, 0.0, 0.05]}}
steps:
  - {skill: grab, robots: [left, right], object: parcel}
  - {skill: toss, robots: [left, right], object: parcel, target: {position: [0.80, 0.0, 0.2]}}
""")
    rng = np.random.default_rng(0)
    grab = GrabSkill().plan(task.steps[0], SkillContext(cell, task, initial_world(task, cell), 0, rng))
    lift = grab.via_points[1].candidates[0]
    q_l, q_r = lift.split([7, 7])
    obj = grab.objects_after["parcel"]
    T_obj = se3_to_matrix(cell.arms["left"].fk(q_l.q)) @ obj.tool_T_object["left"]
    grasps = {a: np.linalg.inv(se3_to_matrix(cell.arms[a].fk(s.q))) @ T_obj for a, s in (("left", q_l),
                                                                                           ("right", q_r))}
    obj = dataclasses.replace(obj, tool_T_object=grasps)
    world = WorldState(0.0, {"left": JointState(q_l.q), "right": JointState(q_r.q)}, {"parcel": obj})
    plan = TossSkill().plan(task.steps[1], SkillContext(cell, task, world, 1, rng))
    (via,) = plan.via_points
    for cand, rel in zip(via.candidates, plan.carry_targets, strict=True):
        a, b = cand.split([7, 7])
        np.testing.assert_allclose((b.q - PANDA_MIRROR * a.q)[:6], 0.0, atol=1e-6)
        np.testing.assert_allclose(b.qd, PANDA_MIRROR * a.qd, atol=1e-6)
        assert abs(rel.pose[1, 3]) < 1e-6 and abs(rel.twist[1]) < 1e-6  # in the plane y = 0
