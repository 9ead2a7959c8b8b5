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
