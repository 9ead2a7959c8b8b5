"""1-DoF DIMIT: minimum time against Ruckig, profile validity, infeasible intervals."""

import numpy as np
import pytest

from impactctl.steering import dimit
from impactctl.steering.profile1d import fixed_time_core, profile_state
from impactctl.types import JointLimits

from .conftest import random_1dof, ruckig_durations

N_PROPERTY = 100_000
N_ORACLE = 20_000


def _check_profile(p0, v0, p1, v1, vmax, amax, T):
    """The profile of duration T: continuous at its switch times, within limits, feasible."""
    prof = fixed_time_core(p1 - p0, v0, v1, vmax, amax, T)
    assert prof.feasible.all()
    assert np.all(np.abs(prof.a1) <= amax * (1 + 1e-9)) and np.all(np.abs(prof.a3) <= amax * (1 + 1e-9))
    assert np.all((0 <= prof.t1) & (prof.t1 <= prof.t2) & (prof.t2 <= T))
    scale = 1.0 + np.abs(p0) + np.abs(p1)
    for ts in (prof.t1, prof.t2):
        # Each switch time evaluated with the polynomial before and after it: continuity of q and qd.
        qa, va, _ = profile_state(p0, v0, p1, v1, prof, ts, np.where(ts > 0, ts * (1 - 1e-12), -1.0))
        qb, vb, _ = profile_state(p0, v0, p1, v1, prof, ts, ts)
        np.testing.assert_array_less(np.abs(qa - qb), 1e-9 * scale)
        np.testing.assert_array_less(np.abs(va - vb), 1e-9 * (1 + vmax))
        assert np.all(np.abs(vb) <= vmax * (1 + 1e-9))  # |v| peaks at the switch times
    q, v, _ = profile_state(p0, v0, p1, v1, prof, T)
    np.testing.assert_array_less(np.abs(q - p1), 1e-9 * scale)
    np.testing.assert_array_less(np.abs(v - v1), 1e-9 * (1 + vmax))
    q, v, _ = profile_state(p0, v0, p1, v1, prof, np.zeros_like(T))
    np.testing.assert_array_less(np.abs(q - p0), 1e-9 * scale)
    return prof


