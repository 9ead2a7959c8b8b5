"""Dual-arm carry in the object's task space: the grasp is kept, the joint limits are respected."""

import numpy as np
import pytest
from twoarm import ARMS, OFF_PLANE_TOSS, grabbed

from impactctl.errors import PlanningError, UnreachableTarget
from impactctl.robot import load_robot
from impactctl.skills.cooperative import CarryLimits, carry
from impactctl.skills.geometry import inverse, rot_z, se3_to_matrix, transform
from impactctl.steering.trajectory import Trajectory
from impactctl.taskfile import parse_taskfile
from impactctl.types import JointState


@pytest.fixture(scope="module")
def setup():
    grab = grabbed()
    q0 = grab.contacts[0]  # the grasp, at rest after the squeeze
    return grab.cell, JointState(q0), grab.T0, grab.grasps(q0)


def tool_poses(cell, q):
    return [se3_to_matrix(cell.arms[a].fk(qa)) for a, qa in zip(ARMS, np.split(q, 2), strict=True)]


def check_carry(cell, res, start, G, goal):
    rel0 = None
    for q in res.q_samples:  # relative tool pose constant at every sample
        Tl, Tr = tool_poses(cell, q)
        rel = inverse(Tl) @ Tr
        rel0 = rel if rel0 is None else rel0
        np.testing.assert_allclose(rel, rel0, atol=1e-6)
    np.testing.assert_allclose(res.trajectory.start_state.q, start.q, atol=1e-12)
    np.testing.assert_allclose(res.trajectory.start_state.qd, start.qd, atol=1e-12)
    for T, a in zip(tool_poses(cell, res.trajectory.end_state.q), ARMS, strict=True):
        np.testing.assert_allclose(T @ G[a], goal, atol=1e-6)
    lim = cell.limits(list(ARMS))
    lo, hi = res.trajectory.position_extrema()
    assert np.all(lo >= lim.q_min - 1e-9) and np.all(hi <= lim.q_max + 1e-9)
    assert res.max_velocity_ratio <= 1.0 and res.max_acceleration_ratio <= 1.0
    # the exact per-piece bound agrees with dense sampling
    _, _, QD, QDD = res.trajectory.sample(1e-3)
    assert np.all(np.abs(QD) <= lim.v_max * (1 + 1e-9)) and np.all(np.abs(QDD) <= lim.a_max * (1 + 1e-9))
    assert res.max_speed <= res.limits.v_max + 1e-9


def test_lift_keeps_relative_tool_poses_and_joint_limits(setup):
    cell, start, T0, G = setup
    goal = T0.copy()
    goal[2, 3] += 0.1
    res = carry(cell, ARMS, G, start, T0, goal, rng=np.random.default_rng(0))
    check_carry(cell, res, start, G, goal)
    assert res.duration == pytest.approx(res.lower_bound_s)
    # between samples the Hermite interpolation keeps the grasp to well below a millimetre
    Q = res.trajectory.at_time(np.linspace(0, res.duration, 97))[0]
    rel = [inverse(a) @ b for a, b in (tool_poses(cell, q) for q in Q)]
    assert max(np.abs(r - rel[0]).max() for r in rel) < 1e-4


def test_carry_with_rotation_to_a_moving_goal(setup):
    cell, start, T0, G = setup
    goal = transform(rot_z(0.15) @ T0[:3, :3], T0[:3, 3] + [0.02, 0.0, 0.08])
    twist = np.array([0.0, 0.0, 0.15, 0.0, 0.0, 0.0])
    res = carry(cell, ARMS, G, start, T0, {"pose": goal, "twist": twist}, rng=np.random.default_rng(1))
    check_carry(cell, res, start, G, goal)
    end = res.trajectory.end_state
    for a, q, qd in zip(ARMS, np.split(end.q, 2), np.split(end.qd, 2), strict=True):
        A = cell.arms[a]
        tw = A.twist(q, qd)
        np.testing.assert_allclose(tw[:3], twist[:3], atol=1e-6)  # no rotation at the goal: same v everywhere
        np.testing.assert_allclose(tw[3:], 0.0, atol=1e-6)


def test_unreachable_carry_is_refused(setup):
    cell, start, T0, G = setup
    far = T0.copy()
    far[2, 3] += 1.2
    with pytest.raises((UnreachableTarget, PlanningError)):
        carry(cell, ARMS, G, start, T0, far, rng=np.random.default_rng(0), limits=CarryLimits(a_lin=2.0))


def test_grasp_must_match_the_start_state(setup):
    cell, start, T0, G = setup
    moved = T0.copy()
    moved[0, 3] += 0.01
    with pytest.raises(PlanningError, match="tool_T_object"):
        carry(cell, ARMS, G, start, moved, T0, rng=np.random.default_rng(0))


