"""The box impact's pad, the arm's inertia at the pad's edge and the post-impact leg (box_impact, box_separation)."""

import numpy as np
import pytest

from impactctl.robot import load_robot
from impactctl.skills.box_impact import contact_inertia, pad_face, solve_impact
from impactctl.skills.box_separation import IMPULSE_TICKS, TICK_S, impulse_drop, separation_leg
from impactctl.skills.boxing import arm_inertia
from impactctl.skills.geometry import tool_orientations
from impactctl.types import JointState

Q = np.array([0.2, 0.3, -0.1, -1.9, 0.1, 2.2, 0.6])


@pytest.fixture(scope="module")
def arm():
    return load_robot("panda").arms["panda"]


def test_the_pad_is_the_closed_fingertips(arm):
    """The rubber tips of the URDF (17.5 x 15.2 mm each, side by side): 17.5 x 30.36 mm; the lowest edge is
    half the pad below the tool point, by 8.75 mm with the fingers side by side, 15.2 mm stacked."""
    c = pad_face(arm).corners
    np.testing.assert_allclose(np.ptp(c, axis=0), [0.0175, 0.03036], atol=1e-6)  # 2 x (7.58 + 7.6) mm
    side, stacked = tool_orientations([1.0, 0.0, 0.0], [0.0, 0.0, -1.0], 4)[:2]
    off, height = pad_face(arm).edge(side)
    assert off[2] == pytest.approx(-0.00875, abs=1e-6) and height == pytest.approx(0.0175, abs=1e-6)
    off, height = pad_face(arm).edge(stacked)
    assert off[2] == pytest.approx(-0.01518, abs=1e-6) and height == pytest.approx(0.03036, abs=1e-6)
    # the lowest edge is the pad's other side: 30.36 mm long side by side, 17.5 mm stacked
    assert pad_face(arm).edge_half_length(side) == pytest.approx(0.01518, abs=1e-6)
    assert pad_face(arm).edge_half_length(stacked) == pytest.approx(0.00875, abs=1e-6)


def test_contact_inertia_at_the_tool_point_is_the_tool_points(arm):
    np.testing.assert_allclose(contact_inertia(arm, Q, np.zeros(3)), arm_inertia(arm.jacobian(Q), arm.mass_matrix(Q)),
                               rtol=1e-9)
    assert not np.allclose(contact_inertia(arm, Q, [0.0, 0.0, -0.015]), contact_inertia(arm, Q, np.zeros(3)))


def test_sticking_impact_leaves_pad_and_face_together():
    """J = W⁻¹ c₀ (plastic, sticking): the relative velocity after is zero and ω = rᵀJ/I_O."""
    lam_inv = np.linalg.inv(np.diag([3.0, 2.0, 1.5]))
    r, I_O = np.array([0.15, 0.0, 0.1]), 0.02
    c0 = 1.1 * np.array([0.15, 0.0, 0.1]) * 4.0
    sol = solve_impact(lam_inv, r, I_O, c0, np.array([1.0, 0.0, 0.0]), mu=1.2)
    assert sol is not None and sol.sticking
    np.testing.assert_allclose(c0 - (lam_inv + np.outer(r, r) / I_O) @ sol.impulse, 0.0, atol=1e-12)
    assert sol.omega == pytest.approx(r @ sol.impulse / I_O)


def test_impulse_drop_takes_the_velocity_change_within_its_ticks():
    s = JointState(Q, np.full(7, 0.5))
    seg, after = impulse_drop(s, np.full(7, -0.1))
    np.testing.assert_allclose(after.qd, 0.4)
    assert seg.breaks[-1] == pytest.approx(IMPULSE_TICKS * TICK_S)


def test_separation_leg_brakes_the_tool_along_its_velocity_to_rest(arm):
    qd = np.linalg.pinv(arm.jacobian(Q)) @ np.array([0.5, 0.0, 0.3, 0.0, 0.0, 0.0])
    leg = separation_leg(arm, JointState(Q, qd), 0.9 * arm.limits.a_max)
    v0 = np.array([0.5, 0.0, 0.3])
    speeds = [float(v0 / np.linalg.norm(v0) @ (arm.jacobian(leg.state_at(t).q) @ leg.state_at(t).qd)[:3])
              for t in np.arange(0.0, 0.06, 0.01)]
    assert np.all(np.diff(speeds) < 0)  # the tool slows along its approach from the first tick
    np.testing.assert_allclose(leg.end_state.qd, 0.0, atol=1e-12)
