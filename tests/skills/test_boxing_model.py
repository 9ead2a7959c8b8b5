"""The impulse model of impact boxing (paper sec. VI, eqs. 13-22): numbers and feasibility conditions."""

import numpy as np
import pytest

from impactctl.errors import InfeasibleSkill
from impactctl.skills.boxing import boxing_impulse
from impactctl.skills.geometry import rpy_to_matrix, transform

G = 9.81


def uniform_inertia(m, s):
    a, b, c = s
    return m / 12.0 * np.array([b * b + c * c, a * a + c * c, a * a + b * b])


def box(size=(0.2, 0.1, 0.2), mass=0.5, mu=0.6, e=0.1, push=(0.0, 1.0), rpy=(0.0, 0.0, 0.0), xy=(0.0, 0.0), **kw):
    s = np.array(size)
    T = transform(rpy_to_matrix(rpy), [xy[0], xy[1], 0.5 * s[2]])
    kw.setdefault("sticking_conditions", True)  # the approach along v_M+ (eq. 20, the pivot lifting) judged
    return boxing_impulse(s, T, mass, uniform_inertia(mass, s), mu, e, push, **kw)


def test_omega_plus_against_hand_computation():
    # 0.5 kg, depth a = 0.1 m along the push (+y), height h = 0.2 m, margin 15 %:
    # I_O = m (a^2 + h^2) / 3 = 0.5 * 0.05 / 3 = 8.3333e-3 kg m^2; d1 = sqrt(0.05^2 + 0.1^2) = 0.111803 m;
    # sin a1 = 0.1 / 0.111803 = 0.894427; E_min = 0.5 * 9.81 * 0.111803 * 0.105573 = 0.0578957 J;
    # w+ = sqrt(2 * 1.15 * 0.0578957 / 8.3333e-3) = 3.99740 rad/s.
    p = box()
    assert p.feasible, [c.message for c in p.violations()]
    assert p.inertia_pivot == pytest.approx(0.5 * 0.05 / 3.0, rel=1e-12)
    assert p.d1 == pytest.approx(0.1118034, rel=1e-6)
    assert np.sin(p.alpha1) == pytest.approx(0.894427, rel=1e-6)
    assert p.energy_min == pytest.approx(0.0578957, rel=1e-5)
    assert p.omega_plus == pytest.approx(3.99740, rel=1e-5)


@pytest.mark.parametrize("margin", [0.0, 0.15, 0.5])
def test_energy_balance_eq17(margin):
    p = box(energy_margin=margin)
    lhs = 0.5 * p.inertia_pivot * p.omega_plus ** 2
    rhs = (1.0 + margin) * 0.5 * G * p.d1 * (1.0 - np.sin(p.alpha1))
    assert lhs == pytest.approx(rhs, rel=1e-12)
    assert p.energy_margin == margin


def test_impact_point_and_velocity_geometry():
    p = box()
    u, z = np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])
    np.testing.assert_allclose(p.push_direction, u, atol=1e-12)
    np.testing.assert_allclose(p.pivot, [0.0, 0.05, 0.0], atol=1e-12)  # far bottom edge, in line with the CoM
    np.testing.assert_allclose(p.impact_point, [0.0, -0.05, 0.15], atol=1e-12)  # near face, l = 0.75 h
    OM = p.impact_point - p.pivot
    assert np.tan(p.psi) == pytest.approx(OM[2] / -OM[1])  # eq. 13: OM = [l cot psi, 0, l]
    # eq. 16 (corrected): v_M = w x OM = w (l u + x_M z), perpendicular to OM, |v_M| = w |OM|.
    np.testing.assert_allclose(p.impact_velocity, p.omega_plus * (0.15 * u + 0.1 * z), atol=1e-12)
    assert abs(p.impact_velocity @ OM) < 1e-12
    # the pad's impulse gives the angular momentum about the pivot: (OM x J).e = l J_n + x_M J_t = I_O w
    assert np.cross(OM, p.tool_impulse) @ p.axis == pytest.approx(p.inertia_pivot * p.omega_plus)
    assert p.tool_impulse @ u * 0.15 + p.tool_impulse @ z * 0.1 == pytest.approx(p.inertia_pivot * p.omega_plus)
    np.testing.assert_allclose(p.tool_velocity, p.impact_velocity, atol=1e-12)  # no arm inertia: k = 1


def test_pose_after_quarter_turn_onto_the_far_face():
    p = box()
    T = p.pose_after
    # CoM height is now half the old depth, the old +y face lies on the table, the pivot edge is unchanged.
    assert T[2, 3] == pytest.approx(0.05)
    assert T[1, 3] == pytest.approx(0.05 + 0.1)
    np.testing.assert_allclose(T[:3, :3] @ [0.0, 1.0, 0.0], [0.0, 0.0, -1.0], atol=1e-12)


def test_push_direction_is_snapped_to_a_face_normal_and_yaw_is_handled():
    p = box(rpy=(0.0, 0.0, np.pi / 2), push=(0.1, 1.0))  # box x-axis along world y
    np.testing.assert_allclose(p.push_direction, [0.0, 1.0, 0.0], atol=1e-12)
    assert p.depth == pytest.approx(0.2)  # the box's x edge now lies along the push


