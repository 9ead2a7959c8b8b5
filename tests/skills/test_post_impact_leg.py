"""The leg after a box impact (skills/box_separation.py): the separation gap on the array of tick times, and the
choice between the braking and the separation leg, the separation leg integrated only when it is needed."""

import math

import numpy as np
import pytest

from impactctl import pinv as pinv_module
from impactctl.planning.braking import braking_trajectory
from impactctl.robot import load_robot
from impactctl.skills import box_separation
from impactctl.skills.box_outcome import FreeRotation
from impactctl.skills.box_separation import (
    TICK_S,
    PostImpactLeg,
    impulse_drop,
    post_impact_leg,
    separation_gap,
    separation_leg,
)
from impactctl.steering.trajectory import Trajectory
from impactctl.types import JointState

Q = np.array([0.2, 0.3, -0.1, -1.9, 0.1, 2.2, 0.6])
TOL_M = 2e-4


@pytest.fixture(scope="module")
def arm():
    return load_robot("panda").arms["panda"]


@pytest.fixture(scope="module")
def impact(arm):
    """An impact state moving the tool at 0.58 m/s, the impulse's drop and the state after it."""
    qd = np.linalg.pinv(arm.jacobian(Q)) @ np.array([0.5, 0.0, 0.3, 0.0, 0.0, 0.0])
    drop, after = impulse_drop(JointState(Q, qd), -0.05 * qd)
    return drop, after, 0.9 * arm.limits.a_max


def gap_per_tick(arm, leg, offset, pivot, push, depth, rotation, deficit, horizon_s=0.15):
    """The gap of eq. 15 tick by tick, one leg state and one FK per tick (the definition)."""
    z = np.array([0.0, 0.0, 1.0])
    local = arm.fk(leg.start_state.q).rotation.T @ offset
    theta, gap, t = 0.0, math.inf, 0.0
    while t < horizon_s:
        theta += rotation.omega_at(theta) * TICK_S
        t += TICK_S
        T = arm.fk(leg.state_at(min(t, leg.duration)).q)
        p = T.translation + T.rotation @ local - deficit * t
        n = math.cos(theta) * push - math.sin(theta) * z
        gap = min(gap, -depth - float((p - pivot) @ n))
    return gap


@pytest.mark.parametrize("horizon_s", [0.15, 0.02])
def test_the_gap_on_the_array_of_ticks_is_the_tick_by_tick_gap(arm, impact, horizon_s):
    drop, after, a_max = impact
    tool = arm.fk(Q).translation
    push = np.array([0.86, 0.0, 0.51])
    push /= np.linalg.norm(push)
    rotation = FreeRotation(omega_plus=2.2, mass=1.0, d1=0.12, alpha1=0.9, inertia_pivot=0.02)
    offset, pivot, deficit = np.array([0.0, 0.0, -0.009]), tool + 0.1 * push, np.array([0.01, 0.0, -0.02])
    for leg in (Trajectory.concat(drop, braking_trajectory(after, a_max)),
                Trajectory.concat(drop, separation_leg(arm, after, a_max))):
        got = separation_gap(arm, leg, offset, pivot, push, 0.1, rotation, deficit, horizon_s)
        want = gap_per_tick(arm, leg, offset, pivot, push, 0.1, rotation, deficit, horizon_s)
        assert got == pytest.approx(want, rel=0.0, abs=1e-15)


@pytest.fixture
def count_separations(monkeypatch):
    """How many times the separation leg is integrated."""
    calls = []
    real = box_separation.separation_leg

    def counted(*args):
        calls.append(1)
        return real(*args)

    monkeypatch.setattr(box_separation, "separation_leg", counted)
    return calls


def gap_of(impact, braking_gap, separation_gap_m):
    """A gap per leg: ``braking_gap`` for the braking leg, ``separation_gap_m`` for the other one [m]."""
    drop, after, a_max = impact
    braking_s = Trajectory.concat(drop, braking_trajectory(after, a_max)).duration
    return lambda leg: braking_gap if leg.duration == braking_s else separation_gap_m


@pytest.mark.parametrize(("braking_gap", "other_gap", "chosen"), [
    (1e-3, 2e-3, "separation"), (2e-3, 1e-3, "braking"), (1e-3, 1e-3, "braking"), (-1e-4, -5e-3, "braking")])
def test_a_clear_braking_leg_defers_the_separation_leg_and_the_larger_gap_wins(arm, impact, count_separations,
                                                                                braking_gap, other_gap, chosen):
    """The braking leg keeps the pad behind the face (gap >= -tol): accepted without integrating the
    separation leg; asking for the trajectory integrates it once and takes the larger gap (braking on a tie)."""
    drop, after, a_max = impact
    post = post_impact_leg(arm, drop, after, a_max, gap_of(impact, braking_gap, other_gap), TOL_M)
    assert isinstance(post, PostImpactLeg)
    assert count_separations == []
    leg = post.trajectory
    assert post.trajectory is leg and len(count_separations) == 1
    braking = Trajectory.concat(drop, braking_trajectory(after, a_max))
    separation = Trajectory.concat(drop, separation_leg(arm, after, a_max))
    want = separation if chosen == "separation" else braking
    assert leg.duration == want.duration
    np.testing.assert_array_equal(leg.at_time(np.linspace(0.0, leg.duration, 50))[0],
                                  want.at_time(np.linspace(0.0, want.duration, 50))[0])


