"""Shortcutting and edge validation at a stated resolution."""

from __future__ import annotations

import numpy as np
import pytest

from impactctl.errors import PlanningError
from impactctl.planning import stacked_validity
from impactctl.planning.shortcut import shortcut
from impactctl.planning.validity import bisection_order, check_count, edge_is_valid
from impactctl.steering import dimit
from impactctl.steering.trajectory import Trajectory
from impactctl.types import JointState

from .scenes import GOAL_Q, PANDA, START_Q, V_MAX, assert_within_limits


@pytest.mark.parametrize("n", [1, 2, 3, 7, 64, 100])
def test_bisection_order_visits_every_interior_point_once(n):
    order = bisection_order(n)
    assert sorted(order) == list(range(1, n))
    if n >= 2:
        assert order[0] == n // 2


def test_edge_checks_are_no_farther_apart_than_the_resolution():
    seg = dimit.steer(JointState(START_Q), JointState(GOAL_Q, 0.3 * V_MAX), PANDA)
    seen = []

    def record(q):
        seen.append(np.array(q))
        return True

    assert edge_is_valid(seg, record, 0.05, float(PANDA.v_max.max()), check_start=True, check_end=True)
    n = check_count(seg.duration, float(PANDA.v_max.max()), 0.05)
    assert len(seen) == n + 1
    times = np.linspace(0.0, seg.duration, n + 1)
    fine = seg.at_time(np.linspace(0.0, seg.duration, 20 * n + 1))[0]
    # Between consecutive check times, no joint moves more than the resolution.
    for k in range(n):
        chunk = fine[20 * k: 20 * k + 21]
        assert np.all(chunk.max(0) - chunk.min(0) <= 0.05 + 1e-12)
    np.testing.assert_allclose(np.sort(np.array(seen)[:, 0]), np.sort(seg.at_time(times)[0][:, 0]), atol=1e-12)
    # Rejected as soon as one check point is invalid.
    assert not edge_is_valid(seg, lambda q: q[0] < 0.0, 0.05, float(PANDA.v_max.max()))


def _detour():
    """Start -> a detour via-state -> goal: valid in free space and clearly not time-optimal."""
    mid = JointState(np.array([2.0, 1.5, 2.0, -0.5, 2.0, 3.5, -2.0]))
    a = dimit.steer(JointState(START_Q), mid, PANDA)
    b = dimit.steer(mid, JointState(GOAL_Q, 0.2 * V_MAX), PANDA)
    return Trajectory([a, b])


def test_shortcut_never_lengthens_and_keeps_the_end_states():
    traj = _detour()
    goto = lambda q0, v0, q1, v1: dimit.goto_time(q0, v0, q1, v1, PANDA)  # noqa: E731
    steer = lambda a, b, t: dimit.steer(a, b, PANDA, duration=t)  # noqa: E731
    out, n = shortcut(traj, steer, lambda seg: True, np.random.default_rng(0), 64, goto_time=goto)
    assert n == 64
    assert out.duration < traj.duration - 0.1
    np.testing.assert_allclose(out.start_state.q, START_Q, atol=1e-12, rtol=0)
    np.testing.assert_allclose(out.end_state.q, GOAL_Q, atol=1e-9, rtol=0)
    np.testing.assert_allclose(out.end_state.qd, 0.2 * V_MAX, atol=1e-9, rtol=0)
    assert_within_limits(out, PANDA)
    # Nothing is valid except the original: no shortcut is kept.
    same, _ = shortcut(traj, steer, lambda seg: False, np.random.default_rng(0), 32, goto_time=goto)
    assert same is traj


def test_stacked_validity_splits_and_checks_pairs():
    f = stacked_validity([lambda q: q[0] > 0, lambda q: q[1] < 0], [2, 3], pair_check=lambda p: p[0][1] != p[1][2])
    assert f(np.array([1.0, 0.0, 0.0, -1.0, 5.0]))
    assert not f(np.array([-1.0, 0.0, 0.0, -1.0, 5.0]))
    assert not f(np.array([1.0, 0.0, 0.0, 1.0, 5.0]))
    assert not f(np.array([1.0, 5.0, 0.0, -1.0, 5.0]))
    with pytest.raises(PlanningError):
        f(np.zeros(4))
    with pytest.raises(PlanningError):
        stacked_validity([lambda q: True], [2, 3])