# A table of parcels: (label, box kwargs, first violated condition or None). pad_friction is μ_pad.
CASES = [
    ("tall narrow parcel", dict(size=(0.2, 0.1, 0.2)), None),
    ("standing parcel, push along its short side", dict(size=(0.3, 0.2, 0.3), mass=2.0), None),
    ("too thin (impact height below the pad)", dict(size=(0.2, 0.01, 0.02)), "eq. 19 (thickness)"),
    ("deeper than the impact height (x_M/l = 1.07), rough pad: tilts", dict(size=(0.2, 0.16, 0.2),
                                                                          pad_friction=1.2), None),
    ("flat parcel: x_M/l = 2 > mu_pad", dict(size=(0.2, 0.15, 0.1), pad_friction=0.9), "eq. 20"),
    ("slender parcel hit low: the pad lifts the pivot", dict(size=(0.2, 0.08, 0.2), impact_height_ratio=0.6),
     "eq. 14 (unilateral)"),
    ("CoM high up: d1 > d2", dict(com_offset=(0.0, 0.0, 0.03), impact_height_ratio=0.95), "eq. 22"),
    ("bouncy and too much energy: rolls over S2", dict(e=1.0, energy_margin=2.0), "S2 roll-over"),
    ("tilt of a half turn", dict(tilt=np.pi), "tilt"),
    ("faster than the tool", dict(size=(0.3, 0.6, 0.9), tool_speed_limit=0.5), "tool speed"),
]


@pytest.mark.parametrize("label,kw,violated", CASES, ids=[c[0] for c in CASES])
def test_feasibility_table(label, kw, violated):
    com = kw.pop("com_offset", None)
    if com is not None:
        kw["com_offset"] = com
    p = box(**kw)
    bad = [c.name for c in p.violations()]
    if violated is None:
        assert p.feasible, bad
        p.raise_if_infeasible()
    else:
        assert bad and bad[0] == violated, (label, bad)
        with pytest.raises(InfeasibleSkill) as err:
            p.raise_if_infeasible()
        assert err.value.condition == violated
        msg = str(err.value)
        assert msg.startswith("the parcel cannot be boxed: ")
        assert VIOLATION_WORDS[violated] in msg.split(": ", 1)[1].split(" (also: ")[0], msg  # its own reason first


# What the message of each violated condition must say (the first violation's reason, in words).
VIOLATION_WORDS = {
    "eq. 19 (thickness)": "the parcel is too thin",
    "eq. 20": "the pad slides on the face",
    "eq. 14 (unilateral)": "the table must push up at the pivot",
    "eq. 22": "would tip over the next edge",
    "S2 roll-over": "J needed to tip over the next edge",
    "tilt": "one impulse tips the parcel by one quarter turn",
    "tool speed": "exceeds the tool speed limit",
}


def test_eq20_message_names_the_numbers():
    p = box(size=(0.2, 0.15, 0.1), pad_friction=0.9)
    with pytest.raises(InfeasibleSkill) as err:
        p.raise_if_infeasible()
    msg = str(err.value)
    assert "μ_pad = 0.900" in msg and "x_M = 0.150" in msg and "l = 0.075" in msg


@pytest.mark.parametrize("depth,mu_pad,ok", [(0.14, 0.94, True), (0.14, 0.92, False), (0.16, 1.07, True),
                                             (0.16, 1.06, False), (0.12, 0.81, True), (0.12, 0.79, False)])
def test_eq20_is_x_over_l_below_the_pads_friction_for_a_heavy_arm(depth, mu_pad, ok):
    """Without an arm inertia the impulse lies along r = ê × OM: |J_t|/J_n = x_M / l (l = 0.15 m here); the
    paper's eq. 20 (x_M < l) is the case μ_pad = 1."""
    p = box(size=(0.2, depth, 0.2), pad_friction=mu_pad)
    assert p.pad_friction_needed == pytest.approx(depth / 0.15)
    assert {c.name: c.ok for c in p.conditions}["eq. 20"] is ok


def test_pivot_impulse_is_the_momentum_the_pad_does_not_give():
    p = box()
    R_u, R_z = p.table_impulse
    v_G = p.omega_plus * np.cross(p.axis, np.array([0.0, 0.0, 0.1]) - p.pivot)  # CoM at (0, 0, 0.1)
    R = 0.5 * v_G - p.tool_impulse
    assert R_u == pytest.approx(R @ p.push_direction) and R_z == pytest.approx(R[2])
    assert R_z >= -0.5 * G * 1e-3  # the weight's impulse over the 1 ms contact holds the pivot on the table


def test_arm_inertia_sets_the_tool_velocity_of_the_sticking_impact():
    """v_tool = v_M+ + Λ⁻¹ J: after the plastic impact, tool and M share v_M+ (momentum of the arm)."""
    Lam = np.diag([3.0, 5.0, 4.0])
    p = box(arm_inertia=Lam)
    np.testing.assert_allclose(Lam @ (p.tool_velocity - p.impact_velocity), p.tool_impulse, atol=1e-12)
    assert p.speed_factor > 1.0
    with pytest.raises(InfeasibleSkill):
        box(arm_inertia=np.full((3, 3), np.nan))


def test_not_resting_on_a_face_is_refused():
    with pytest.raises(InfeasibleSkill) as err:
        box(rpy=(0.3, 0.0, 0.0))
    assert err.value.condition == "resting"


@pytest.mark.parametrize("bad", [dict(mass=float("nan")), dict(size=(0.2, -0.1, 0.2)), dict(mu=float("inf"))])
def test_bad_numbers_are_refused(bad):
    with pytest.raises(InfeasibleSkill):
        box(**bad)
