"""A release solver's IPOPT solves are kept by the exact bytes of their inputs (toss_release._solve): a repeated
solve is not run again, and what it returns is what IPOPT gives for it."""

import numpy as np
import pytest

from impactctl.robot import load_robot
from impactctl.skills import toss_ahead, toss_nlp, toss_release
from impactctl.skills.toss import DEFAULT_THROWS
from impactctl.skills.toss_release import ReleaseSolver

GRASP = np.eye(4)
GRASP[2, 3] = 0.025
INERTIA = np.array([2e-4, 3e-4, 4e-4])
LIFT = np.array([0.0, 0.45, 0.0, -2.1, 0.0, 2.55, 0.785])
TARGET = np.array([0.06, 0.72, 0.12])


@pytest.fixture()
def counted(monkeypatch):
    calls: list[bytes] = []
    solve = toss_nlp.solve

    def counting(nlp, x0, params, exact_position, warm=None, restore=False):
        calls.append(np.asarray(x0).tobytes())
        return solve(nlp, x0, params, exact_position, warm, restore)

    monkeypatch.setattr(toss_nlp, "solve", counting)
    return calls


def _solve():
    arm = load_robot("panda").arms["panda"]
    return ReleaseSolver([arm]).solve([LIFT], np.random.default_rng(0), GRASP, TARGET, np.zeros(3),
                                      (1000.0, 0.0, 1.0), INERTIA, None, throw=DEFAULT_THROWS[0])


def _bits(sol):
    return [(c.state.q.tobytes(), c.state.qd.tobytes(), c.objective) for c in sol.candidates]


def test_a_repeated_multi_start_solves_nothing_again_and_finds_the_same(counted):
    first = _solve()
    n = len(counted)
    assert n > 0 and first.candidates
    again = _solve()  # a new solver (a new toss plan) from the same state: every solve is a repeat
    assert len(counted) == n
    assert _bits(again) == _bits(first) and (again.solves, again.iterations) == (first.solves, first.iterations)


def test_what_is_kept_is_what_ipopt_gives_again(counted):
    first = _solve()
    n = len(counted)
    toss_release.forget_solves()
    fresh = _solve()  # solved again by IPOPT
    assert len(counted) == 2 * n
    assert _bits(fresh) == _bits(first)
    kept = [r for _, results in toss_release._SOLVED.values() for r in results.values()]
    assert kept and all(not r.x.flags.writeable for r in kept)


def test_the_kept_solves_serve_one_plan(counted):
    """The sequencer's end-of-plan forget (toss_ahead.forget) drops them: a plan's cost never depends on the
    plans run before it in the process (nor does a repeated benchmark plan reuse them)."""
    _solve()
    assert toss_release._SOLVED
    toss_ahead.forget()
    n = len(counted)
    _solve()
    assert len(counted) == 2 * n
