"""7-DoF DIMIT steering with Panda limits: synchronisation vs Ruckig, segments, limits, errors."""

import numpy as np
import pytest

from impactctl.errors import SteeringError
from impactctl.steering import Segment, dimit
from impactctl.steering.profile1d import fixed_time_core, profile_state
from impactctl.types import JointLimits, JointState

from .conftest import A_MAX, Q_MAX, Q_MIN, V_MAX, ruckig_durations


def _random(rng, n):
    q0 = rng.uniform(Q_MIN, Q_MAX, (n, 7))
    q1 = rng.uniform(Q_MIN, Q_MAX, (n, 7))
    v0 = rng.uniform(-V_MAX, V_MAX, (n, 7))
    v1 = rng.uniform(-V_MAX, V_MAX, (n, 7))
    return q0, v0, q1, v1


def _blocked_cases(rng, n):
    """Joint 0 has an infeasible interval that contains the other joints' minimum time."""
    q0, v0, q1, v1 = _random(rng, n)
    v0[:, 0] = rng.uniform(0.5, 1.0, n) * V_MAX[0]
    v1[:, 0] = rng.uniform(0.5, 1.0, n) * V_MAX[0]
    d_lo = (v0[:, 0] + v1[:, 0]) * np.abs(v1[:, 0] - v0[:, 0]) / (2 * A_MAX[0])
    d_pk = (v0[:, 0] ** 2 + v1[:, 0] ** 2) / (2 * A_MAX[0])
    q1[:, 0] = q0[:, 0] + d_lo + rng.uniform(0.05, 0.95, n) * (d_pk - d_lo)
    lo, hi = dimit.infeasible_interval(q0[:, 0], v0[:, 0], q1[:, 0], v1[:, 0], V_MAX[0], A_MAX[0])
    # Joint 1 rest-to-rest with minimum time inside joint 0's interval (bang-bang: d = a T^2 / 4).
    T1 = lo + rng.uniform(0.1, 0.9, n) * (hi - lo)
    T1 = np.minimum(T1, 2 * V_MAX[1] / A_MAX[1])
    v0[:, 1] = v1[:, 1] = 0.0
    q0[:, 1] = -0.5 * A_MAX[1] * T1**2 / 8
    q1[:, 1] = q0[:, 1] + A_MAX[1] * T1**2 / 4
    q1[:, 2:] = q0[:, 2:] + rng.uniform(-1e-3, 1e-3, (n, 5))  # short moves of the other joints
    v0[:, 2:] = v1[:, 2:] = 0.0
    return q0, v0, q1, v1


def test_sync_time_matches_ruckig_10k(panda):
    rng = np.random.default_rng(10)
    q0, v0, q1, v1 = _random(rng, 10_000)
    T = dimit.goto_time(q0, v0, q1, v1, panda)
    R = ruckig_durations(q0, v0, q1, v1, V_MAX, A_MAX)
    np.testing.assert_allclose(T, R, rtol=1e-9)
    assert np.all(T >= dimit.goto_time(q0, v0, q1, v1, panda, synchronised=False))


def test_infeasible_interval_contains_other_dofs_min_time(panda):
    rng = np.random.default_rng(11)
    q0, v0, q1, v1 = _blocked_cases(rng, 3000)
    lo, hi = dimit.infeasible_interval(q0, v0, q1, v1, V_MAX, A_MAX)
    t_min = dimit.min_time(q0, v0, q1, v1, V_MAX, A_MAX)
    lb = t_min.max(axis=1)
    blocked = (lo[:, 0] < lb) & (lb < hi[:, 0])
    assert blocked.sum() > 300
    T = dimit.goto_time(q0, v0, q1, v1, panda)
    R = ruckig_durations(q0, v0, q1, v1, V_MAX, A_MAX)
    np.testing.assert_allclose(T, R, rtol=1e-9)
    assert np.all(T[blocked] >= hi[blocked, 0] * (1 - 1e-12))
    # the named edge case through the scalar API
    i = int(np.flatnonzero(blocked)[0])
    s, g = JointState(q0[i], v0[i]), JointState(q1[i], v1[i])
    assert dimit.sync_time(s, g, panda) == pytest.approx(R[i], rel=1e-9) and R[i] > lb[i] * (1 + 1e-6)
    seg = dimit.steer(s, g, panda, check_position_limits=False)
    assert seg is not None and seg.duration == pytest.approx(R[i], rel=1e-9)
    assert dimit.steer(s, g, panda, duration=0.5 * (lo[i, 0] + hi[i, 0]), check_position_limits=False) is None


