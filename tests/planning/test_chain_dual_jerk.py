"""Chaining through via-points (plan_through), dual-arm stacked planning, jerk-limited retiming."""

from __future__ import annotations

import numpy as np
import pytest

from impactctl.planning import BiRRT, PlannerOptions, PlanStatus, plan_through, stacked_validity
from impactctl.types import JointLimits, JointState

from .scenes import GOAL_Q, PANDA, START_Q, V_MAX, assert_valid_along, assert_within_limits, wall

RES = 0.05
OPTS = PlannerOptions(edge_resolution_rad=RES, shortcut_iterations=64, time_budget_s=5.0)


def test_plan_through_passes_each_via_point_exactly_and_ends_at_rest():
    rng = np.random.default_rng(1)
    start = JointState(START_Q)
    via1 = [JointState(np.array([0.6, 0.8, -0.8, -1.2, 0.5, 1.5, 0.3]), 0.4 * V_MAX * np.array([1, 0, -1, 0, 1, 0, 1])),
            JointState(np.array([1.2, 0.2, -1.6, -2.0, 1.0, 2.0, -0.5]), 0.3 * V_MAX)]
    via2 = [JointState(np.array([-1.0, -0.5, 0.5, -2.5, -1.0, 1.0, 1.0]), -0.2 * V_MAX)]
    final = JointState(GOAL_Q)  # a safe state at rest
    out = plan_through(start, [via1, via2], final, PANDA, wall(0.6, margin=RES), rng, OPTS)
    assert out.found and out.status is PlanStatus.FOUND and out.failed_leg is None
    traj = out.trajectory
    assert len(out.legs) == 3 and len(out.via_times) == 2 and len(out.via_choices) == 2
    assert 0.0 < out.via_times[0] < out.via_times[1] < traj.duration
    for t, choice, cands in zip(out.via_times, out.via_choices, [via1, via2], strict=True):
        s = traj.state_at(t)
        np.testing.assert_allclose(s.q, cands[choice].q, atol=1e-9, rtol=0)
        np.testing.assert_allclose(s.qd, cands[choice].qd, atol=1e-9, rtol=0)
    # Each leg starts at the previous leg's exact end state; the whole is one continuous trajectory.
    for a, b in zip(out.legs[:-1], out.legs[1:], strict=True):
        np.testing.assert_allclose(b.trajectory.start_state.q, a.trajectory.end_state.q, atol=1e-9, rtol=0)
        np.testing.assert_allclose(b.trajectory.start_state.qd, a.trajectory.end_state.qd, atol=1e-9, rtol=0)
    end = traj.end_state
    np.testing.assert_allclose(end.q, final.q, atol=1e-9, rtol=0)
    np.testing.assert_allclose(end.qd, 0.0, atol=1e-9)
    assert out.duration == pytest.approx(sum(leg.trajectory.duration for leg in out.legs), rel=1e-12)
    assert out.lower_bound <= out.duration
    assert_within_limits(traj, PANDA)
    assert_valid_along(traj, wall(0.6))
    assert out.to_dict()["via_choices"] == list(out.via_choices)


def test_plan_through_reports_the_failing_leg():
    rng = np.random.default_rng(0)
    bad = JointState(np.array([0.0, -1.0, 1.0, -1.5, 0.0, 1.5, 0.0]))  # inside the wall
    out = plan_through(JointState(START_Q), [[bad]], JointState(GOAL_Q), PANDA, wall(0.6), rng, OPTS)
    assert not out.found and out.status is PlanStatus.GOAL_INVALID and out.failed_leg == 0
    assert out.trajectory is None and len(out.legs) == 1


