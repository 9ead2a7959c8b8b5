"""Closed-form starts of the toss release solve (toss_start): points of the desired arc, inside the bounds."""

import numpy as np
import pytest

from impactctl.robot import load_robot
from impactctl.skills import toss_nlp
from impactctl.skills.ballistics import G, landing
from impactctl.skills.toss_nlp import ThrowCriterion
from impactctl.skills.toss_release import GOOD_TOL_M, ReleaseSolver, object_release_state
from impactctl.skills.toss_start import arc_starts, throw_velocities

GRASP = np.eye(4)
GRASP[2, 3] = 0.05
TARGET = np.array([0.8, 0.3, 0.0])  # about where the example tasks toss (0.8 m from the base)
V_LAND = np.array([1.0, 0.3, -2.5])


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda").arms["panda"]


def _starts(panda):
    return list(arc_starts(panda, [panda.home], GRASP, TARGET, V_LAND, toss_nlp.QD_FRACTION,
                           toss_nlp.ROOM_FRACTION, toss_nlp.Q_MARGIN))


def test_every_start_is_on_the_arc_and_the_feasible_ones_land_with_the_desired_velocity(panda):
    starts = _starts(panda)
    assert any(s.feasible for s in starts)
    for s in starts:
        q, qd = s.x0[:7], s.x0[7:]
        T, twist, _, _ = object_release_state([panda], [q], [qd], GRASP)  # Pinocchio FK, numpy ballistics
        on_arc = TARGET - V_LAND * s.tau_s - np.array([0.0, 0.0, 0.5 * G * s.tau_s**2])
        assert np.linalg.norm(T[:3, 3] - on_arc) < 2e-6
        if s.feasible:
            got = landing(T[:3, 3], twist[:3], TARGET[2])
            assert np.linalg.norm(got.position - TARGET) < 1e-4
            assert np.linalg.norm(got.velocity - V_LAND) < 2e-4
            assert abs(got.time_s - s.tau_s) < 1e-4


def test_feasible_starts_come_first_and_satisfy_the_nlp_bounds(panda):
    starts = _starts(panda)
    flags = [s.feasible for s in starts]
    assert flags == sorted(flags, reverse=True) and flags[0]
    lim = panda.limits
    for s in (s for s in starts if s.feasible):
        q, qd = s.x0[:7], s.x0[7:]
        assert np.all(np.abs(qd) <= toss_nlp.QD_FRACTION * lim.v_max)
        room = qd * np.abs(qd) / (2.0 * toss_nlp.ROOM_FRACTION * lim.a_max)
        assert np.all(q + room <= lim.q_max - toss_nlp.Q_MARGIN) and np.all(q - room >= lim.q_min + toss_nlp.Q_MARGIN)
        tw = panda.twist(q, qd)
        assert np.linalg.norm(tw[:3]) <= panda.ee_v_max and np.linalg.norm(tw[3:]) <= panda.ee_w_max


def test_throw_velocities_meet_the_default_throw_criterion(panda):
    crit = ThrowCriterion(30.0, 1.0, 0.2)
    for v in throw_velocities(panda, panda.home, TARGET, crit):
        assert -v[2] >= crit.descent_speed
        assert np.degrees(np.arctan2(-v[2], np.linalg.norm(v[:2]))) >= crit.descent_deg
        assert v[:2] @ (TARGET[:2] - panda.fk(panda.home).translation[:2]) > 0  # away from the arm, towards it


def test_turned_throw_velocities_keep_the_criterion_and_turn_only_the_horizontal_direction(panda):
    crit = ThrowCriterion(30.0, 1.0, 0.2)
    straight = throw_velocities(panda, panda.home, TARGET, crit)
    fan = throw_velocities(panda, panda.home, TARGET, crit, turns_deg=(0.0, 20.0, -40.0))
    assert len(fan) == 3 * len(straight)
    np.testing.assert_array_equal(np.array(fan[:len(straight)]), np.array(straight))  # no turn: the same bits
    for k, turn in enumerate((0.0, 20.0, -40.0)):
        for v, v0 in zip(fan[k * len(straight):(k + 1) * len(straight)], straight, strict=True):
            assert v[2] == v0[2] and np.linalg.norm(v[:2]) == pytest.approx(np.linalg.norm(v0[:2]), rel=1e-12)
            angle = np.degrees(np.arctan2(np.cross(v0[:2], v[:2]), v0[:2] @ v[:2]))  # counter-clockwise
            assert angle == pytest.approx(turn, abs=1e-9)


def test_solver_result_is_reproducible_and_lands(panda):
    """Same inputs, same generator seed: the same candidates (the starts draw nothing else at random)."""
    args = (GRASP, TARGET, V_LAND, (1000.0, 0.0, 1.0), np.array([5e-4, 8e-4, 1.1e-3]), None)
    sols = [ReleaseSolver([panda]).solve([panda.home.copy()], np.random.default_rng(3), *args) for _ in range(2)]
    assert sols[0].candidates
    assert len(sols[0].candidates) == len(sols[1].candidates)
    for a, b in zip(sols[0].candidates, sols[1].candidates, strict=True):
        np.testing.assert_array_equal(a.state.q, b.state.q)
        np.testing.assert_array_equal(a.state.qd, b.state.qd)
        assert a.position_error_m <= GOOD_TOL_M