@pytest.mark.parametrize("n, sample", [(10_000, False), (300, True)])
def test_synchronised_profiles_valid(panda, n, sample):
    rng = np.random.default_rng(12 + n)
    q0, v0, q1, v1 = _random(rng, n)
    q0[: n // 4], v0[: n // 4], q1[: n // 4], v1[: n // 4] = _blocked_cases(rng, n // 4)
    T = dimit.goto_time(q0, v0, q1, v1, panda)
    prof = fixed_time_core(q1 - q0, v0, v1, V_MAX, A_MAX, T[:, None])
    assert prof.feasible.all()
    for ts in (prof.t1, prof.t2, np.broadcast_to(T[:, None], q0.shape)):
        q, v, a = profile_state(q0, v0, q1, v1, prof, ts)
        assert np.all(np.abs(v) <= V_MAX * (1 + 1e-9)) and np.all(np.abs(a) <= A_MAX * (1 + 1e-9))
    if not sample:
        return
    for i in range(n):
        seg = dimit.steer(JointState(q0[i], v0[i]), JointState(q1[i], v1[i]), panda,
                          check_position_limits=False)
        assert seg is not None and seg.duration == pytest.approx(T[i], rel=1e-12)
        e = seg.end_state
        np.testing.assert_allclose(e.q, q1[i], atol=1e-9)
        np.testing.assert_allclose(e.qd, v1[i], atol=1e-9)
        for t in (seg.sample(1e-3)[0], seg.breaks):
            _, Q, QD, QDD = (t, *seg.at_time(t))
            assert np.all(np.abs(QD) <= V_MAX * (1 + 1e-9)) and np.all(np.abs(QDD) <= A_MAX * (1 + 1e-9))
        lo, hi = seg.position_extrema()
        _, Q, _, _ = seg.sample(1e-4)
        assert np.all(lo <= Q.min(0) + 1e-12) and np.all(hi >= Q.max(0) - 1e-12)
        assert np.all(lo >= Q.min(0) - 1e-6) and np.all(hi <= Q.max(0) + 1e-6)


@pytest.mark.slow
def test_synchronised_profiles_valid_100k(panda):
    rng = np.random.default_rng(99)
    q0, v0, q1, v1 = _random(rng, 100_000)
    T = dimit.goto_time(q0, v0, q1, v1, panda)
    assert fixed_time_core(q1 - q0, v0, v1, V_MAX, A_MAX, T[:, None]).feasible.all()
    R = ruckig_durations(q0, v0, q1, v1, V_MAX, A_MAX)
    np.testing.assert_allclose(T, R, rtol=1e-9)


def test_equal_states_at_rest(panda):
    q = np.full(7, -0.1)
    seg = dimit.steer(JointState(q), JointState(q), panda)
    assert isinstance(seg, Segment) and seg.duration == 0.0
    np.testing.assert_array_equal(seg.end_state.q, q)


def test_equal_moving_states(panda):
    q, v = np.full(7, -0.1), np.full(7, 0.5)
    assert dimit.sync_time(JointState(q, v), JointState(q, v), panda) == 0.0
    assert ruckig_durations(q, v, q, v, V_MAX, A_MAX)[0] == 0.0
    seg = dimit.steer(JointState(q, v), JointState(q, v), panda)
    assert seg.duration == 0.0 and np.allclose(seg.end_state.qd, v)


def test_start_at_velocity_limit_7dof(panda):
    q0 = np.array([-2.0, -1.0, -2.0, -2.5, -2.0, 0.5, -2.0])
    s, g = JointState(q0, V_MAX), JointState(q0 + 1.0, np.zeros(7))
    seg = dimit.steer(s, g, panda, check_position_limits=False)
    assert seg.duration == pytest.approx(ruckig_durations(q0, V_MAX, q0 + 1, np.zeros(7), V_MAX, A_MAX)[0])
    np.testing.assert_allclose(seg.start_state.qd, V_MAX)


def test_position_limits_reject(panda):
    # Joint 0 moving fast towards q_max from just below it: braking overshoots the limit.
    q = np.array([2.8, 0, 0, -1.5, 0, 1.5, 0])
    s, g = JointState(q, np.r_[2.0, np.zeros(6)]), JointState(q, np.zeros(7))
    assert dimit.steer(s, g, panda) is None
    seg = dimit.steer(s, g, panda, check_position_limits=False)
    assert seg.position_extrema()[1][0] == pytest.approx(2.8 + 2.0**2 / (2 * 15.0))


def test_direction_reversal_7dof(panda):
    q = np.zeros(7)
    q[3] = -1.5
    q[5] = 1.5
    s, g = JointState(q, np.r_[1.0, np.zeros(6)]), JointState(q - np.r_[0.5, np.zeros(6)], np.zeros(7))
    seg = dimit.steer(s, g, panda)
    _, Q, QD, _ = seg.sample(1e-3)
    assert QD[:, 0].min() < 0 < QD[:, 0].max()
    assert seg.position_extrema()[1][0] == pytest.approx(1.0 / 30.0)


@pytest.mark.parametrize("bad, match", [
    (dict(v0=np.nan), "not finite"), (dict(amax=0.0), "amax"), (dict(vmax=-1.0, v0=0.0), "vmax"),
    (dict(v0=3.0), "exceeds the velocity limit"), (dict(p1=np.inf), "not finite")])
def test_min_time_bad_input(bad, match):
    args = dict(p0=0.0, v0=0.5, p1=1.0, v1=0.0, vmax=2.0, amax=5.0) | bad
    with pytest.raises(SteeringError, match=match):
        dimit.min_time(**args)


def test_steer_bad_input_names_joint(panda):
    v = np.zeros(7)
    v[4] = 3.0
    with pytest.raises(SteeringError, match=r"joint 4.*velocity limit|velocity limit.*joint 4"):
        dimit.steer(JointState(np.zeros(7), v), JointState(np.zeros(7)), panda)
    with pytest.raises(SteeringError, match="6 joints"):
        dimit.steer(JointState(np.zeros(6)), JointState(np.zeros(7)), panda)
    with pytest.raises(SteeringError, match="shape"):
        dimit.goto_time(np.zeros((3, 6)), np.zeros((3, 6)), np.zeros(7), np.zeros(7), panda)
    q = np.zeros((3, 7))
    q[1, 2] = np.nan
    with pytest.raises(SteeringError, match="not finite"):
        dimit.goto_time(q, np.zeros((3, 7)), np.zeros(7), np.zeros(7), panda)
    with pytest.raises(SteeringError):
        JointLimits(Q_MIN, Q_MAX, V_MAX, np.r_[A_MAX[:6], 0.0])


def test_goto_time_inf_when_velocity_exceeds(panda):
    v = np.zeros((2, 7))
    v[1, 0] = 5.0
    T = dimit.goto_time(np.zeros((2, 7)), v, np.full(7, 0.1), np.zeros(7), panda)
    assert np.isfinite(T[0]) and np.isinf(T[1])


def test_scalar_steer_path_equals_the_vectorised_one(panda):
    """steer() computes small problems DoF by DoF in floats: same profiles and extrema as the vectorised
    kernels (fixed_time_core, Segment.position_extrema) on random 7-DoF cases, including rejected ones."""
    from impactctl.steering.pieces import segment_from_profiles as _segment_from_profiles
    from impactctl.steering.profile1d import (
        fixed_time_core,
        fixed_time_scalar,
        infeasible_core,
        min_time_core,
        profile_extrema,
        sync_core,
    )

    rng = np.random.default_rng(11)
    lim = panda
    n_checked = 0
    for _ in range(2000):
        p0, p1 = rng.uniform(lim.q_min, lim.q_max), rng.uniform(lim.q_min, lim.q_max)
        v0, v1 = rng.uniform(-1, 1, 7) * lim.v_max, rng.uniform(-1, 1, 7) * lim.v_max
        d = p1 - p0
        T = float(sync_core(min_time_core(d, v0, v1, lim.v_max, lim.a_max),
                            *infeasible_core(d, v0, v1, lim.v_max, lim.a_max)))
        T *= rng.choice([1.0, 1.0 + rng.uniform(0, 0.5)])  # the synchronised time, or a longer one
        a = fixed_time_core(d, v0, v1, lim.v_max, lim.a_max, T)
        b = fixed_time_scalar(d, v0, v1, lim.v_max, lim.a_max, T)
        np.testing.assert_array_equal(a.feasible, b.feasible)
        for f in ("t1", "t2", "a1", "a3"):
            np.testing.assert_allclose(getattr(b, f)[a.feasible], getattr(a, f)[a.feasible], rtol=1e-12,
                                       atol=1e-12)
        if a.feasible.all():
            n_checked += 1
            lo, hi = _segment_from_profiles(p0, v0, p1, v1, a, T).position_extrema()
            lo2, hi2 = profile_extrema(p0, v0, p1, v1, b)
            np.testing.assert_allclose(lo2, lo, atol=1e-9)
            np.testing.assert_allclose(hi2, hi, atol=1e-9)
    assert n_checked > 1000


def test_small_segment_builder_equals_the_vectorised_one(panda):
    """The plain-float segment builder of small steers gives the vectorised builder's pieces."""
    from impactctl.steering.pieces import segment_from_profiles as _segment_from_profiles
    from impactctl.steering.pieces import segment_small as _segment_small
    from impactctl.steering.profile1d import fixed_time_core, infeasible_core, min_time_core, sync_core

    rng = np.random.default_rng(5)
    lim = panda
    for _ in range(500):
        p0, p1 = rng.uniform(lim.q_min, lim.q_max), rng.uniform(lim.q_min, lim.q_max)
        v0, v1 = rng.uniform(-1, 1, 7) * lim.v_max, rng.uniform(-1, 1, 7) * lim.v_max
        d = p1 - p0
        T = float(sync_core(min_time_core(d, v0, v1, lim.v_max, lim.a_max),
                            *infeasible_core(d, v0, v1, lim.v_max, lim.a_max)))
        prof = fixed_time_core(d, v0, v1, lim.v_max, lim.a_max, T)
        a, b = _segment_from_profiles(p0, v0, p1, v1, prof, T), _segment_small(p0, v0, p1, v1, prof, T)
        np.testing.assert_allclose(b.breaks, a.breaks, rtol=0, atol=1e-15)
        np.testing.assert_allclose(b.coeffs, a.coeffs, rtol=1e-13, atol=1e-13)
