"""A release's free joint velocities and posture chosen for the cycle (impactctl.skills.release_flow)."""

from dataclasses import replace

import numpy as np
import pytest

from impactctl.robot import load_robot
from impactctl.skills.release_flow import (
    BOUND_TOL,
    PROJECTION_STEPS,
    PROJECTION_TOL_M,
    FreeRelease,
    _Bounds,
    _SelfMotion,
    com_jacobian,
    flowing_release,
    free_directions,
    violation,
)
from impactctl.skills.toss import DEFAULT_THROWS
from impactctl.skills.toss_cycle import flowing_estimate
from impactctl.skills.toss_nlp import Q_MARGIN, QD_FRACTION, ROOM_FRACTION
from impactctl.skills.toss_release import ReleaseSolver
from impactctl.spatial import se3_to_matrix, skew
from impactctl.steering.dimit import goto_time
from impactctl.types import JointState

GRASP = np.eye(4)
GRASP[2, 3] = 0.025  # the CoM 2.5 cm below the tool point (a 5 cm parcel held by its top face)
INERTIA = np.array([0.3 / 12 * (0.06**2 + 0.05**2), 0.3 / 12 * (0.08**2 + 0.05**2), 0.3 / 12 * (0.08**2 + 0.06**2)])
LIFT = np.array([0.0, 0.45, 0.0, -2.1, 0.0, 2.55, 0.785])  # above a table in front of the arm
TARGET = np.array([0.06, 0.72, 0.12])  # a container's opening on the arm's left
PICK = np.array([-0.2, 0.5, -0.1, -2.0, 0.1, 2.5, 0.4])  # the next pick's pre-grasp, at rest


@pytest.fixture(scope="module")
def arm():
    return load_robot("panda").arms["panda"]


@pytest.fixture(scope="module")
def limits():
    lim = load_robot("panda").limits(["panda"])
    return replace(lim, a_max=0.9 * lim.a_max)


@pytest.fixture(scope="module")
def candidate(arm):
    sol = ReleaseSolver([arm]).solve([LIFT], np.random.default_rng(0), GRASP, TARGET, np.zeros(3), (1000.0, 0.0, 1.0),
                                     INERTIA, None, throw=DEFAULT_THROWS[0])
    assert sol.candidates
    return sol.candidates[0]


def test_the_free_directions_leave_the_com_velocity_unchanged(arm, candidate):
    N = free_directions(arm, candidate.state.q, GRASP)
    _, J_o = com_jacobian(arm, candidate.state.q, GRASP)
    assert N.shape == (7, 4)
    np.testing.assert_allclose(N.T @ N, np.eye(4), atol=1e-12)
    assert np.abs(J_o @ N).max() < 1e-12


def test_the_chosen_release_lands_where_the_candidate_does_within_its_bounds_and_sooner(arm, limits, candidate):
    cost = flowing_estimate(JointState(LIFT), limits, (PICK,))
    new = flowing_release(candidate, FreeRelease(arm, GRASP, INERTIA, lambda c: None), cost)
    assert cost(new.state) < cost(candidate.state) - 1e-3
    assert np.linalg.norm(new.landing.position - candidate.landing.position) < 1e-6
    np.testing.assert_allclose(new.landing.velocity, candidate.landing.velocity, atol=1e-6)
    np.testing.assert_allclose(new.object_pose[:3, 3], candidate.object_pose[:3, 3], atol=1e-8)
    assert violation(arm, new.state.q, new.state.qd) == 0.0
    assert new.landing_rotation is not None


def test_a_refused_choice_keeps_the_candidate(arm, limits, candidate):
    cost = flowing_estimate(JointState(LIFT), limits, (PICK,))
    assert flowing_release(candidate, FreeRelease(arm, GRASP, INERTIA, lambda c: "refused"), cost) is candidate


def test_the_bounds_are_the_release_nlps(arm, candidate):
    q = candidate.state.q
    assert violation(arm, q, candidate.state.qd) == 0.0
    assert violation(arm, q, np.full(7, arm.limits.v_max.max())) > 0.0  # beyond 0.9 of the speed limits


def _plain_com(arm, q):
    """The CoM's position and ``J_o`` by the module doc's formulas with Arm.fk and Arm.jacobian."""
    T_tool = se3_to_matrix(arm.fk(q))
    p = (T_tool @ GRASP)[:3, 3]
    J = arm.jacobian(q)
    return p, J[:3] - skew(p - T_tool[:3, 3]) @ J[3:]


