"""The two-arm run-up planned once (planning/run_up.py): a run-up planned without a checker (a two-arm toss's
release check) is reused for exactly the same leg with only its collision check left; the check runs in the
caller's stacking order also when the other arm leads."""

import numpy as np
import pytest
from twoarm import ARMS, grabbed

from impactctl.errors import PlanningError
from impactctl.planning import run_up as run_up_module
from impactctl.planning.run_up import reuse_run_up, run_up, run_up_key
from impactctl.types import JointState


@pytest.fixture(scope="module")
def leg():
    """Both arms holding the parcel at rest after the grab, a release of the leader 0.8 rad/s fast."""
    grab = grabbed()
    cell, q0 = grab.cell, grab.contacts[0]
    grasps = grab.grasps(q0)
    d = np.array([0.0, -0.2, 0.0, 0.2, 0.0, 0.1, 0.0])
    release = JointState(q0 + np.r_[d, np.zeros(7)], np.r_[4.0 * d, np.zeros(7)])
    return cell, grasps, JointState(q0), release, cell.limits(list(ARMS))


class Recorder:
    """A collision model that records what it is asked and finds collisions where ``bad`` says so."""

    def __init__(self, bad=lambda q: False):
        self.asked, self.bad = [], bad

    def is_valid(self, q):
        self.asked.append(np.array(q, float))
        return not self.bad(q)

    def first_collision(self, q):
        return None if not self.bad(q) else "left_link5 <-> shelf"


def no_follower(*args):
    raise AssertionError("the follower was planned again")


def test_the_planned_run_up_is_reused_for_the_same_leg_and_only_checked(leg, monkeypatch):
    cell, grasps, start, release, lim = leg
    planned = run_up(cell, ARMS, grasps, start, release, lim, rng=np.random.default_rng(0))
    assert planned.key == run_up_key(ARMS, grasps, start, release, lim)
    monkeypatch.setattr(run_up_module, "_follow", no_follower)
    checker = Recorder()
    got = reuse_run_up(planned, cell, ARMS, grasps, start, release, lim, rng=np.random.default_rng(1), checker=checker)
    assert got is planned
    assert len(checker.asked) > 10  # the leg was collision-checked
    assert reuse_run_up(planned, cell, ARMS, grasps, start, release, lim, rng=np.random.default_rng(1)) is planned


def test_another_leg_is_planned_anew_as_run_up_plans_it(leg):
    cell, grasps, start, release, lim = leg
    planned = run_up(cell, ARMS, grasps, start, release, lim, rng=np.random.default_rng(0))
    slower = JointState(release.q, 0.5 * release.qd)
    assert run_up_key(ARMS, grasps, start, slower, lim) != planned.key
    got = reuse_run_up(planned, cell, ARMS, grasps, start, slower, lim, rng=np.random.default_rng(0))
    want = run_up(cell, ARMS, grasps, start, slower, lim, rng=np.random.default_rng(0))
    assert got is not planned and got.key == want.key and got.duration == want.duration
    np.testing.assert_array_equal(got.trajectory.end_state.q, want.trajectory.end_state.q)
    moved = {**grasps, "right": grasps["right"].copy()}
    moved["right"][0, 3] += 1e-9  # any input differing, in any bit, is another leg
    assert run_up_key(ARMS, moved, start, release, lim) != planned.key


def outcome(plan):
    """What a run-up planning gives: the leg (leader order, duration, end state) or the error's message."""
    try:
        res = plan()
    except PlanningError as err:
        return ("error", str(err))
    return ("run-up", res.arms, res.duration, res.trajectory.end_state.q.tolist())


@pytest.mark.parametrize("where", ["at its end", "everywhere"])
def test_a_reused_run_up_that_collides_is_planned_as_run_up_with_the_checker_plans_it(leg, where):
    """Colliding at its end state, the reused run-up is planned anew (then the other arm leads into another
    end state); colliding everywhere, the same error as run_up's."""
    cell, grasps, start, release, lim = leg
    planned = run_up(cell, ARMS, grasps, start, release, lim, rng=np.random.default_rng(0))
    end = planned.trajectory.end_state.q

    def bad(q):
        return where == "everywhere" or float(np.abs(np.asarray(q) - end).max()) < 1e-6

    reused = outcome(lambda: reuse_run_up(planned, cell, ARMS, grasps, start, release, lim,
                                          rng=np.random.default_rng(0), checker=Recorder(bad)))
    direct = outcome(lambda: run_up(cell, ARMS, grasps, start, release, lim, rng=np.random.default_rng(0),
                                    checker=Recorder(bad)))
    assert reused == direct
    assert reused != outcome(lambda: planned)
    assert reused[0] == ("error" if where == "everywhere" else "run-up")


def test_with_the_other_arm_leading_the_leg_is_checked_in_the_callers_order(leg, monkeypatch):
    cell, grasps, start, release, lim = leg
    real = run_up_module._run_up

    def left_cannot_lead(cell, arms, *args):
        if arms[0] == "left":
            raise PlanningError("no run-up with left leading")
        return real(cell, arms, *args)

    monkeypatch.setattr(run_up_module, "_run_up", left_cannot_lead)
    checker = Recorder()
    res = run_up(cell, ARMS, grasps, start, release, lim, rng=np.random.default_rng(0), checker=checker)
    assert res.arms == ARMS
    np.testing.assert_allclose(res.trajectory.start_state.q, start.q, atol=1e-9)  # left first, as the caller's
    np.testing.assert_allclose(checker.asked[0], start.q, atol=1e-9)
    assert all(np.abs(q[:7] - start.q[:7]).max() < np.abs(q[:7] - start.q[7:]).max() for q in checker.asked)
