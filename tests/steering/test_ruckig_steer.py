"""Jerk-limited steering (Ruckig) converted to cubic segments."""

import numpy as np
import pytest

from impactctl.errors import SteeringError
from impactctl.steering import dimit, ruckig_
from impactctl.types import JointLimits, JointState

from .conftest import A_MAX, J_MAX, Q_MAX, Q_MIN, V_MAX


def _state(rng, scale_v=1.0, scale_a=0.5):
    q = rng.uniform(Q_MIN + 0.3, Q_MAX - 0.3)
    return JointState(q, rng.uniform(-1, 1, 7) * V_MAX * scale_v, rng.uniform(-1, 1, 7) * A_MAX * scale_a)


@pytest.mark.parametrize("n", [400])
def test_jerk_limited_reaches_target_within_limits(panda, n):
    rng = np.random.default_rng(20)
    for _ in range(n):
        s, g = _state(rng, 0.5), _state(rng, 0.5, 0.3)
        seg = ruckig_.steer(s, g, panda, check_position_limits=False)
        assert seg is not None and seg.order == 3
        e = seg.end_state
        for a, b in ((e.q, g.q), (e.qd, g.qd), (e.qdd, g.qdd)):
            np.testing.assert_allclose(a, b, atol=1e-9)
        np.testing.assert_allclose(seg.start_state.qdd, s.qdd, atol=1e-9)
        assert np.all(np.abs(6 * seg.coeffs[..., 3]) <= J_MAX * (1 + 1e-9))
        for t in (seg.sample(1e-3)[0], seg.breaks):
            _, qd, qdd = seg.at_time(t)
            assert np.all(np.abs(qd) <= V_MAX * (1 + 1e-9)) and np.all(np.abs(qdd) <= A_MAX * (1 + 1e-9))
        assert seg.duration == pytest.approx(ruckig_.min_time(s, g, panda), rel=1e-12)


def test_segment_matches_ruckig_at_time(panda):
    rng = np.random.default_rng(21)
    for _ in range(50):
        s, g = _state(rng, 0.5), _state(rng, 0.5)
        seg = ruckig_.steer(s, g, panda, check_position_limits=False)
        traj = ruckig_._calculate(s, g, panda, True)
        for t in rng.uniform(0, seg.duration, 20):
            np.testing.assert_allclose(np.array(seg.at_time(t)), np.array(traj.at_time(t)), atol=1e-9)


def test_acceleration_limited_ruckig_equals_dimit_duration(panda):
    rng = np.random.default_rng(22)
    for _ in range(100):
        s, g = _state(rng, 1.0, 0.0), _state(rng, 1.0, 0.0)
        s, g = JointState(s.q, s.qd), JointState(g.q, g.qd)
        assert ruckig_.min_time(s, g, panda, jerk=False) == pytest.approx(dimit.sync_time(s, g, panda),
                                                                          rel=1e-9)
        seg = ruckig_.steer(s, g, panda, jerk=False, check_position_limits=False)
        np.testing.assert_allclose(seg.end_state.q, g.q, atol=1e-9)


def test_ruckig_position_limits_checked(panda):
    q = np.array([2.8, 0, 0, -1.5, 0, 1.5, 0])
    s, g = JointState(q, np.r_[2.0, np.zeros(6)], np.zeros(7)), JointState(q, np.zeros(7), np.zeros(7))
    assert ruckig_.steer(s, g, panda) is None
    assert ruckig_.steer(s, g, panda, check_position_limits=False).position_extrema()[1][0] > Q_MAX[0]


def test_ruckig_needs_jerk_limits():
    lim = JointLimits(Q_MIN, Q_MAX, V_MAX, A_MAX)
    with pytest.raises(SteeringError, match="j_max"):
        ruckig_.steer(JointState(np.zeros(7)), JointState(np.full(7, 0.1)), lim)
    qdd = np.zeros(7)
    qdd[2] = 50.0
    with pytest.raises(SteeringError, match="acceleration limit"):
        ruckig_.min_time(JointState(np.zeros(7), None, qdd), JointState(np.zeros(7)),
                         JointLimits(Q_MIN, Q_MAX, V_MAX, A_MAX, J_MAX))
