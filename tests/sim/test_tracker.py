"""The tracking QP (eq. 23) on its own, without PyBullet: limits hold, failures are named."""

from __future__ import annotations

import numpy as np
import pytest

from impactctl.errors import TrackingError
from impactctl.sim.tracker import TrackedArm, build_tracker, tracked_arms
from impactctl.types import JointLimits

DT = 1e-3
TOL = 1e-6


@pytest.fixture(scope="module")
def arm(panda_cell):
    return panda_cell.arms["panda"]


def _tracker(arm, limits=None, **kw):
    return build_tracker(TrackedArm("panda", arm.model, limits or arm.limits, arm.tool_frame_id), dt=DT, **kw)


def _check_limits(tr, arm, q, qd, out, qdd_prev):
    lim = tr.limits
    x = out.qdd
    assert np.all(np.abs(x) <= lim.a_max + TOL)
    q_next = q + qd * DT + 0.5 * x * DT**2
    assert np.all(q_next <= lim.q_max + TOL) and np.all(q_next >= lim.q_min - TOL)
    v_next = qd + x * DT
    assert np.all(np.abs(v_next) <= lim.v_max + 1e-6)
    if qdd_prev is not None:
        assert np.all(np.abs(x - qdd_prev) <= lim.j_max * DT + 1e-5)
    M = arm.mass_matrix(q)
    h = arm.nonlinear_effects(q, qd)
    tau = M @ x + h
    assert np.allclose(tau, out.tau, atol=1e-9)
    assert np.all(np.abs(tau) <= lim.tau_max + 1e-4)


def test_limits_hold_on_random_demanding_states(arm):
    rng = np.random.default_rng(3)
    tr = _tracker(arm)
    lim = arm.limits
    n_bound = 0
    for k in range(300):
        q = rng.uniform(lim.q_min + 0.01, lim.q_max - 0.01)
        # states the limits can still recover from: inside the braking curve towards either limit
        room = np.sqrt(2 * 0.5 * lim.a_max * np.minimum(lim.q_max - q, q - lim.q_min)) * 0.8
        qd = rng.uniform(-1, 1, 7) * np.minimum(0.9 * lim.v_max, room)
        q_ref = q + rng.normal(0, 0.3, 7)  # far references: q̈_d far outside the box
        qd_ref = rng.uniform(-1, 1, 7) * lim.v_max
        qdd_ref = rng.normal(0, 20, 7)
        prev = None if k % 5 == 0 else rng.uniform(-0.5, 0.5) * lim.a_max
        tr.reset(prev)
        out = tr.step(k, q, qd, q_ref, qd_ref, qdd_ref)
        _check_limits(tr, arm, q, qd, out, prev)
        n_bound += not np.allclose(out.qdd, out.qdd_desired, atol=1e-6)
    assert n_bound > 250  # the test really exercises active constraints


def test_unconstrained_solution_is_the_target(arm):
    tr = _tracker(arm)
    fast = _tracker(arm, skip_unconstrained=True)
    q = arm.home.copy()
    qd = np.full(7, 0.1)
    qdd_ref = np.full(7, 0.5)
    q_ref = q + 1e-3
    for t in (tr, fast):
        t.reset(None)
    a = tr.step(0, q, qd, q_ref, qd, qdd_ref)
    b = fast.step(0, q, qd, q_ref, qd, qdd_ref)
    expected = qdd_ref - 400.0 * (q - q_ref)  # Eq. 23 with qd = qd_ref
    assert b.status == "unconstrained" and a.status == "solved"
    assert np.allclose(b.qdd, expected, atol=1e-12)
    assert np.allclose(a.qdd, expected, atol=1e-4)


def test_position_limit_is_enforced_with_braking(arm):
    """A reference far past q_max: the integrated joint stops inside the limit, never beyond."""
    tr = _tracker(arm)
    lim = arm.limits
    q = arm.home.copy()
    qd = np.zeros(7)
    q_ref = q.copy()
    q_ref[0] = lim.q_max[0] + 1.0
    peak = -np.inf
    for k in range(3000):
        out = tr.step(k, q, qd, q_ref, np.zeros(7), np.zeros(7))
        q, qd = q + qd * DT + 0.5 * out.qdd * DT**2, qd + out.qdd * DT
        peak = max(peak, q[0])
        assert np.all(np.abs(qd) <= lim.v_max + 1e-6)
    assert peak <= lim.q_max[0] + 1e-9
    assert q[0] > lim.q_max[0] - 0.02  # and it gets close (the margin is not overly conservative)
    assert abs(qd[0]) < 1e-3


