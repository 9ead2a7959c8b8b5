"""A toss from a moving start releases on a control tick (impactctl.skills.release_motion.release_on_tick)."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from impactctl.pipeline import plan_file
from impactctl.robot import load_robot
from impactctl.sequencer import CONTROL_PERIOD_S
from impactctl.skills.release_motion import release_on_tick
from impactctl.steering.dimit import steer
from impactctl.steering.trajectory import Trajectory
from impactctl.types import JointState

TASKS = Path(__file__).resolve().parents[2] / "tasks"


def _on_tick(t: float) -> bool:
    k = round(t / CONTROL_PERIOD_S)
    return abs(t - k * CONTROL_PERIOD_S) < 1e-9


def test_every_release_of_a_pick_and_toss_task_falls_on_a_control_tick():
    """tasks/toss.yaml: each toss starts from the pick's moving lift; its release is still on a 1 ms tick."""
    plan = plan_file(TASKS / "toss.yaml", seed=0).plan
    assert plan is not None
    releases = [e for e in plan.events if e.kind == "release"]
    assert len(releases) == 3
    assert all(_on_tick(e.time_s) for e in releases), [e.time_s for e in releases]
    for e in releases:  # the step before each toss ends moving (the non-stop lift), so no wait is inserted
        first = next(p for p in plan.pieces["panda"] if p.step_index == e.step_index)
        assert first.phase != "wait" and np.any(first.trajectory.start_state.qd != 0.0)


@pytest.fixture(scope="module")
def limits():
    cell = load_robot("panda")
    lim = cell.limits(["panda"])
    return replace(lim, a_max=0.5 * lim.a_max)


def test_release_on_tick_lengthens_the_leg_and_keeps_the_release_state(limits):
    q0 = np.array([0.0, 0.0, 0.0, -2.0, 0.0, 2.0, 0.8])
    start = JointState(q0, np.full(7, 0.3))
    release = JointState(q0 + np.array([0.6, -0.3, 0.2, 0.4, 0.1, -0.2, 0.3]), np.array([1.5, -0.5, 0.4, 1.0,
                                                                                          0.2, -0.3, 0.5]))
    seg = steer(start, release, limits)
    assert seg is not None
    into = Trajectory((seg,))
    leg = release_on_tick(into, release, 4e-4, CONTROL_PERIOD_S, limits, lambda _: True)
    assert leg is not None
    assert leg.duration - into.duration == pytest.approx(4e-4, abs=1e-12)  # the next tick: a profile exists
    end = leg.end_state
    np.testing.assert_allclose(end.q, release.q, atol=1e-9)
    np.testing.assert_allclose(end.qd, release.qd, atol=1e-9)
    np.testing.assert_allclose(leg.start_state.q, start.q, atol=1e-12)
    np.testing.assert_allclose(leg.start_state.qd, start.qd, atol=1e-12)
    _, qd, qdd = leg.at_time(np.linspace(0.0, leg.duration, 200))
    assert np.all(np.abs(qd) <= limits.v_max * (1 + 1e-9)) and np.all(np.abs(qdd) <= limits.a_max * (1 + 1e-7))


def test_release_on_tick_gives_up_when_the_longer_leg_is_refused(limits):
    q0 = np.array([0.0, 0.0, 0.0, -2.0, 0.0, 2.0, 0.8])
    release = JointState(q0 + 0.3, np.full(7, 0.5))
    seg = steer(JointState(q0, np.full(7, 0.2)), release, limits)
    assert seg is not None
    assert release_on_tick(Trajectory((seg,)), release, 4e-4, CONTROL_PERIOD_S, limits, lambda _: False) is None
