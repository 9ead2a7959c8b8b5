"""BiRRT (Algorithm 1): limits, validity, exact end states, moving starts, determinism, statuses."""

from __future__ import annotations

import math

import numpy as np
import pytest

from impactctl.errors import PlanningError
from impactctl.planning import BiRRT, PlannerOptions, PlanResult, PlanStatus
from impactctl.steering import dimit
from impactctl.types import JointState

from .scenes import GOAL_Q, PANDA, START_Q, V_MAX, assert_valid_along, assert_within_limits, random_goal, wall

RES = 0.05  # the planner's edge resolution in these tests [rad]
FAST = PlannerOptions(edge_resolution_rad=RES, shortcut_iterations=96, time_budget_s=5.0)


def free(q) -> bool:
    return True


def test_free_space_is_the_direct_steer_and_optimal():
    rng = np.random.default_rng(0)
    goal = random_goal(rng)
    res = BiRRT(PANDA, free, FAST).plan(JointState(START_Q), [goal], rng)
    assert res.status is PlanStatus.FOUND and res.found
    assert res.iterations == 0 and res.goal_index == 0
    assert res.duration == pytest.approx(res.lower_bound, rel=1e-12)
    assert res.ratio == pytest.approx(1.0, abs=1e-12)
    assert res.lower_bound == pytest.approx(dimit.sync_time(JointState(START_Q), goal, PANDA), rel=1e-12)
    assert_within_limits(res.trajectory, PANDA)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_wall_plan_respects_limits_is_valid_finer_and_ends_exactly(seed):
    # The planner sees the wall inflated by its resolution (inf-norm): a path it accepts must then be
    # valid at every 1 kHz sample of the true wall, which tests the "no joint moves more than RES
    # between checks" guarantee.
    rng = np.random.default_rng(seed)
    goal = random_goal(rng)
    start = JointState(START_Q)
    res = BiRRT(PANDA, wall(0.6, margin=RES), FAST).plan(start, [goal], rng)
    assert res.found, res
    traj = res.trajectory
    assert_within_limits(traj, PANDA)
    assert_valid_along(traj, wall(0.6))
    assert res.duration == pytest.approx(traj.duration, rel=1e-12)
    assert res.lower_bound <= res.duration + 1e-12
    assert res.ratio > 1.0  # the straight motion is blocked
    end = traj.end_state
    np.testing.assert_allclose(end.q, goal.q, rtol=0, atol=1e-9)
    np.testing.assert_allclose(end.qd, goal.qd, rtol=0, atol=1e-9)
    np.testing.assert_allclose(traj.start_state.q, start.q, rtol=0, atol=1e-12)
    assert res.n_nodes_forward >= 1 and res.n_nodes_backward >= 1 and res.iterations >= 1


def test_moving_start_is_honoured():
    rng = np.random.default_rng(3)
    start = JointState(START_Q + 0.3, np.array([1.5, -0.8, 1.0, 0.5, -1.0, 0.7, 2.0]))
    goal = random_goal(rng)
    res = BiRRT(PANDA, wall(0.6, margin=RES), FAST).plan(start, [goal], rng)
    assert res.found
    s = res.trajectory.start_state
    np.testing.assert_allclose(s.q, start.q, atol=1e-12, rtol=0)
    np.testing.assert_allclose(s.qd, start.qd, atol=1e-12, rtol=0)
    assert_within_limits(res.trajectory, PANDA)
    assert_valid_along(res.trajectory, wall(0.6))


def test_same_seed_same_trajectory():
    # Iteration caps end the run (time budgets are infinite), so the result is bit for bit the same.
    opts = PlannerOptions(edge_resolution_rad=RES, max_iterations=400, stall_iterations=5, time_budget_s=math.inf,
                          shortcut_iterations=64, shortcut_time_s=math.inf, seed=7)
    runs = []
    for _ in range(2):
        rng = np.random.default_rng(7)
        goal = random_goal(rng)
        runs.append(BiRRT(PANDA, wall(0.6), opts).plan(JointState(START_Q), [goal], rng))
    a, b = runs
    assert a.found and b.found and a.seed == 7
    assert a.iterations == b.iterations and a.shortcut_iterations == b.shortcut_iterations
    assert len(a.trajectory.segments) == len(b.trajectory.segments)
    for sa, sb in zip(a.trajectory.segments, b.trajectory.segments, strict=True):
        assert np.array_equal(sa.breaks, sb.breaks) and np.array_equal(sa.coeffs, sb.coeffs)
    # A different seed explores differently.
    rng = np.random.default_rng(8)
    c = BiRRT(PANDA, wall(0.6), opts).plan(JointState(START_Q), [random_goal(rng)], rng)
    assert c.found and c.trajectory.duration != a.trajectory.duration


