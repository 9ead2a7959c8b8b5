"""Deferred edge checks (impactctl.planning.lazy): the search and its plan are those of checking every edge
at once, with fewer validity checks; an edge refused late sends the search back to where it was made."""

from __future__ import annotations

import numpy as np
import pytest

from impactctl.planning import BiRRT, PlannerOptions, lazy
from impactctl.planning.validity import row_scan
from impactctl.types import JointState

from .scenes import GOAL_Q, PANDA, START_Q

SHARE = lazy.PREFIX_SHARE  # the planner's own prefix share
OPTIONS = PlannerOptions(edge_resolution_rad=0.02, time_budget_s=60.0, shortcut_time_s=60.0)


def thin_wall(q: np.ndarray) -> bool:
    """|q1| < 0.22 rad blocked except a gap around (q2, q3) = (0.8, -0.8): edges that graze the gap's corners
    collide over a few check points only, between those of the coarse prefix."""
    if abs(q[0]) >= 0.22:
        return True
    return abs(q[1] - 0.8) < 0.58 and abs(q[2] + 0.8) < 0.58


def plan(seed: int, share: int, monkeypatch: pytest.MonkeyPatch) -> tuple[BiRRT, object, int]:
    monkeypatch.setattr(lazy, "PREFIX_SHARE", share)
    calls = [0]

    def valid(q: np.ndarray) -> bool:
        calls[0] += 1
        return thin_wall(q)

    rng = np.random.default_rng(seed)
    goal = JointState(GOAL_Q, rng.uniform(-0.5, 0.5, 7) * PANDA.v_max)
    planner = BiRRT(PANDA, valid, PlannerOptions(**{**OPTIONS.to_dict(), "seed": seed}))
    return planner, planner.plan(JointState(START_Q), [goal], rng), calls[0]


def test_deferred_checks_plan_what_eager_checks_plan(monkeypatch: pytest.MonkeyPatch) -> None:
    refused_late, saved = 0, []
    for seed in range(8):
        lazy_planner, lazy_res, lazy_calls = plan(seed, SHARE, monkeypatch)
        _, eager, eager_calls = plan(seed, 1, monkeypatch)  # a prefix of every point: all checked at once
        assert lazy_res.found and eager.found
        assert lazy_res.iterations == eager.iterations
        assert lazy_res.first_solution_duration == eager.first_solution_duration
        assert lazy_res.trajectory.duration == eager.trajectory.duration
        assert np.array_equal(lazy_res.trajectory.at_time(np.linspace(0.0, eager.trajectory.duration, 50))[0],
                              eager.trajectory.at_time(np.linspace(0.0, eager.trajectory.duration, 50))[0])
        refused_late += len(lazy_planner._refused)
        saved.append(eager_calls - lazy_calls)
    assert refused_late >= 1  # the rollback was exercised (seed 5 refuses an edge by a deferred point)
    assert min(saved) >= 0 and sum(saved) > 0.2 * 8 * 1000  # fewer checks, and by many


def test_prefix_is_the_coarse_start_of_the_bisection_order() -> None:
    from impactctl.steering import dimit

    seg = dimit.steer(JointState(START_Q), JointState(GOAL_Q), PANDA)
    assert seg is not None
    seen: list[np.ndarray] = []

    def record(q: np.ndarray) -> bool:
        seen.append(q.copy())
        return True

    ok, pending = lazy.check_edge_prefix(seg, row_scan(record), 0.02, float(PANDA.v_max.max()))
    assert ok and pending is not None
    total = len(seen) + pending.count
    assert len(seen) == -(-total // lazy.PREFIX_SHARE) and pending.made == len(seen)
    assert pending.first_invalid(row_scan(lambda q: True)) is None
    assert pending.first_invalid(row_scan(lambda q: False)) == len(seen) + 1