def test_zero_length_carry_is_a_hold(setup):
    cell, start, T0, G = setup
    res = carry(cell, ARMS, G, start, T0, T0, rng=np.random.default_rng(0))
    assert res.duration == 0.0
    np.testing.assert_allclose(res.trajectory.end_state.q, start.q)




def test_off_plane_two_arm_toss_plans_and_lands():
    """A target 0.16 m off the arms' symmetry plane (the general two-arm release, no mirror): the run-up
    respects the joint limits (planned at all), and the parcel lands where predicted."""
    from impactctl.pipeline import plan_loaded, run_planned

    cell = load_robot("dual_panda")
    planned = plan_loaded(parse_taskfile(OFF_PLANE_TOSS), cell, 0)
    assert planned.failure is None
    toss = planned.plan.steps[1]
    lim = cell.limits(list(ARMS))
    traj = planned.plan.pieces["left"][-1].trajectory  # the run-up ends at the release (stacked arms)
    _, _, QD, QDD = traj.sample(1e-3)
    assert np.all(np.abs(QD) <= lim.v_max * (1 + 1e-9)) and np.all(np.abs(QDD) <= lim.a_max * (1 + 1e-9))
    assert abs(toss.prediction["predicted_landing_position"][1] + 0.16) < 1e-3
    # after the release both arms follow the toss's post-release leg to rest (flight and leg checked), then retreat
    phases = [p for p in planned.plan.pieces["left"] if p.step_index == 1]
    assert [p.phase for p in phases][-2:] == ["brake", "retreat"] and phases[-2].robots == ARMS
    np.testing.assert_allclose(phases[-2].trajectory.end_state.qd, 0.0, atol=1e-9)
    run = run_planned(planned)
    step = run.report.steps[1]
    assert run.success, step.message
    # measured 1.5 mm (seed 0; 2.5 mm with the release candidate chosen before the post-release legs were
    # checked from the run-up's end, 4.3 mm while the squeeze loop regulated each pad on its own; p90 over the
    # dual_toss family 1.5-2 mm): 3 mm leaves 2x for the platform's floating point; the step's tolerance is 30 mm
    assert step.outcome["landing_error_m"] < 3e-3


OBSTACLE_ABOVE = """
cell: dual_panda
objects:
  parcel: {size: [0.10, 0.20, 0.16], mass: 0.5, pose: {position: [0.45, 0.0, 0.08]}}
fixtures:
  table: {kind: box, size: [0.43, 0.80, 0.02], pose: {position: [0.44, 0.0, -0.01]}}
  shelf: {kind: box, size: [0.08, 0.08, 0.04], pose: {position: [0.45, 0.0, 0.23]}}
steps:
  - {skill: grab, robots: [left, right], object: parcel, lift_height: 0.10}
"""


def test_carry_through_an_obstacle_is_refused():
    """The lift carries the parcel into a shelf 5 cm above it: the carry is collision-checked like every leg
    and the plan fails naming the collision (no candidate is clear)."""
    from impactctl.pipeline import plan_loaded

    planned = plan_loaded(parse_taskfile(OBSTACLE_ABOVE), load_robot("dual_panda"), 0)
    assert planned.failure is not None
    assert "collides" in planned.failure.message and "shelf <-> parcel" in planned.failure.message
    # without the shelf the same lift plans
    clear = OBSTACLE_ABOVE.replace("  shelf:", "  # shelf:")
    assert plan_loaded(parse_taskfile(clear), load_robot("dual_panda"), 0).failure is None


def test_runup_profile_accelerates_from_rest_into_the_release():
    from impactctl.planning.run_up import runup_profile, runup_time

    q_r = np.array([0.1, -0.5, 0.2, -1.5, 0.0, 1.6, 0.7])
    qd_r = np.array([1.0, -0.4, 0.3, 0.8, 0.0, -1.1, 0.2])
    a_max = np.array([15, 7.5, 10, 12.5, 15, 20, 20], dtype=float)
    tau = runup_time(JointState(q_r, qd_r), a_max, 0.5)
    assert tau == pytest.approx(np.max(np.abs(qd_r) / (0.5 * a_max)))
    seg = runup_profile(q_r, qd_r, tau)
    np.testing.assert_allclose(seg.start_state.qd, 0.0, atol=1e-15)
    np.testing.assert_allclose(seg.end_state.q, q_r, atol=1e-12)
    np.testing.assert_allclose(seg.end_state.qd, qd_r, atol=1e-12)
    _, _, _, QDD = Trajectory((seg,)).sample(1e-3)
    assert np.all(np.abs(QDD) <= 0.5 * a_max * (1 + 1e-9))
    j = int(np.argmax(np.abs(qd_r) / a_max))  # the binding joint rides its fraction of the limit
    assert np.abs(QDD[:, j]).max() == pytest.approx(0.5 * a_max[j])