def test_a_braking_leg_on_the_face_needs_the_separation_leg_at_once(arm, impact, count_separations):
    drop, after, a_max = impact
    want = Trajectory.concat(drop, separation_leg(arm, after, a_max))  # (this module's, not counted)
    post = post_impact_leg(arm, drop, after, a_max, gap_of(impact, -1e-3, 5e-4), TOL_M)
    assert isinstance(post, PostImpactLeg) and len(count_separations) == 1
    assert post.trajectory.duration == want.duration
    assert len(count_separations) == 1  # the leg integrated for the decision is the one kept


def test_both_legs_on_the_face_refuse_the_candidate_with_the_larger_gap(arm, impact):
    drop, after, a_max = impact
    why = post_impact_leg(arm, drop, after, a_max, gap_of(impact, -1e-3, -5e-4), TOL_M)
    assert why == "braking after the impact the pad would stay on the face (-0.5 mm)"


def test_legs_past_the_position_limits_refuse_the_candidate(arm, impact):
    drop, after, a_max = impact
    near = JointState(after.q, after.qd)
    q = near.q.copy()
    j = int(np.argmax(np.abs(near.qd)))
    q[j] = arm.limits.q_max[j] - 1e-4 if near.qd[j] > 0 else arm.limits.q_min[j] + 1e-4
    at_limit = JointState(q, near.qd)
    drop_here, after_here = impulse_drop(at_limit, np.zeros(7))
    why = post_impact_leg(arm, drop_here, after_here, a_max, lambda leg: 1.0, TOL_M)
    assert why == "braking to rest after the impact would leave the joint limits"


def test_a_drop_past_the_position_limits_refuses_both_legs_without_integrating(arm, impact, count_separations):
    drop, after, a_max = impact
    j = int(np.argmax(np.abs(after.qd)))
    q = after.q.copy()
    q[j] = arm.limits.q_max[j] - 1e-5 if after.qd[j] > 0 else arm.limits.q_min[j] + 1e-5
    drop_here, after_here = impulse_drop(JointState(q, after.qd), np.zeros(7))
    assert not arm.within_limits(after_here.q)
    why = post_impact_leg(arm, drop_here, after_here, a_max, lambda leg: 1.0, TOL_M)
    assert why == box_separation.LIMITS_REFUSAL and count_separations == []


def test_the_separation_leg_stops_at_the_first_tick_outside(arm, impact):
    """With ``inside`` the leg is the same to the bit while every tick passes it; None at the first that does
    not, the ticks after it not integrated."""
    _, after, a_max = impact
    full = separation_leg(arm, after, a_max)
    asked = []

    def always(q):
        asked.append(q.copy())
        return True

    same = separation_leg(arm, after, a_max, always)
    assert same is not None and len(same.segments) == len(full.segments) == 2
    for a, b in zip(same.segments, full.segments, strict=True):
        np.testing.assert_array_equal(a.coeffs, b.coeffs)
        np.testing.assert_array_equal(a.breaks, b.breaks)
    ticks = full.segments[0].coeffs.shape[0]
    np.testing.assert_array_equal(np.array(asked[:ticks]), full.segments[0].coeffs[:, :, 0])
    asked.clear()

    def until_20(q):
        asked.append(q)
        return len(asked) <= 20

    assert separation_leg(arm, after, a_max, until_20) is None
    assert len(asked) == 21 < ticks


@pytest.mark.parametrize("kernel", ["numpy's gufunc", "np.linalg.svd (a numpy without svd_s)"])
def test_the_integrations_pinv_is_numpys_to_the_bit(kernel, monkeypatch):
    if kernel.startswith("np.linalg"):
        monkeypatch.setattr(pinv_module, "_SVD_S", None)
    else:
        assert pinv_module._SVD_S is not None  # this numpy has the kernel
    rng = np.random.default_rng(3)
    for J in (rng.normal(size=(6, 7)), np.vstack([rng.normal(size=(5, 7)), np.zeros((1, 7))])):
        np.testing.assert_array_equal(pinv_module.pinv(J), np.linalg.pinv(J))


def test_the_integrations_pinv_is_numpys_to_the_bit_on_the_arms_jacobians(arm):
    """At 300 random configurations (and their Jacobians with a row of zeros: a singular value below the
    cut-off), the thin SVD's kernel and the division as ``np.linalg.pinv`` gives them."""
    rng = np.random.default_rng(5)
    lo, hi = arm.limits.q_min, arm.limits.q_max
    for _ in range(300):
        J = arm.jacobian(rng.uniform(lo, hi))
        np.testing.assert_array_equal(pinv_module.pinv(J), np.linalg.pinv(J))
        J[2] = 0.0
        np.testing.assert_array_equal(pinv_module.pinv(J), np.linalg.pinv(J))


def test_the_position_check_is_within_limits(arm):
    """``position_check`` answers as ``Arm.within_limits`` inside, outside and on the limits."""
    rng = np.random.default_rng(6)
    lo, hi = arm.limits.q_min, arm.limits.q_max
    inside = box_separation.position_check(arm)
    qs = [rng.uniform(lo - 0.3, hi + 0.3) for _ in range(500)] + [lo.copy(), hi.copy(), np.nextafter(hi, np.inf)]
    answers = [inside(q) for q in qs]
    assert answers == [arm.within_limits(q) for q in qs]
    assert answers[-3:] == [True, True, False] and 0 < sum(answers[:500]) < 500


def test_the_gap_ticks_are_shared_read_only():
    rotation = FreeRotation(omega_plus=2.2, mass=1.0, d1=0.12, alpha1=0.9, inertia_pivot=0.02)
    times, theta = box_separation.gap_ticks(rotation, 0.15)
    assert box_separation.gap_ticks(rotation, 0.15)[1] is theta
    assert times.size == 150 and not theta.flags.writeable
    with pytest.raises(ValueError):
        theta[0] = 1.0