def _plain_violation(arm, q, qd):
    lim = arm.limits
    room = qd * np.abs(qd) / (2.0 * ROOM_FRACTION * lim.a_max)
    twist = arm.jacobian(q) @ qd
    parts = [np.abs(qd) - QD_FRACTION * lim.v_max, q + room - (lim.q_max - Q_MARGIN),
             (lim.q_min + Q_MARGIN) - (q - room),
             np.array([np.linalg.norm(twist[:3]) - arm.ee_v_max, np.linalg.norm(twist[3:]) - arm.ee_w_max])]
    return float(sum(np.sum(np.maximum(p - BOUND_TOL, 0.0) ** 2) for p in parts))


def test_the_self_motion_is_that_of_the_plain_formulas_bit_for_bit(arm, candidate):
    """One kinematics pass, the pinv replica and the Jacobian kept for the bounds give the bits of the module
    doc's formulas with Arm.fk, Arm.jacobian and np.linalg.pinv (the choice must not move: it is a search)."""
    q0, qd0 = candidate.state.q, candidate.state.qd
    p_o, J_o = _plain_com(arm, q0)
    assert all(a.tobytes() == b.tobytes() for a, b in zip(com_jacobian(arm, q0, GRASP), (p_o, J_o), strict=True))
    N = free_directions(arm, q0, GRASP)
    motion = _SelfMotion(arm, GRASP, q0, p_o, J_o @ qd0, N)
    bounds = _Bounds.of(arm)
    rng = np.random.default_rng(3)
    x0 = np.concatenate([np.zeros(4), N.T @ qd0])
    compared = missed = 0
    for scale in (0.01, 0.1, 0.4, 1.5):
        for _ in range(60):
            x = x0 + scale * rng.normal(size=8)
            q = q0 + N @ x[:4]
            for _ in range(PROJECTION_STEPS):
                p, J = _plain_com(arm, q)
                if float(np.linalg.norm(p - p_o)) <= PROJECTION_TOL_M:
                    break
                q = q - np.linalg.pinv(J) @ (p - p_o)
            else:
                assert motion.state_and_jacobian(x) is None
                missed += 1
                continue
            J_pinv = np.linalg.pinv(J)
            qd = J_pinv @ (J_o @ qd0) + (np.eye(7) - J_pinv @ J) @ (N @ x[4:])
            found = motion.state_and_jacobian(x)
            assert found is not None
            s, J_tool = found
            assert s.q.tobytes() == q.tobytes() and s.qd.tobytes() == qd.tobytes()
            assert J_tool.tobytes() == arm.jacobian(q).tobytes()
            assert bounds.violation(s.q, s.qd, J_tool) == _plain_violation(arm, q, qd) == violation(arm, q, qd)
            compared += 1
    assert compared > 150 and missed > 0  # both ways out of the projection were taken


def test_the_flowing_estimate_is_that_of_goto_time_bit_for_bit(limits):
    """The estimate's rows made once (goto_lists) give goto_time's bits, for one to six goals (past
    SCALAR_MAX_PAIRS: goto_time itself), at rest or moving, with releases beyond the speed limits (inf)."""
    rng = np.random.default_rng(4)
    lim = limits

    def state(speed: float) -> JointState:
        return JointState(rng.uniform(lim.q_min, lim.q_max), speed * rng.uniform(-1.0, 1.0, 7) * lim.v_max)

    compared = infinite = 0
    for n_goals in range(1, 7):
        for _ in range(40):
            start = state(float(rng.choice([0.0, 0.5])))
            goals = tuple(state(float(rng.choice([0.0, 0.3]))) if rng.random() < 0.7
                          else rng.uniform(lim.q_min, lim.q_max) for _ in range(n_goals))
            estimate = flowing_estimate(start, lim, goals)
            states = [g if isinstance(g, JointState) else JointState(g) for g in goals]
            q_goal, qd_goal = np.array([s.q for s in states]), np.array([s.qd for s in states])
            for speed in (0.2, 0.9, 1.0):
                release = state(speed)
                if speed == 1.0:  # one joint beyond its speed limit (VEL_RTOL): no profile, inf
                    k = int(rng.integers(7))
                    release = JointState(release.q, np.where(np.arange(7) == k, (1.0 + 1e-6) * lim.v_max, release.qd))
                want = float(goto_time(start.q, start.qd, release.q, release.qd, lim)
                             + np.min(goto_time(release.q, release.qd, q_goal, qd_goal, lim)))
                got = estimate(release)
                assert np.float64(got).tobytes() == np.float64(want).tobytes()
                compared += 1
                infinite += int(np.isinf(want))
    assert compared == 720 and infinite > 0