def test_torque_limit_binds(arm):
    lim = arm.limits
    q = arm.home.copy()
    qd = np.zeros(7)
    demand = np.array([15, -7.5, 10, -12.5, 15, 20, 20.0])
    h = arm.nonlinear_effects(q, qd)
    need = arm.mass_matrix(q) @ demand + h
    tau_max = np.maximum(np.abs(h) + 0.5, 0.5 * np.abs(need))  # feasible at rest, too tight for the demand
    tight = JointLimits(lim.q_min, lim.q_max, lim.v_max, lim.a_max, lim.j_max, tau_max, lim.names)
    out = _tracker(arm, tight).step(0, q, qd, q, qd, demand)
    tau = arm.mass_matrix(q) @ out.qdd + h
    assert np.all(np.abs(tau) <= tau_max + 1e-4)
    assert np.any(np.isclose(np.abs(tau), tau_max, atol=1e-3))  # it is active
    assert not np.allclose(out.qdd, demand, atol=1e-2)


def test_infeasible_torque_raises_with_tick_and_constraint(arm):
    lim = arm.limits
    weak = JointLimits(lim.q_min, lim.q_max, lim.v_max, lim.a_max, lim.j_max, np.full(7, 0.5), lim.names)
    tr = _tracker(arm, weak)
    q = arm.home.copy()  # gravity needs ~tens of N m at joints 2 and 4
    with pytest.raises(TrackingError) as info:
        tr.step(17, q, np.zeros(7), q, np.zeros(7), np.zeros(7))
    assert info.value.tick == 17
    assert info.value.constraint == "torque"
    assert "tick 17" in str(info.value)


def test_state_past_the_braking_curve_brakes_within_jerk(arm):
    """At the velocity limit while still accelerating: no infeasibility, the hardest braking jerk allows."""
    tr = _tracker(arm)
    lim = arm.limits
    q = arm.home.copy()
    qd = np.zeros(7)
    qd[1] = 1.2 * lim.v_max[1]  # beyond the limit (e.g. after an impact) ...
    prev = np.where(np.arange(7) == 1, lim.a_max[1], 0.0)  # ... and still accelerating at a_max
    tr.reset(prev)
    out = tr.step(5, q, qd, q, qd, np.zeros(7))
    assert np.isclose(out.qdd[1], prev[1] - lim.j_max[1] * DT)  # brakes as hard as the jerk limit allows
    assert np.all(np.abs(out.qdd - prev) <= lim.j_max * DT + 1e-9)


@pytest.mark.parametrize("which", [0, 1, 2, 3, 4])
def test_nan_input_raises(arm, which):
    tr = _tracker(arm)
    vecs = [arm.home.copy(), np.zeros(7), arm.home.copy(), np.zeros(7), np.zeros(7)]
    vecs[which][3] = np.nan
    with pytest.raises(TrackingError) as info:
        tr.step(2, *vecs)
    assert info.value.constraint == "input" and info.value.tick == 2


def test_payload_adds_its_weight_at_the_tool(arm):
    """With a point-like payload at the tool point: Δτ = −J_vᵀ m g (independent formula)."""
    tr = _tracker(arm)
    q = np.array([0.3, -0.5, 0.2, -2.0, 0.1, 1.8, 0.5])
    zero = np.zeros(7)
    tau0 = tr.step(0, q, zero, q, zero, zero).tau
    m = 0.8
    tr.set_payload("panda", m, [1e-9] * 3, np.eye(4))
    tr.reset(None)
    tau1 = tr.step(1, q, zero, q, zero, zero).tau
    J = arm.jacobian(q)[:3]
    expected = -J.T @ (m * np.array([0.0, 0.0, -9.81]))
    assert np.allclose(tau1 - tau0, expected, atol=1e-6)
    tr.clear_payload("panda")
    tr.reset(None)
    assert np.allclose(tr.step(2, q, zero, q, zero, zero).tau, tau0, atol=1e-9)


