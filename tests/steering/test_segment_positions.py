"""Segment.positions (the planner's edge check points) is at_time's q bit for bit; Segment.of_pieces keeps the
steer's arrays read-only."""

import numpy as np
import pytest

from impactctl.sampling import bisection_order
from impactctl.steering import dimit
from impactctl.types import JointState

from .conftest import Q_MAX, Q_MIN, V_MAX


def test_positions_are_at_time_bit_for_bit(panda):
    rng = np.random.default_rng(40)
    pieces = 0
    for _ in range(200):
        a = JointState(rng.uniform(Q_MIN, Q_MAX), rng.uniform(-0.3, 0.3, 7) * V_MAX)
        b = JointState(rng.uniform(Q_MIN, Q_MAX), rng.uniform(-0.3, 0.3, 7) * V_MAX)
        seg = dimit.steer(a, b, panda)
        if seg is None:
            continue
        pieces += seg.coeffs.shape[0]
        n = int(rng.integers(2, 300))
        t = np.linspace(0.0, seg.duration, n + 1)
        for times in (t, t[list(bisection_order(n))], t[[0, n]], seg.breaks):  # breaks: every piece boundary
            assert seg.positions(times).tobytes() == seg.at_time(times)[0].tobytes()
    assert pieces > 1000


def test_steered_segments_are_read_only(panda):
    mid = 0.5 * (Q_MIN + Q_MAX)
    seg = dimit.steer(JointState(mid), JointState(mid + 0.2, np.full(7, 0.3)), panda)
    assert seg is not None and seg.order == 2
    with pytest.raises(ValueError):
        seg.coeffs[0, 0, 0] = 1.0
    with pytest.raises(ValueError):
        seg.breaks[-1] = 1.0


def test_steer_arrays_clips_as_steer_and_matches_the_vectorised_path(panda):
    """The planner's array entry (no JointState): boundary velocities a rounding beyond v_max are clipped as
    steer() clips them, and its plain-float path gives the vectorised kernels' segments and refusals."""
    from impactctl.steering.pieces import segment_from_profiles as _segment_from_profiles
    from impactctl.steering.profile1d import fixed_time_core

    rng = np.random.default_rng(41)
    refused = compared = 0
    for k in range(300):
        q0, q1 = rng.uniform(Q_MIN, Q_MAX), rng.uniform(Q_MIN, Q_MAX)
        v0, v1 = rng.uniform(-1.0, 1.0, 7) * V_MAX, rng.uniform(-1.0, 1.0, 7) * V_MAX * (k % 3 != 0)
        v0[k % 7] = V_MAX[k % 7] * (1.0 + 1e-12)  # within VEL_RTOL: clipped
        T = float(dimit.goto_time(q0, v0, q1, v1, panda)) * (1.0 if k % 2 else 1.5)
        got = dimit.steer_arrays(q0, v0, q1, v1, panda, duration=T)
        want = dimit.steer(JointState(q0, v0), JointState(q1, v1), panda, duration=T)
        assert (got is None) == (want is None)
        w0, w1 = np.clip(v0, -V_MAX, V_MAX), np.clip(v1, -V_MAX, V_MAX)
        prof = fixed_time_core(q1 - q0, w0, w1, panda.v_max, panda.a_max, T)
        if not prof.feasible.all():
            assert got is None
            refused += 1
            continue
        ref = _segment_from_profiles(q0, w0, q1, w1, prof, T)
        lo, hi = ref.position_extrema()
        inside = bool(np.all(lo >= Q_MIN - dimit.POS_ATOL) and np.all(hi <= Q_MAX + dimit.POS_ATOL))
        assert (got is not None) == inside
        if got is None:
            refused += 1
            continue
        assert want is not None and got.coeffs.tobytes() == want.coeffs.tobytes()
        np.testing.assert_allclose(got.breaks, ref.breaks, rtol=0, atol=1e-15)
        np.testing.assert_allclose(got.coeffs, ref.coeffs, rtol=1e-13, atol=1e-13)
        compared += 1
    assert compared > 50 and refused > 20  # position limits and infeasible durations both exercised
