"""The via-point velocity of the straight pick/place legs (impactctl.skills.approach)."""

import numpy as np

from impactctl.robot import load_robot
from impactctl.skills.approach import (
    LIMIT_MARGIN_RAD,
    SHARE,
    STRAIGHT_TOL_M,
    chord_deviation,
    chord_velocity,
    straight_pairs,
)


def test_chord_velocity_stops_every_joint_within_its_share_of_the_leg():
    arm = load_robot("panda").arms["panda"]
    q0 = np.array(arm.home, dtype=float)
    q1 = q0 + np.array([0.02, -0.05, 0.01, 0.08, 0.0, -0.03, 0.01])
    a = 0.9 * arm.limits.a_max
    qd = chord_velocity(arm, q0, q1, a)
    dq = q1 - q0
    np.testing.assert_allclose(np.cross(qd[:3], dq[:3]), 0.0, atol=1e-12)  # along the chord
    assert np.all(np.sign(qd[dq != 0]) == np.sign(dq[dq != 0]))
    room = (qd**2 / (2 * SHARE * a))[dq != 0] / np.abs(dq[dq != 0])  # stopping distance / the joint's travel
    speed = np.abs(qd) / (SHARE * arm.limits.v_max)
    tool = np.linalg.norm(arm.twist(q0, qd)[:3]) / (SHARE * arm.ee_v_max)
    assert np.max(room) <= 1 + 1e-9 and np.max(speed) <= 1 + 1e-9 and tool <= 1 + 1e-9
    assert np.isclose(max(np.max(room), np.max(speed), tool), 1.0)  # the largest the bounds allow
    np.testing.assert_array_equal(chord_velocity(arm, q0, q0, a), 0.0)


def test_a_pair_on_another_ik_branch_is_no_straight_leg():
    arm = load_robot("panda").arms["panda"]
    q0 = np.array(arm.home, dtype=float)
    near = q0 + np.array([0.0, 0.02, 0.0, 0.04, 0.0, -0.02, 0.0])
    other = q0 + np.array([1.2, 0.3, -1.0, 0.5, 1.5, 0.2, -0.4])
    assert chord_deviation(arm, q0, near) < 1e-3 < STRAIGHT_TOL_M < chord_deviation(arm, q0, other)
    assert straight_pairs(arm, [(q0, other), (q0, near)]) == [(q0, near)]
    assert straight_pairs(arm, [(q0, other)]) == [(q0, other)]  # none straight: all of them


def test_a_moving_via_point_next_to_a_position_limit_keeps_its_run_in_and_braking_room():
    """benchmarks/long.py at integration: a pre-grasp at joint 2's lower limit was passed at 1.7 rad/s away from
    it, a state only reachable from beyond the limit (the planner's leg to it timed out). The pre-grasp's speed
    leaves the room it was accelerated in behind it, a lift's the room it brakes in ahead of it."""
    arm = load_robot("panda").arms["panda"]
    lim = arm.limits
    a = 0.9 * lim.a_max
    q0 = np.array(arm.home, dtype=float)
    q0[1] = lim.q_min[1] + 0.025  # 5 mrad of room behind beyond the margin
    q1 = q0 + np.array([0.0, 0.08, 0.0, 0.05, 0.0, -0.03, 0.0])  # joint 2 moves away from its lower limit
    qd = chord_velocity(arm, q0, q1, a)
    run_in = qd[1] ** 2 / (2 * SHARE * a[1])  # the distance joint 2 was accelerated in before q0
    assert 0 < qd[1] and run_in <= 0.025 - LIMIT_MARGIN_RAD + 1e-12
    assert np.isclose(run_in, 0.025 - LIMIT_MARGIN_RAD)  # the binding bound here
    # the same leg read backwards is a lift ending at q0, going on towards the limit: it must stop before it
    up = chord_velocity(arm, q1, q0, a, at_start=False)
    np.testing.assert_allclose(up, -qd, atol=1e-12)
    # away from every limit the room bound does not bind
    free = chord_velocity(arm, np.array(arm.home, dtype=float), np.array(arm.home, dtype=float) + (q1 - q0), a)
    assert np.abs(free[1]) > np.abs(qd[1])