def test_several_goals_cheapest_wins():
    rng = np.random.default_rng(0)
    far = JointState(GOAL_Q)
    near = JointState(START_Q + 0.5 * (GOAL_Q - START_Q))
    res = BiRRT(PANDA, free, FAST).plan(JointState(START_Q), [far, near], rng)
    assert res.found and res.goal_index == 1
    np.testing.assert_allclose(res.trajectory.end_state.q, near.q, atol=1e-9, rtol=0)
    # Behind the wall: two valid alternatives that both need the gap; the cheaper plan wins and its
    # goal is the one reported.
    a = JointState(np.array([1.0, 0.5, -0.5, -1.5, 0.0, 1.5, 0.0]))
    b = JointState(np.array([2.0, 1.2, 1.5, -0.5, 2.0, 3.0, 2.0]))
    res2 = BiRRT(PANDA, wall(0.6, margin=RES), FAST).plan(JointState(START_Q), [b, a], rng)
    assert res2.found and res2.goal_index == 1  # a is much closer: ~0.9 s against ~1.9 s at least
    np.testing.assert_allclose(res2.trajectory.end_state.q, a.q, atol=1e-9, rtol=0)
    assert res2.duration < dimit.sync_time(JointState(START_Q), b, PANDA)
    assert_valid_along(res2.trajectory, wall(0.6))


class _TickingClock:
    """A stand-in for the ``time`` module: every ``perf_counter()`` call advances by ``tick`` [s]."""

    def __init__(self, tick: float) -> None:
        self.tick, self.calls = tick, 0

    def perf_counter(self) -> float:
        self.calls += 1
        return self.calls * self.tick

    def process_time(self) -> float:  # CPU time is recorded, never tested against a budget
        return 0.0


def test_timeout_stops_the_search_at_the_budget(monkeypatch):
    """Everything but start and goal is invalid: the search stops once its clock passes the budget.

    The clock is a fake that advances 1 ms per reading, so the stop is asserted as behaviour (iterations,
    reported time), independent of the machine's speed; the wall-clock overshoot is measured by
    ``benchmarks/planning.py --budget-overrun``."""
    from impactctl.planning import birrt

    start, goal = JointState(START_Q), JointState(GOAL_Q)

    def only_ends(q) -> bool:
        return bool(np.array_equal(q, start.q) or np.array_equal(q, goal.q))

    budget, tick = 0.3, 1e-3
    clock = _TickingClock(tick)
    monkeypatch.setattr(birrt, "time", clock)
    opts = PlannerOptions(max_iterations=10**9, time_budget_s=budget)
    res = BiRRT(PANDA, only_ends, opts).plan(start, [goal], np.random.default_rng(0))
    assert res.status is PlanStatus.TIMEOUT and not res.found and res.trajectory is None
    # one clock reading per iteration: ~budget / tick iterations, then it stops (not at max_iterations)
    assert res.iterations == pytest.approx(budget / tick, abs=5)
    assert budget <= res.planning_time_s <= budget + 5 * tick
    assert clock.calls <= budget / tick + 10
    assert math.isinf(res.duration) and res.lower_bound > 0


def test_start_invalid_goal_invalid_no_goal():
    rng = np.random.default_rng(0)
    blocked = wall(0.6)
    inside = JointState(np.array([0.0, -1.0, 1.0, -1.5, 0.0, 1.5, 0.0]))  # in the wall, outside the gap
    assert not blocked(inside.q)
    planner = BiRRT(PANDA, blocked, FAST)
    assert planner.plan(inside, [JointState(GOAL_Q)], rng).status is PlanStatus.START_INVALID
    out_of_limits = JointState(START_Q, np.where(np.arange(7) == 2, 1.01 * V_MAX, 0.0))
    assert planner.plan(out_of_limits, [JointState(GOAL_Q)], rng).status is PlanStatus.START_INVALID
    too_fast = JointState(START_Q, np.zeros(7), np.where(np.arange(7) == 1, 8.0, 0.0))  # a_max[1] = 7.5
    assert planner.plan(too_fast, [JointState(GOAL_Q)], rng).status is PlanStatus.START_INVALID
    assert planner.plan(JointState(START_Q), [inside], rng).status is PlanStatus.GOAL_INVALID
    beyond = JointState(np.where(np.arange(7) == 0, 3.0, GOAL_Q))
    assert planner.plan(JointState(START_Q), [inside, beyond], rng).status is PlanStatus.GOAL_INVALID
    res = planner.plan(JointState(START_Q), [], rng)
    assert res.status is PlanStatus.NO_GOAL and res.trajectory is None and res.goal_index is None
    # An invalid alternative is skipped; the valid one is used and its index reported.
    res = planner.plan(JointState(START_Q), [inside, JointState(GOAL_Q)], rng)
    assert res.found and res.goal_index == 1


