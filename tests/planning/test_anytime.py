"""The anytime part of the planner: the first solution is recorded, and the improvement after it has a
budget relative to the effort that first solution took (iterations for the tree, validity checks for
shortcutting)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from impactctl.errors import PlanningError
from impactctl.planning import BiRRT, PlannerOptions, PlanStatus
from impactctl.planning.birrt import _stall_after_first
from impactctl.planning.shortcut import shortcut
from impactctl.steering import dimit
from impactctl.steering.trajectory import Trajectory
from impactctl.types import JointState

from .scenes import GOAL_Q, PANDA, START_Q, assert_valid_along, random_goal, wall

RES = 0.05
#: Iteration caps only (infinite time budgets): results are reproducible bit for bit.
REPLAY = dict(edge_resolution_rad=RES, time_budget_s=math.inf, shortcut_time_s=math.inf)


class Counting:
    """A validity check that counts its calls."""

    def __init__(self, f) -> None:
        self.f, self.calls = f, 0

    def __call__(self, q: np.ndarray) -> bool:
        self.calls += 1
        return bool(self.f(q))


def _plan(options: PlannerOptions, seed: int = 1, is_valid=None):
    rng = np.random.default_rng(seed)
    goal = random_goal(rng)
    return BiRRT(PANDA, is_valid or wall(0.6, margin=RES), options).plan(JointState(START_Q), [goal], rng)


def test_free_space_first_solution_is_the_direct_steer():
    rng = np.random.default_rng(0)
    res = BiRRT(PANDA, lambda q: True).plan(JointState(START_Q), [random_goal(rng)], rng)
    assert res.found and res.iterations == 0
    assert res.first_solution_duration == res.duration
    assert 0.0 < res.first_solution_time_s <= res.planning_time_s


def test_first_solution_is_recorded_and_only_improved_upon():
    res = _plan(PlannerOptions(**REPLAY))
    assert res.found and res.iterations >= 1
    assert 0.0 < res.first_solution_time_s <= res.planning_time_s
    assert math.isfinite(res.first_solution_duration)
    assert res.duration <= res.first_solution_duration
    assert res.duration < res.first_solution_duration - 0.1  # the wall's detour is shortened a lot
    d = res.to_dict()
    assert d["first_solution_duration"] == res.first_solution_duration
    assert d["first_solution_time_s"] == res.first_solution_time_s
    # CPU time too (what the benchmark compares): up to the first solution, then the whole call
    assert 0.0 < res.first_solution_cpu_s < res.planning_cpu_s
    assert d["first_solution_cpu_s"] == res.first_solution_cpu_s and d["planning_cpu_s"] == res.planning_cpu_s


def test_no_solution_has_no_first_solution():
    start, goal = JointState(START_Q), JointState(GOAL_Q)
    res = BiRRT(PANDA, lambda q: bool(np.array_equal(q, start.q) or np.array_equal(q, goal.q)),
                PlannerOptions(max_iterations=30)).plan(start, [goal], np.random.default_rng(0))
    assert res.status is PlanStatus.TIMEOUT
    assert math.isinf(res.first_solution_time_s) and math.isinf(res.first_solution_duration)
    assert math.isinf(res.first_solution_cpu_s) and res.planning_cpu_s > 0.0
    d = res.to_dict()
    assert d["first_solution_time_s"] is None and d["first_solution_duration"] is None
    assert d["first_solution_cpu_s"] is None


@pytest.mark.parametrize(("stall", "fraction", "it_first", "expected"), [
    (5, 0.1, 1, 1),      # found at once: one more iteration
    (5, 0.1, 15, 2),     # ceil(1.5)
    (5, 0.1, 200, 5),    # hard to find: capped by stall_iterations
    (5, None, 1, 5),     # no fraction: stall_iterations alone
    (None, 0.1, 50, None),
    (3, 0.0, 40, 1),     # at least one
])
def test_tree_stall_is_relative_to_the_first_solution(stall, fraction, it_first, expected):
    opts = PlannerOptions(stall_iterations=stall, stall_fraction=fraction)
    assert _stall_after_first(opts, it_first) == expected


def test_a_quick_first_solution_stops_the_tree_sooner():
    fixed = _plan(PlannerOptions(stall_fraction=None, shortcut_iterations=0, **REPLAY), seed=3)
    relative = _plan(PlannerOptions(stall_fraction=0.0, shortcut_iterations=0, **REPLAY), seed=3)
    assert fixed.found and relative.found
    # The same search up to the first solution; then 5 idle iterations against 1.
    assert relative.first_solution_duration == fixed.first_solution_duration
    assert relative.iterations < fixed.iterations


def test_shortcut_effort_is_a_multiple_of_the_first_solutions_checks():
    none = _plan(PlannerOptions(shortcut_effort=0.0, **REPLAY))
    assert none.found and none.shortcut_iterations == 0  # a zero budget: no shortcut at all
    assert none.duration <= none.first_solution_duration
    # (a pair cap far above what either budget spends, so the effort is what stops them)
    small, large = (_plan(PlannerOptions(shortcut_effort=e, shortcut_iterations=1000, **REPLAY)) for e in (0.5, None))
    assert 0 < small.shortcut_iterations < large.shortcut_iterations
    assert large.duration <= small.duration
    assert_valid_along(small.trajectory, wall(0.6))


def test_the_shortcut_budget_counts_validity_checks():
    # The same search up to the shortcut; a budget of 0.2x the first solution's checks makes fewer
    # checks and fewer shortcut attempts than no budget.
    capped, free_ = Counting(wall(0.6, margin=RES)), Counting(wall(0.6, margin=RES))
    res = _plan(PlannerOptions(shortcut_effort=0.2, **REPLAY), is_valid=capped)
    res_u = _plan(PlannerOptions(shortcut_effort=None, **REPLAY), is_valid=free_)
    assert res.found and res_u.found
    assert res_u.first_solution_duration == res.first_solution_duration
    assert res_u.iterations == res.iterations
    assert capped.calls < free_.calls
    assert res.shortcut_iterations < res_u.shortcut_iterations


def test_same_seed_same_plan_with_the_default_anytime_budgets():
    a, b = (_plan(PlannerOptions(**REPLAY), seed=5) for _ in range(2))
    assert a.found and b.found
    assert a.iterations == b.iterations and a.shortcut_iterations == b.shortcut_iterations
    for sa, sb in zip(a.trajectory.segments, b.trajectory.segments, strict=True):
        assert np.array_equal(sa.breaks, sb.breaks) and np.array_equal(sa.coeffs, sb.coeffs)


def test_shortcut_stop_predicate_and_several_shortcuts_per_batch():
    goto = lambda q0, v0, q1, v1: dimit.goto_time(q0, v0, q1, v1, PANDA)  # noqa: E731
    steer = lambda a, b, t: dimit.steer(a, b, PANDA, duration=t)  # noqa: E731
    # A zig-zag that stops at 8 waypoints: passing through them without stopping saves time locally.
    way = [JointState(START_Q)] + [JointState(START_Q + f * (GOAL_Q - START_Q) + (0.3 if k % 2 else -0.3))
                                   for k, f in enumerate(np.linspace(0.1, 0.9, 8))] + [JointState(GOAL_Q)]
    traj = Trajectory([dimit.steer(a, b, PANDA) for a, b in zip(way[:-1], way[1:], strict=True)])
    same, n = shortcut(traj, steer, lambda seg: True, np.random.default_rng(0), 64, goto_time=goto,
                       stop=lambda: True)
    assert same is traj and n == 0
    # Only short pairs can be steered (so that kept shortcuts rarely overlap), every steer is valid, up
    # to 16 tried per batch: several disjoint stretches are replaced from one batch, and the result stays
    # one continuous trajectory with the same end states.
    short = lambda a, b, t: steer(a, b, t) if t < 0.5 else None  # noqa: E731
    kept = Counting(lambda seg: True)  # every steered pair is valid: each check is a kept shortcut
    out, n = shortcut(traj, short, kept, np.random.default_rng(2), 16, goto_time=goto, tries=16)
    assert n == 16 and out.duration < traj.duration
    assert kept.calls >= 2  # one batch of 16 pairs, more than one shortcut kept from it
    np.testing.assert_allclose(out.start_state.q, START_Q, atol=1e-12, rtol=0)
    np.testing.assert_allclose(out.end_state.q, GOAL_Q, atol=1e-9, rtol=0)
    np.testing.assert_allclose(out.end_state.qd, 0.0, atol=1e-9, rtol=0)
    for a, b in zip(out.segments[:-1], out.segments[1:], strict=True):
        np.testing.assert_allclose(a.at_time(a.duration)[0], b.at_time(0.0)[0], atol=1e-9, rtol=0)
        np.testing.assert_allclose(a.at_time(a.duration)[1], b.at_time(0.0)[1], atol=1e-9, rtol=0)


@pytest.mark.parametrize("bad", [dict(stall_fraction=-0.1), dict(stall_fraction=float("nan")),
                                 dict(shortcut_effort=float("inf")), dict(shortcut_effort=-1.0),
                                 dict(shortcut_tries=0), dict(shortcut_tries=1.5)])
def test_bad_anytime_options_raise(bad):
    with pytest.raises(PlanningError):
        PlannerOptions(**bad)


def test_a_plan_ended_only_by_its_iteration_criteria_is_not_time_capped():
    res = _plan(PlannerOptions(**REPLAY))
    assert res.found and res.time_capped is False
    assert res.to_dict()["time_capped"] is False


def test_a_shortcut_ended_by_its_wall_clock_cap_marks_the_plan_time_capped():
    res = _plan(PlannerOptions(**{**REPLAY, "shortcut_time_s": 0.0}))
    assert res.found and res.time_capped is True and res.shortcut_iterations == 0
    assert res.to_dict()["time_capped"] is True


def test_a_tree_search_ended_by_its_wall_clock_cap_marks_the_plan_time_capped():
    res = _plan(PlannerOptions(**{**REPLAY, "time_budget_s": 0.0}))
    assert res.status is PlanStatus.TIMEOUT and res.time_capped is True