def test_dual_arm_stacked_plan_arrives_at_shared_via_point_at_once():
    # Two Panda arms in the stacked 14-DoF space: each arm has its own wall (joint 1 of the right arm
    # is blocked around 0 except a gap), and a coupling constraint keeps the two joint-1 angles apart
    # (a stand-in for arm-arm collision). The shared via-point is one 14-DoF state.
    lim = JointLimits.stack(PANDA, PANDA)
    left_free = lambda q: True  # noqa: E731
    right_wall = wall(0.6, margin=RES)

    def apart(parts) -> bool:
        return abs(parts[0][0] - parts[1][0]) > 0.3 - RES

    is_valid = stacked_validity([left_free, right_wall], [7, 7], pair_check=apart)
    start = JointState.concat(JointState(START_Q + np.array([0.6, 0, 0, 0, 0, 0, 0])), JointState(START_Q))
    via_l = JointState(np.array([2.3, 0.5, 0.3, -1.0, 0.2, 1.0, 0.1]), 0.3 * V_MAX)
    via_r = JointState(np.array([1.5, 0.8, -0.8, -1.5, 0.5, 1.5, 0.0]), -0.3 * V_MAX)
    via = JointState.concat(via_l, via_r)
    rest = JointState.concat(JointState(GOAL_Q), JointState(GOAL_Q - np.array([0.6, 0, 0, 0, 0, 0, 0])))
    out = plan_through(start, [[via]], rest, lim, is_valid, np.random.default_rng(2), OPTS)
    assert out.found
    t_via = out.via_times[0]
    left, right = out.trajectory.state_at(t_via).split([7, 7])
    for arm, want in ((left, via_l), (right, via_r)):  # both arms are there at the same instant
        np.testing.assert_allclose(arm.q, want.q, atol=1e-9, rtol=0)
        np.testing.assert_allclose(arm.qd, want.qd, atol=1e-9, rtol=0)
    # DoF synchronisation: at a slightly earlier time neither arm has arrived yet.
    l2, r2 = out.trajectory.state_at(t_via - 0.01).split([7, 7])
    assert np.abs(l2.q - via_l.q).max() > 1e-4 and np.abs(r2.q - via_r.q).max() > 1e-4
    assert_within_limits(out.trajectory, lim)
    true_valid = stacked_validity([left_free, wall(0.6)], [7, 7], pair_check=lambda p: abs(p[0][0] - p[1][0]) > 0.3)
    assert_valid_along(out.trajectory, true_valid)


def test_jerk_limited_mode_retimes_and_stays_valid():
    rng = np.random.default_rng(4)
    start = JointState(START_Q, 0.2 * V_MAX, np.zeros(7))
    goal = JointState(GOAL_Q, -0.3 * V_MAX)
    opts = PlannerOptions(steering="ruckig", edge_resolution_rad=RES, shortcut_iterations=64, time_budget_s=5.0)
    res = BiRRT(PANDA, wall(0.6, margin=RES), opts).plan(start, [goal], rng)
    assert res.found and res.jerk_limited_duration is not None
    traj = res.trajectory
    assert traj.order == 3 and res.jerk_limited_duration == pytest.approx(traj.duration, rel=1e-12)
    assert res.jerk_limited_duration >= res.lower_bound
    assert_within_limits(traj, PANDA)
    for seg in traj.segments:  # jerk = 6 c3 on every cubic piece
        assert np.all(np.abs(6.0 * seg.coeffs[..., 3]) <= PANDA.j_max * (1 + 1e-9))
    assert_valid_along(traj, wall(0.6))
    end = traj.end_state  # Ruckig meets its targets to ~1e-9, not bit-exactly
    np.testing.assert_allclose(end.q, goal.q, atol=1e-8, rtol=0)
    np.testing.assert_allclose(end.qd, goal.qd, atol=1e-8, rtol=0)
    np.testing.assert_allclose(end.qdd, 0.0, atol=1e-7)
    s = traj.start_state
    np.testing.assert_allclose(s.q, start.q, atol=1e-12, rtol=0)
    np.testing.assert_allclose(s.qd, start.qd, atol=1e-12, rtol=0)