def test_bad_inputs_raise_planning_errors():
    with pytest.raises(PlanningError):
        BiRRT(PANDA, free).plan(JointState(np.zeros(6)), [JointState(GOAL_Q)], np.random.default_rng(0))
    with pytest.raises(PlanningError):
        BiRRT(PANDA, free).plan(JointState(START_Q), [JointState(np.zeros(3))], np.random.default_rng(0))
    with pytest.raises(PlanningError):
        BiRRT(PANDA, free).plan(JointState(START_Q), [JointState(GOAL_Q)], 0)  # not a Generator
    with pytest.raises(PlanningError):
        BiRRT(PANDA, "not callable")
    with pytest.raises(PlanningError):
        PlannerOptions(steering="spline")
    with pytest.raises(PlanningError):
        PlannerOptions(edge_resolution_rad=float("nan"))
    with pytest.raises(PlanningError):
        PlannerOptions(max_iterations=-1)
    no_jerk = type(PANDA)(PANDA.q_min, PANDA.q_max, PANDA.v_max, PANDA.a_max)
    with pytest.raises(PlanningError):
        BiRRT(no_jerk, free, PlannerOptions(steering="ruckig"))


def test_result_to_dict_and_frozen():
    rng = np.random.default_rng(0)
    res = BiRRT(PANDA, free, PlannerOptions(seed=3)).plan(JointState(START_Q), [JointState(GOAL_Q)], rng)
    d = res.to_dict()
    assert d["status"] == "found" and d["found"] and d["seed"] == 3 and d["goal_index"] == 0
    assert d["jerk_limited_duration"] is None and "trajectory" not in d
    assert res.to_dict(include_trajectory=True)["trajectory"]["segments"]
    with pytest.raises(AttributeError):
        res.duration = 1.0  # type: ignore[misc]
    timeout = PlanResult(PlanStatus.TIMEOUT, None, math.inf, 1.0, 0.1, 1, 1, 5, None, None)
    assert timeout.to_dict()["duration"] is None and not timeout.found


@pytest.mark.parametrize("steering", ["dimit", "ruckig"])
@pytest.mark.parametrize("seed", range(4))
def test_random_moving_starts_and_goals(steering, seed):
    # Random moving start and goal states on both sides of the wall, both steering modes.
    rng = np.random.default_rng(100 + seed)
    start = JointState(START_Q + rng.uniform(-0.1, 0.1, 7), rng.uniform(-0.3, 0.3, 7) * V_MAX)
    goal = JointState(GOAL_Q + rng.uniform(-0.1, 0.1, 7), rng.uniform(-0.5, 0.5, 7) * V_MAX)
    opts = PlannerOptions(steering=steering, edge_resolution_rad=RES, shortcut_iterations=64, time_budget_s=5.0)
    res = BiRRT(PANDA, wall(0.6, margin=RES), opts).plan(start, [goal], rng)
    assert res.found
    traj = res.trajectory
    assert_within_limits(traj, PANDA)
    assert_valid_along(traj, wall(0.6))
    tol = 1e-9 if steering == "dimit" else 1e-8  # Ruckig meets its targets to ~1e-9
    np.testing.assert_allclose(traj.end_state.q, goal.q, atol=tol, rtol=0)
    np.testing.assert_allclose(traj.end_state.qd, goal.qd, atol=tol, rtol=0)
    np.testing.assert_allclose(traj.start_state.qd, start.qd, atol=1e-12, rtol=0)
    assert res.duration >= res.lower_bound * (1 - 1e-12)
    if steering == "ruckig":
        assert res.jerk_limited_duration == pytest.approx(traj.duration, rel=1e-12)
    else:
        assert res.jerk_limited_duration is None and res.duration == pytest.approx(traj.duration, rel=1e-12)