def test_two_arm_release_checks_the_flight_and_gives_both_arms_a_leg_to_rest():
    """The two-arm release clearance (skills/toss_two_arm.py) calls the one-arm machinery for the pair: a flight
    through a wall is refused naming it; a clear one gets a post-release leg of both arms (14 DoF) from the
    release state to rest, both arms braking (the stacked legs reproduce each arm's own leg exactly)."""
    from impactctl.planning.braking import braking_trajectory
    from impactctl.robot.collision import fixture_geometries
    from impactctl.skills.toss_two_arm import TwoArmClearance, stack_legs

    cell = load_robot("dual_panda")
    arms = [cell.arms[a] for a in ARMS]
    wall = OFF_PLANE_TOSS.replace("  floor:", "  wall: {kind: box, size: [0.02, 1.0, 1.0], "
                                  "pose: {position: [0.56, 0.0, 0.3]}}\n  floor:")
    q = np.concatenate([A.home for A in arms])
    qd = np.concatenate([np.array([0.3, -0.5, 0.1, 0.8, 0.0, -0.6, 0.2])] * 2)
    state = JointState(q, qd)
    T_release = np.eye(4)
    T_release[:3, 3] = [0.42, -0.03, 0.30]
    twist = np.array([1.2, -0.3, 1.0, 0.0, 0.0, 0.0])
    size, inertia = np.array([0.13, 0.22, 0.14]), np.array([0.003, 0.001, 0.002])
    grasps = [np.eye(4), np.eye(4)]
    a_brake = 0.9 * cell.limits(list(ARMS)).a_max

    def clearance(text: str) -> TwoArmClearance:
        return TwoArmClearance(arms, ARMS, None, None, fixture_geometries(parse_taskfile(text).fixtures), -0.5,
                               size, inertia, grasps, a_brake)

    why = clearance(wall).refusal(state, T_release, twist, 0.40)
    assert why is not None and "the parcel's flight meets wall" in why
    clear = clearance(OFF_PLANE_TOSS)
    assert clear.refusal(state, T_release, twist, 0.40) is None
    leg = clear.leg_after(state)
    assert leg is not None and leg.dof == 14
    np.testing.assert_allclose(leg.start_state.q, q, atol=1e-12)
    np.testing.assert_allclose(leg.start_state.qd, qd, atol=1e-12)
    np.testing.assert_allclose(leg.end_state.qd, 0.0, atol=1e-12)
    # stacking legs of different lengths: each arm's own leg, at rest once it is over
    legs = [braking_trajectory(JointState(q[:7], qd[:7]), a_brake[:7]),
            braking_trajectory(JointState(q[7:], 2 * qd[7:]), a_brake[7:])]
    both = stack_legs(legs)
    assert both.duration == pytest.approx(max(leg.duration for leg in legs), abs=1e-12)
    np.testing.assert_allclose(both.end_state.qd, 0.0, atol=1e-10)
    ts = np.linspace(0.0, both.duration, 57)
    for part, sl in zip(legs, (slice(0, 7), slice(7, 14)), strict=True):
        got_q, got_qd, _ = both.at_time(ts)
        want_q, want_qd, _ = part.at_time(np.minimum(ts, part.duration))
        np.testing.assert_allclose(got_q[:, sl], want_q, atol=1e-10)
        np.testing.assert_allclose(got_qd[:, sl], np.where((ts > part.duration)[:, None], 0.0, want_qd), atol=1e-10)


def test_a_release_the_follower_cannot_reach_refuses_that_candidate_only():
    """box_grab_toss at integration: the pair's run-up to one release candidate left the follower's IK, and the
    UnreachableTarget escaped the clearance check and ended the whole plan (exit 2) instead of refusing that
    candidate as the sequencer's carry does."""
    from impactctl.errors import UnreachableTarget
    from impactctl.robot.collision import fixture_geometries
    from impactctl.skills.toss_two_arm import TwoArmClearance

    cell = load_robot("dual_panda")
    arms = [cell.arms[a] for a in ARMS]
    state = JointState(np.concatenate([A.home for A in arms]), np.zeros(14))
    T_release = np.eye(4)
    T_release[:3, 3] = [0.42, -0.03, 0.30]

    def unreachable(release: JointState) -> JointState:
        raise UnreachableTarget("arm right cannot follow the carried object at t = 0.368 s: no IK solution")

    clearance = TwoArmClearance(arms, ARMS, None, None, fixture_geometries(parse_taskfile(OFF_PLANE_TOSS).fixtures),
                                -0.5, np.array([0.13, 0.22, 0.14]), np.array([0.003, 0.001, 0.002]),
                                [np.eye(4), np.eye(4)], 0.9 * cell.limits(list(ARMS)).a_max, unreachable)
    why = clearance.refusal(state, T_release, np.array([1.2, -0.3, 1.0, 0.0, 0.0, 0.0]), 0.40)
    assert why is not None and "cannot follow the carried object" in why