def test_stacked_dual_arm_qp_is_block_diagonal(dual_cell):
    """One stacked QP for two arms gives each arm the solution of its own QP."""
    both = build_tracker(tracked_arms(dual_cell), dt=DT)
    left = build_tracker(tracked_arms(dual_cell, ["left"]), dt=DT)
    right = build_tracker(tracked_arms(dual_cell, ["right"]), dt=DT)
    rng = np.random.default_rng(0)
    q = dual_cell.home() + rng.normal(0, 0.1, 14)
    qd = rng.normal(0, 0.5, 14)
    q_ref = q + rng.normal(0, 0.05, 14)
    out = both.step(0, q, qd, q_ref, np.zeros(14), np.zeros(14))
    a = left.step(0, q[:7], qd[:7], q_ref[:7], np.zeros(7), np.zeros(7))
    b = right.step(0, q[7:], qd[7:], q_ref[7:], np.zeros(7), np.zeros(7))
    assert np.allclose(out.qdd, np.concatenate([a.qdd, b.qdd]), atol=1e-3)
    assert np.allclose(out.tau, np.concatenate([a.tau, b.tau]), rtol=1e-3, atol=1e-3)


def test_bad_gains_rejected(arm):
    with pytest.raises(TrackingError):
        _tracker(arm, kp=np.nan)
    with pytest.raises(TrackingError):
        _tracker(arm, kd=-1.0)


def test_feed_forward_of_the_wrong_length_is_a_tracking_error(arm):
    tr = _tracker(arm)
    q = arm.home.copy()
    with pytest.raises(TrackingError, match="tau_ff has 3 entries, expected 7") as info:
        tr.step(4, q, np.zeros(7), q, np.zeros(7), np.zeros(7), np.zeros(3))
    assert info.value.constraint == "input" and info.value.tick == 4


def _brake_towards_q_max(arm, braking_fraction: float) -> float:
    """Largest |e_q| of joint 1 tracking a plan that brakes at the plans' share of a_max (0.9) from 2 rad/s
    to rest 0.02 rad inside q_max (the shape of a toss's braking leg near a limit)."""
    share = 0.9
    lim = arm.limits
    a_b = share * lim.a_max[0]
    v0, stop = 2.0, lim.q_max[0] - 0.02
    q0 = stop - v0**2 / (2.0 * a_b)
    t_stop = v0 / a_b
    tr = _tracker(arm, braking_fraction=braking_fraction)
    q, qd = arm.home.copy(), np.zeros(7)
    q[0], qd[0] = q0, v0
    tr.reset(np.r_[-a_b, np.zeros(6)])
    worst = 0.0
    for k in range(int(0.4 / DT)):
        t = min(k * DT, t_stop)
        q_ref, qd_ref, qdd_ref = arm.home.copy(), np.zeros(7), np.zeros(7)
        q_ref[0], qd_ref[0] = q0 + v0 * t - 0.5 * a_b * t**2, v0 - a_b * t
        qdd_ref[0] = -a_b if k * DT < t_stop else 0.0
        worst = max(worst, abs(q[0] - q_ref[0]))
        out = tr.step(k, q, qd, q_ref, qd_ref, qdd_ref)
        q, qd = q + qd * DT + 0.5 * out.qdd * DT**2, qd + out.qdd * DT
        assert q[0] <= lim.q_max[0] + 1e-9
    return worst


def test_braking_margin_at_the_plans_share_follows_a_plan_braking_near_a_limit(arm):
    """One acceleration budget: the default braking margin is the plans' share of a_max (impactctl.budget),
    so a plan braking at 0.9 a_max towards a limit is followed; a margin at half of a_max brakes early."""
    from impactctl.budget import ACCELERATION_SHARE

    assert _tracker(arm).braking_fraction == ACCELERATION_SHARE
    followed = _brake_towards_q_max(arm, ACCELERATION_SHARE)
    early = _brake_towards_q_max(arm, 0.5)
    print(f"braking leg near q_max: |e_q| {followed:.2e} rad (margin {ACCELERATION_SHARE}), {early:.2e} rad (0.5)")
    assert followed <= 1e-3  # measured 3.3e-4 rad: the lag after the plan's own stop (its acceleration step)
    assert early >= 5 * followed  # measured 4.7e-3 rad