def test_two_arm_starts_keep_the_grasp_and_move_the_object_along_the_arc():
    from impactctl.skills.toss_start import two_arm_arc_starts
    from impactctl.spatial import se3_to_matrix

    cell = load_robot("dual_panda")
    left, right = cell.arms["left"], cell.arms["right"]
    current = [left.home.copy(), right.home.copy()]
    T_obj = se3_to_matrix(left.fk(current[0])) @ GRASP
    grasp2 = np.linalg.inv(T_obj) @ se3_to_matrix(right.fk(current[1]))  # whatever both hold now
    # the arc of a throw released 10 cm ahead of and 5 cm above where the object is now
    release = landing(T_obj[:3, 3] + np.array([0.1, 0.0, 0.05]), np.array([0.3, 0.0, 0.2]), 0.0)
    target, v_land = release.position, release.velocity
    starts = list(two_arm_arc_starts([left, right], current, np.random.default_rng(0), GRASP, grasp2, target,
                                     v_land, 0.5, 0.0, 0.5))  # the run-up starts above z = 0
    assert any(s.feasible for s in starts)
    for s in starts:
        q1, qd1, q2, qd2 = np.split(s.x0, 4)
        T1 = se3_to_matrix(left.fk(q1)) @ GRASP
        np.testing.assert_allclose(T1[:3, :3], T_obj[:3, :3], atol=1e-6)  # translated, not turned
        np.testing.assert_allclose(se3_to_matrix(right.fk(q2)), T1 @ grasp2, atol=1e-6)
        v0 = v_land + np.array([0.0, 0.0, G * s.tau_s])
        run_up_s = max(float(np.max(np.abs(qd) / (0.5 * arm.limits.a_max))) for arm, qd in ((left, qd1), (right, qd2)))
        assert T1[2, 3] - 0.5 * v0[2] * run_up_s >= 0.0  # the run-up (planning/run_up.py) stays above z = 0
        on_arc = target - v_land * s.tau_s - np.array([0.0, 0.0, 0.5 * G * s.tau_s**2])
        np.testing.assert_allclose(T1[:3, 3], on_arc, atol=1e-6)
        if s.feasible:
            for arm, q, qd in ((left, q1, qd1), (right, q2, qd2)):
                np.testing.assert_allclose(arm.twist(q, qd), np.r_[v0, 0.0, 0.0, 0.0], atol=1e-6)


def test_closed_form_candidates_are_optima_that_land_exactly(panda):
    """One arm, no target.rpy, a desired landing velocity: feasible arc starts are kept as they are (no IPOPT);
    they land on the target with the desired velocity and eq. 12's objective is zero there."""
    sol = ReleaseSolver([panda]).solve([panda.home.copy()], np.random.default_rng(0), GRASP, TARGET, V_LAND,
                                       (1000.0, 0.0, 1.0), np.array([5e-4, 8e-4, 1.1e-3]), None)
    assert sol.candidates and sol.solves < 2 * len(sol.candidates)  # at most one IPOPT solve per candidate
    for c in sol.candidates:
        assert c.position_error_m < 1e-6
        assert np.linalg.norm(c.landing.velocity - V_LAND) < 1e-3
    assert sol.candidates[0].landing_rotation is not None  # the parcel's pose after the step (eq. 10)


def test_robust_fan_descends_steeply_enough_and_its_arcs_have_starts(panda):
    from impactctl.skills.toss_start import robust_fan

    fan = robust_fan(panda, TARGET, np.radians(60.0))
    assert fan
    for v in fan:
        assert np.degrees(np.arctan2(-v[2], np.linalg.norm(v[:2]))) >= 60.0 - 1e-9
    assert len(robust_fan(panda, TARGET, np.radians(30.0))) > len(fan)  # a shallower bound admits more arcs
    starts = [next(arc_starts(panda, [panda.home], GRASP, TARGET, v, toss_nlp.QD_FRACTION, toss_nlp.ROOM_FRACTION,
                              toss_nlp.Q_MARGIN, run_up_from=panda.home), None) for v in fan]
    assert sum(s is not None and s.feasible for s in starts) >= len(fan) // 2


def test_the_tool_never_leaves_its_reach_sphere_and_an_ik_outside_it_fails(panda):
    from impactctl.skills.toss_start import tool_reach
    from impactctl.spatial import matrix_to_se3

    reach = tool_reach(panda)
    assert reach is not None
    centre, radius = reach
    rng = np.random.default_rng(8)
    lim = panda.limits
    dist = [float(np.linalg.norm(panda.fk(rng.uniform(lim.q_min, lim.q_max)).translation - centre))
            for _ in range(2000)]
    assert max(dist) <= radius
    assert max(dist) > 0.75 * radius  # the bound is not vacuous
    T = np.eye(4)
    T[:3, 3] = centre + np.array([radius + 0.01, 0.0, 0.0])
    assert panda.ik(matrix_to_se3(T), rng, n_solutions=1, max_restarts=5) == []
