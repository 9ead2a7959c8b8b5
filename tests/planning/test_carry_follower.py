"""The carry follower (impactctl.planning.carry.follow_arm): the Newton iterate from the predictor reaches
the tool pose, on the branch of the previous sample, with the joint velocity the full twist solve gives."""

from __future__ import annotations

import numpy as np
import pytest

from impactctl.errors import UnreachableTarget
from impactctl.planning.carry import follow_arm
from impactctl.robot import load_robot
from impactctl.robot.ik import min_norm_step, solve_small
from impactctl.spatial import se3_to_matrix


@pytest.fixture(scope="module")
def arm():
    return load_robot("dual_panda").arms["left"]


def _moving_tool(arm, q0: np.ndarray, qd: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q(t), tool pose (4x4), tool twist) along q(t) = q0 + t qd: a pose the arm can follow exactly."""
    q = q0 + t * qd
    return q, se3_to_matrix(arm.fk(q)), arm.twist(q, qd)


def test_the_follower_tracks_a_moving_tool_to_the_ik_tolerance(arm):
    rng = np.random.default_rng(2)
    dt = 0.01
    for _ in range(5):
        lo, hi = arm.limits.q_min + 0.3, arm.limits.q_max - 0.3  # q(t) stays well inside the limits
        q0 = np.clip(arm.home + rng.normal(0.0, 0.3, 7), lo, hi)
        qd = rng.normal(0.0, 0.3, 7)
        q_prev, qd_prev = q0, arm.joint_velocity_for_twist(q0, arm.twist(q0, qd)).qd
        for k in range(1, 30):
            _, T, tw = _moving_tool(arm, q0, qd, k * dt)
            q, qdot, ratio = follow_arm(arm, "left", T, tw, q_prev, qd_prev, dt, k * dt, rng)
            M = se3_to_matrix(arm.fk(q))
            assert np.abs(M[:3, 3] - T[:3, 3]).max() < 1e-9
            assert np.abs(M[:3, :3] - T[:3, :3]).max() < 1e-9
            full = arm.joint_velocity_for_twist(q, tw)
            assert full.achievable
            np.testing.assert_allclose(qdot, full.qd, atol=1e-9)  # the same minimum-norm velocity
            assert ratio == pytest.approx(float(np.max(np.abs(full.qd) / arm.limits.v_max)), abs=1e-9)
            assert np.abs(q - q_prev).max() < 0.05  # the branch of the previous sample
            q_prev, qd_prev = q, qdot


def test_the_follower_reports_a_twist_beyond_the_joint_velocity_limits(arm):
    rng = np.random.default_rng(0)
    q0 = arm.home.copy()
    qd = 3.0 * arm.limits.v_max * np.sign(rng.normal(size=7))  # 3x every limit
    _, T, tw = _moving_tool(arm, q0, qd, 1e-3)
    _, _, ratio = follow_arm(arm, "left", T, tw, q0, np.zeros(7), 1e-3, 1e-3, rng)
    assert ratio > 1.0


def test_the_follower_refuses_a_pose_it_cannot_reach_nearby(arm):
    rng = np.random.default_rng(0)
    T = se3_to_matrix(arm.fk(arm.home))
    T[:3, 3] += [2.0, 0.0, 0.0]  # 2 m out of the workspace
    with pytest.raises(UnreachableTarget, match="cannot follow"):
        follow_arm(arm, "left", T, np.zeros(6), arm.home.copy(), np.zeros(7), 0.01, 0.01, rng)


def test_the_small_solves_match_numpy(arm):
    rng = np.random.default_rng(4)
    J = arm.jacobian(arm.home)
    b = rng.normal(size=6)
    np.testing.assert_allclose(min_norm_step(J, b), np.linalg.lstsq(J, b, rcond=None)[0], atol=1e-12)
    A = rng.normal(size=(6, 6)) + 6 * np.eye(6)
    np.testing.assert_allclose(solve_small(A, b), np.linalg.solve(A, b), atol=1e-13)
    with pytest.raises(np.linalg.LinAlgError):
        solve_small(np.zeros((6, 6)), b)