def test_bounds_away_from_the_limits_are_the_full_formulas_bit_for_bit(arm, monkeypatch):
    """The calm-state shortcut of the bounds (state bounds inactive) and the per-joint formulas of the joints
    near a limit return exactly what the full position, velocity, acceleration and jerk formulas give on
    every joint at once (the vector arithmetic), on random states near and far from the limits; the formulas
    are evaluated for the joints that are not calm, and only for them (none in a calm state: the shortcut)."""
    rng = np.random.default_rng(11)
    fast, full = _tracker(arm), _tracker(arm)
    centre, half, v_c = full._calm
    lim = arm.limits
    evaluated: list[int] = []  # the signed entries of the per-joint formulas evaluated ([:n] q̈, [n:] −q̈)
    bound = fast._signed_state_bound

    def counted(i: int, u: float, vel: float) -> float:
        evaluated.append(i)
        return bound(i, u, vel)

    monkeypatch.setattr(fast, "_signed_state_bound", counted)
    calm = mixed = 0
    for k in range(2000):
        q = rng.uniform(lim.q_min, lim.q_max)
        qd = rng.uniform(-1, 1, 7) * lim.v_max * rng.choice([0.3, 1.0])
        prev = None if k % 7 == 0 else rng.uniform(-1, 1, 7) * lim.a_max
        fast.reset(prev)
        full.reset(prev)
        evaluated.clear()
        lo, hi, empty = fast._combined_bounds(q, qd)
        lo_ref, hi_ref = full._vector_bounds(q, qd)
        assert np.array_equal(lo, lo_ref) and np.array_equal(hi, hi_ref)
        assert empty == bool((lo_ref > hi_ref + 1e-9).any())
        joint_calm = (np.abs(qd) <= v_c) & (np.abs(q - centre) <= half)
        restless = np.flatnonzero(~joint_calm).tolist()
        assert sorted(evaluated) == restless + [7 + j for j in restless]  # calm state: nothing evaluated
        calm += bool(joint_calm.all())
        mixed += 0 < joint_calm.sum() < 7
    assert 100 < calm < 1900 and mixed > 500  # every path is exercised


def test_per_joint_bounds_are_the_vector_formulas_bit_for_bit_beyond_the_limits(panda_cell):
    """The stacked dual-arm tracker, states up to and beyond the limits (an impact's velocity jump, a joint
    past its range): the per-joint bounds of the joints that are not calm are the vector formulas' bits, and
    the empty-box test (lo > hi + 1e-9 on the joints computed) answers as the vectors' test over every joint."""
    arms = tracked_arms(panda_cell) * 2
    arms = [TrackedArm(f"arm{i}", a.model, a.limits, a.tool_frame_id) for i, a in enumerate(arms)]
    fast, full = (build_tracker(arms, dt=DT) for _ in range(2))
    lim = fast.limits
    rng = np.random.default_rng(12)
    span = lim.q_max - lim.q_min
    emptied = 0
    for k in range(3000):
        near = rng.random(14) < 0.3  # about a third of the joints near or past a limit
        q = np.where(near, np.where(rng.random(14) < 0.5, lim.q_min, lim.q_max) + rng.normal(0, 0.05, 14) * span,
                     rng.uniform(lim.q_min, lim.q_max))
        qd = rng.uniform(-1.3, 1.3, 14) * lim.v_max * np.where(near, 1.0, 0.2)
        prev = None if k % 5 == 0 else rng.uniform(-1, 1, 14) * lim.a_max
        fast.reset(prev)
        full.reset(prev)
        lo, hi, empty = fast._combined_bounds(q, qd)
        lo_ref, hi_ref = full._vector_bounds(q, qd)
        assert np.array_equal(lo, lo_ref) and np.array_equal(hi, hi_ref), k
        assert empty == bool((lo_ref > hi_ref + 1e-9).any()), k
        emptied += empty
    print(f"{emptied} of 3000 states with an empty box")
    assert 100 < emptied < 2900  # measured 680: both answers of the empty-box test are exercised