def test_min_time_matches_ruckig_without_jerk_limit():
    rng = np.random.default_rng(1)
    p0, v0, p1, v1, vmax, amax = random_1dof(rng, N_ORACLE)
    T = dimit.min_time(p0, v0, p1, v1, vmax, amax)
    R = np.array([ruckig_durations(p0[i], v0[i], p1[i], v1[i], vmax[i], amax[i])[0] for i in range(N_ORACLE)])
    np.testing.assert_allclose(T, R, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("n", [N_PROPERTY])
def test_min_time_profiles_valid(n):
    rng = np.random.default_rng(2)
    p0, v0, p1, v1, vmax, amax = random_1dof(rng, n)
    T = dimit.min_time(p0, v0, p1, v1, vmax, amax)
    assert np.all(np.isfinite(T)) and np.all(T >= 0)
    _check_profile(p0, v0, p1, v1, vmax, amax, T)
    # Nothing shorter exists: a 1e-6 shorter duration needs |a| > amax (checked with rtol=0).
    short = fixed_time_core(p1 - p0, v0, v1, vmax, amax, T * (1 - 1e-6), rtol=0.0)
    assert not short.feasible[T > 1e-3].any()


def test_fixed_time_feasible_exactly_outside_infeasible_interval():
    rng = np.random.default_rng(3)
    p0, v0, p1, v1, vmax, amax = random_1dof(rng, N_PROPERTY)
    T = dimit.min_time(p0, v0, p1, v1, vmax, amax)
    lo, hi = dimit.infeasible_interval(p0, v0, p1, v1, vmax, amax)
    has = np.isfinite(lo)
    assert has.sum() > 1000  # the generator produces enough blocked cases
    assert np.all(lo[has] >= T[has] * (1 - 1e-12)) and np.all(hi[has] > lo[has])
    # Longer durations outside the interval: a bounded profile exists.
    Tl = T * rng.uniform(1.0, 4.0, T.size) + rng.uniform(0, 0.5, T.size)
    inside = has & (Tl > lo) & (Tl < hi)
    Tl = np.where(inside, hi * (1 + rng.uniform(0, 1, T.size)), Tl)
    _check_profile(p0, v0, p1, v1, vmax, amax, Tl)
    # Durations inside the interval: none exists.
    Tin = lo[has] + rng.uniform(0.01, 0.99, has.sum()) * (hi[has] - lo[has])
    prof = fixed_time_core((p1 - p0)[has], v0[has], v1[has], vmax[has], amax[has], Tin)
    assert not prof.feasible.any()
    # Interval end points are feasible.
    _check_profile(p0[has], v0[has], p1[has], v1[has], vmax[has], amax[has], hi[has])
    _check_profile(p0[has], v0[has], p1[has], v1[has], vmax[has], amax[has], lo[has])


def test_min_time_scalar_returns_float():
    t = dimit.min_time(0.0, 0.0, 1.0, 0.0, 1.0, 1.0)
    assert isinstance(t, float)
    assert t == pytest.approx(2.0)  # bang-bang 0 -> 1 with a = 1: 2 sqrt(d/a)
    assert dimit.min_time(0.0, 0.0, 10.0, 0.0, 1.0, 1.0) == pytest.approx(11.0)  # 1 + 9 + 1 s


def test_zero_displacement_at_rest():
    assert dimit.min_time(0.3, 0.0, 0.3, 0.0, 2.0, 5.0) == 0.0
    lo, hi = dimit.infeasible_interval(0.3, 0.0, 0.3, 0.0, 2.0, 5.0)
    assert np.isnan(lo) and np.isnan(hi)


def test_start_at_velocity_limit():
    # Already at +vmax, far target ahead, stop there: coast then brake.
    T = dimit.min_time(0.0, 2.0, 5.0, 0.0, 2.0, 4.0)
    assert T == pytest.approx((5.0 - 2.0**2 / (2 * 4.0)) / 2.0 + 2.0 / 4.0)
    assert T == pytest.approx(ruckig_durations(0.0, 2.0, 5.0, 0.0, 2.0, 4.0)[0], rel=1e-12)


def test_target_behind_forces_direction_reversal():
    # Moving forward at 1 rad/s, target behind at rest: brake (0.5 s, +0.25 rad), then come back 1.25 rad.
    T = dimit.min_time(0.0, 1.0, -1.0, 0.0, 10.0, 2.0)
    assert T == pytest.approx(0.5 + 2 * np.sqrt(1.25 / 2.0))
    assert T == pytest.approx(ruckig_durations(0.0, 1.0, -1.0, 0.0, 10.0, 2.0)[0], rel=1e-12)


def test_pure_ramp_with_negative_velocities_is_not_reversed():
    """X = 0 in eq. (1) (displacement equal to the ramp distance) with v0 + v1 < 0: a single ramp."""
    from impactctl.steering import dimit

    assert dimit.min_time(0.0, -1.0, 0.0, -1.0, 2.0, 1.0) == 0.0  # equal moving states
    assert abs(dimit.min_time(0.0, -2.0, -1.5, -1.0, 3.0, 1.0) - 1.0) < 1e-12  # mirror of the next line
    assert abs(dimit.min_time(0.0, 2.0, 1.5, 1.0, 3.0, 1.0) - 1.0) < 1e-12
    lim = JointLimits([-5.0], [5.0], [2.0], [1.0])
    t = dimit.goto_time(np.zeros((2, 1)), np.array([[-1.0], [-2.0]]), np.zeros(1), np.array([-1.0]), lim)
    assert t[0] == 0.0
