"""The box skill's run-up check (skills/box_slots.py ``run_up_blocked``): its samples taken on the array of sample
times are the states ``state_at`` gives one by one, and the verdict is the one-by-one scan's."""

import numpy as np
import pytest

from impactctl.planning.braking import braking_trajectory
from impactctl.robot import load_robot
from impactctl.skills.box_slots import RUN_UP_SAMPLES, run_up_blocked
from impactctl.types import JointState


@pytest.fixture(scope="module")
def arm():
    return load_robot("panda").arms["panda"]


class Recorder:
    """A checker that records what it is asked and refuses the ``refuse``-th configuration (None: none)."""

    def __init__(self, refuse=None):
        self.asked, self.refuse = [], refuse

    def is_valid(self, q):
        self.asked.append(np.array(q))
        return len(self.asked) - 1 != self.refuse

    def first_collision(self, q):
        return "a recorded obstacle"


def _state(arm, rng):
    mid = 0.5 * (arm.limits.q_min + arm.limits.q_max)
    return JointState(mid + rng.uniform(-0.3, 0.3, arm.nq), rng.uniform(-0.8, 0.8, arm.nq))


def test_the_run_up_samples_are_the_state_at_samples_to_the_bit(arm):
    rng = np.random.default_rng(11)
    a_max = 0.5 * arm.limits.a_max
    checked = 0
    for _ in range(40):
        state = _state(arm, rng)
        back = braking_trajectory(JointState(state.q, -state.qd), a_max)
        if not arm.within_limits(back.end_state.q):
            continue
        checker = Recorder()
        assert run_up_blocked(arm, state, a_max, checker) == ""
        want = [back.state_at(float(t)).q for t in np.linspace(0.0, back.duration, RUN_UP_SAMPLES)]
        np.testing.assert_array_equal(np.array(checker.asked), np.array(want))
        checked += 1
    assert checked >= 30


def test_a_refused_sample_names_the_obstacle_and_the_time_before_the_impact(arm):
    rng = np.random.default_rng(12)
    a_max = 0.5 * arm.limits.a_max
    state = _state(arm, rng)
    back = braking_trajectory(JointState(state.q, -state.qd), a_max)
    assert arm.within_limits(back.end_state.q)
    checker = Recorder(refuse=3)
    why = run_up_blocked(arm, state, a_max, checker)
    t = np.linspace(0.0, back.duration, RUN_UP_SAMPLES)[3]
    assert why == f"the run-up into the impact passes through a recorded obstacle ({1e3 * t:.0f} ms before it)"
    assert len(checker.asked) == 4
