"""The impulse model of impact boxing (paper sec. VI, eqs. 13-22), re-derived; pure numpy.

A parcel rests with a face on the table. The tool hits the *near* face (the one facing the arm) at the
impact point M, pushing along the face's inward normal û (the push direction), so that the parcel starts
to rotate about its *far* bottom edge O (the pivot) and tips over onto its far face (a quarter turn).

Frame (re-derived, see ``docs/skills_contact.md``): û horizontal push direction, ẑ world up, rotation
axis ê = ẑ × û (a positive rotation about ê tips the top towards +û). Relative to O:

* M = -x_M û + l ẑ, x_M = the parcel's depth along û, l = impact height; tan ψ = l / x_M  (eq. 13's OM).
* G = -d1 cos α1 û + d1 sin α1 ẑ (the CoM; d1 = |OG| in the plane normal to ê, α1 its elevation).
* v_M+ = ω+ ê × OM = ω+ (l û + x_M ẑ)   (eq. 16, corrected: the paper writes ω+ OM, which is parallel
  to OM; the velocity of a point of a body rotating about O is perpendicular to OM).
* ½ I_O ω+² = (1 + margin) m g d1 (1 - sin α1)   (eqs. 17-18 with the stated energy margin),
  I_O = êᵀ I_G ê + m d1² (parallel axes).

The impact itself (re-derived, ``docs/skills_contact.md``): the pad is rigid and does not bounce (plastic,
no restitution between pad and parcel) and it moves with the post-impact velocity of M (sticking). The arm
has the translational operational-space inertia Λ at the tool point; the parcel, pinned at O, has the
mobility r rᵀ / I_O at M (r = ê × OM, so v_M = ω r). The impulse J that makes both velocities equal gives

* ω = rᵀ Λ v_tool / (I_O + rᵀ Λ r): to leave with ω+ the tool must arrive at v_tool = k v_M+,
  k = 1 + I_O / (rᵀ Λ r) (a few per cent faster than v_M+ for a parcel lighter than the arm);
* J = (k − 1) ω+ Λ r on the parcel, the table's reaction at O R = m v_G+ − J.

Without an arm (``check``, before inverse kinematics) Λ is isotropic and heavy: J = I_O ω+ r / |r|², k = 1.

Feasibility conditions (each a :class:`Condition`, named after the paper's equation). The pivot lifting
(eq. 14) and eq. 20 depend on the arm's inertia at the impact configuration: they are judged only with
``arm_inertia`` or ``sticking_conditions`` (the box skill judges them per candidate with the inertia at the
pad's edge, :mod:`impactctl.skills.box_impact`; the heavy isotropic arm's J ∥ r refused parcels that tilt):

* ``eq. 14 (unilateral)``: the tool pushes (J_n > 0), the CoM lies on the arm's side of the pivot and the
  table pushes up at the pivot: R_z >= -m g Δt_c, the weight's impulse over the contact Δt_c (1 ms) holding
  it down (the sticking pad drags the face up with M; for slender tall parcels that lifts the pivot).
* ``eq. 20`` (re-derived): the impulse lies in the pad's friction cone, |J_t| <= μ_pad J_n, so the pad
  sticks to the face as the model assumes. For a heavy isotropic arm J is along r, i.e.
  x_M / l <= μ_pad: the paper's ψ > π/4 (from its f_lz > f_lx) is the case μ_pad = 1; a box with
  x_M > l tilts whenever the pad's friction exceeds x_M / l.
* not a condition: the pivot's friction. The sticking impulse leaves the table a small normal impulse, so
  |R_h| / (R_z + m g Δt) (``friction_needed``, the weight's impulse over Δt included) often exceeds μ;
  the pivot then slips by a fraction of a millimetre during the impact, which in simulation changes
  neither ω+ nor the tilt (``tasks/box.yaml``: 1.16 for μ = 0.6, ω+ within 2 %); it is reported only.
* ``eq. 19 (torque)``: the mean impact force over the impact duration, J_n / Δt, gives a larger
  moment about O than gravity: l J_n/Δt > m g d1 cos α1.
* ``eq. 19 (thickness)``: l >= the minimum impact height (the tool pad must not hit the table).
* ``eq. 22``: d1 <= d2, d2 = distance from the next pivot O2 (far top edge) to the CoM.
* ``S2 roll-over``: after the quarter turn the parcel lands on its far face (S2 in Fig. 7); with the
  angular momentum about O2 conserved (Housner's plastic rocking impact) or the restitution, whichever
  keeps more speed, it must not have the energy to tip over O2 as well.
* ``tool speed``: |v_tool| <= the tool speed limit (when given).
* ``tilt``: a box only comes to rest after quarter turns; this model does one (tilt = π/2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from impactctl.errors import InfeasibleSkill
from impactctl.skills.geometry import axis_angle, face_along, transform, unit, up_axis
from impactctl.spatial import GRAVITY

#: Impact duration used for the mean force of eq. 19 [s] (rigid pad on cardboard: a few ms; longer is
#: more conservative).
IMPACT_DURATION_S = 0.01
#: Duration of the pad's contact in an impulse [s]: the weight's impulse over it holds the pivot down
#: (eq. 14 unilateral). One 1 kHz physics step: what the box monitor measures (``contact_duration_s``).
CONTACT_S = 0.001
#: Minimum impact height above the table [m]: half the height of the Panda's finger pads plus clearance.
MIN_IMPACT_HEIGHT_M = 0.02
#: Tolerance on the desired tilt [rad].
TILT_TOL = 1e-3


@dataclass(frozen=True)
class Condition:
    """One feasibility condition: its name (paper equation), whether it holds, and the numbers."""

    name: str
    ok: bool
    message: str


@dataclass(frozen=True, kw_only=True)
class BoxingPrediction:
    """Result of :func:`boxing_impulse` (world frame unless stated; SI units).

    Attributes:
        push_direction: û, the inward normal of the near face (horizontal unit vector).
        axis: ê = ẑ × û, the pivot edge direction (positive rotation tips the parcel away from the arm).
        pivot: A point of the pivot edge O (in line with the CoM) [m].
        impact_point: M [m].
        impact_height: l [m]; depth: x_M [m]; height: h [m]; psi: ψ [rad] (tan ψ = l / x_M).
        d1, alpha1: Pivot-CoM distance [m] and its elevation [rad]; d2: next pivot-CoM distance [m].
        inertia_pivot: I_O [kg m^2].
        energy_min: m g d1 (1 - sin α1) [J]; energy: (1 + margin) energy_min [J].
        omega_plus: ω+ [rad/s]; impact_velocity: v_M+ [m/s] (world).
        tool_velocity: v_tool = k v_M+, the tool's velocity just before the impact [m/s] (world);
            speed_factor: k = 1 + I_O / (rᵀ Λ r) (1 without an arm inertia).
        tool_impulse: J, the pad's impulse on the parcel [N s] (world); normal_impulse: J_n = J·û [N s].
        table_impulse: (R_u, R_z) [N s] at the pivot.
        friction_needed: |R_u| / R_z at the pivot; pad_friction_needed: |J_t| / J_n at the pad (<= μ_pad).
        mean_force: J_n / Δt [N].
        rollover_energy: kinetic energy left after landing on the far face / energy needed to tip over O2.
        tilt: Desired tilt [rad]; pose_after: the parcel's predicted resting pose (4x4).
        conditions: Every checked condition, in order.
    """

    push_direction: np.ndarray
    axis: np.ndarray
    pivot: np.ndarray
    impact_point: np.ndarray
    impact_height: float
    depth: float
    height: float
    psi: float
    d1: float
    alpha1: float
    d2: float
    inertia_pivot: float
    energy_min: float
    energy: float
    energy_margin: float
    omega_plus: float
    impact_velocity: np.ndarray
    tool_velocity: np.ndarray
    speed_factor: float
    tool_impulse: np.ndarray
    normal_impulse: float
    table_impulse: tuple[float, float]
    friction_needed: float
    pad_friction_needed: float
    mean_force: float
    rollover_energy: float
    tilt: float
    pose_after: np.ndarray
    conditions: tuple[Condition, ...] = field(default=())

    @property
    def feasible(self) -> bool:
        return all(c.ok for c in self.conditions)

    def violations(self) -> list[Condition]:
        return [c for c in self.conditions if not c.ok]

    def raise_if_infeasible(self) -> None:
        """Raise :class:`InfeasibleSkill` naming the first violated condition (all of them in the hint)."""
        bad = self.violations()
        if bad:
            rest = "; ".join(c.message for c in bad[1:])
            raise InfeasibleSkill(f"the parcel cannot be boxed: {bad[0].message}", condition=bad[0].name,
                                  hint=("also: " + rest) if rest else _HINTS.get(bad[0].name))


_HINTS = {
    "eq. 14 (unilateral)": "hit lower (impact_height_ratio) or push along the parcel's longer horizontal side",
    "eq. 20": "hit higher (impact_height_ratio), push along the parcel's shorter horizontal side or use a "
              "rougher parcel (friction)",
    "eq. 19 (thickness)": "the parcel is too flat to be hit on its side",
    "tool speed": "lower energy_margin or box a lighter/smaller parcel",
    "tilt": "box with tilt: 1.5708 (one quarter turn) and repeat the step for more",
}


def _planar(v: np.ndarray, e: np.ndarray) -> np.ndarray:
    return v - (v @ e) * e


def boxing_impulse(size: ArrayLike, T_world_box: ArrayLike, mass: float, inertia_com: ArrayLike, friction: float,
                   restitution: float, push_direction: ArrayLike, impact_height_ratio: float = 0.75,
                   energy_margin: float = 0.15, tilt: float = np.pi / 2,
                   com_offset: ArrayLike = (0.0, 0.0, 0.0), tool_speed_limit: float | None = None,
                   impact_duration: float = IMPACT_DURATION_S,
                   min_impact_height: float = MIN_IMPACT_HEIGHT_M, g: float = GRAVITY,
                   pad_friction: float = 1.0, arm_inertia: ArrayLike | None = None,
                   sticking_conditions: bool = False) -> BoxingPrediction:
    """Impact point, post-impact velocity and feasibility of tilting a resting box (eqs. 13-22).

    Args:
        size: Box edge lengths (x, y, z) in its frame [m].
        T_world_box: World pose of the box frame (its geometric centre), 4x4; one box axis must point up.
        mass: [kg]. inertia_com: principal moments (3,) or a 3x3 tensor about the CoM, box axes [kg m^2].
        friction: Table-parcel friction coefficient μ. restitution: coefficient of restitution.
        push_direction: Horizontal push direction (world, 2 or 3 values); snapped to the normal of the box
            face most aligned with it (the pivot must be a box edge).
        impact_height_ratio: l / (box height). energy_margin: relative energy over eq. 17's minimum.
        tilt: Desired rotation about the pivot edge [rad] (π/2 supported).
        com_offset: CoM relative to the box centre, box axes [m].
        tool_speed_limit: |v_M+| bound [m/s], or None.
        impact_duration: Δt of eq. 19's mean force [s]. min_impact_height: lower bound on l [m].
        pad_friction: μ_pad, the pad-parcel friction coefficient (eq. 20).
        arm_inertia: Λ, the arm's 3x3 translational operational-space inertia at the tool point [kg]
            (:func:`arm_inertia`), or None for a heavy isotropic arm (before inverse kinematics).
        sticking_conditions: Also judge the sticking approach along v_M+ (eq. 20, the pivot lifting) without
            an arm inertia; with one they are always judged. The skill chooses its direction of approach
            per impact configuration (:mod:`impactctl.skills.box_impact`), so these two conditions belong to
            that choice, not to the parcel.

    Returns:
        The prediction with every condition evaluated (call ``raise_if_infeasible``).

    Raises:
        InfeasibleSkill: Non-finite or non-physical inputs, or the box is not resting on a face.
    """
    s = np.asarray(size, float)
    T = np.asarray(T_world_box, float)
    off = np.asarray(com_offset, float)
    I_c = np.asarray(inertia_com, float)
    if I_c.shape == (3,):
        I_c = np.diag(I_c)
    scalars: dict[str, float] = {"mass": mass, "friction": friction, "restitution": restitution,
               "impact_height_ratio": impact_height_ratio, "energy_margin": energy_margin, "tilt": tilt,
               "impact_duration": impact_duration, "g": g}
    inputs: tuple[tuple[str, ArrayLike], ...] = (("size", s), ("pose", T), ("com_offset", off), ("inertia", I_c),
                                                 *scalars.items())
    for name, arr in inputs:
        if not np.all(np.isfinite(arr)):
            raise InfeasibleSkill(f"{name} = {np.asarray(arr).tolist()} is not finite", condition="input")
    if s.shape != (3,) or T.shape != (4, 4) or off.shape != (3,) or I_c.shape != (3, 3):
        raise InfeasibleSkill("size (3,), pose (4, 4), com_offset (3,), inertia (3,) or (3, 3) expected",
                              condition="input")
    if np.any(s <= 0) or mass <= 0 or friction < 0 or not 0 <= restitution <= 1 or impact_duration <= 0 \
            or not (math.isfinite(pad_friction) and pad_friction >= 0):
        raise InfeasibleSkill(f"non-physical parcel: size {s.tolist()}, mass {mass}, friction {friction}, "
                              f"restitution {restitution}", condition="input")
    if not 0 < impact_height_ratio < 1:
        raise InfeasibleSkill(f"impact_height_ratio = {impact_height_ratio} must be in (0, 1)", condition="input")
    R, c = T[:3, :3], T[:3, 3]
    up = up_axis(R, tol=1e-3)
    if up is None:
        raise InfeasibleSkill("the parcel is not resting on a face (no box axis points up within 1 mrad)",
                              condition="resting", hint="box a parcel that lies flat on the table")
    k_up, _ = up
    zw = np.array([0.0, 0.0, 1.0])
    d = np.asarray(push_direction, float).reshape(-1)
    d = np.array([d[0], d[1], 0.0]) if d.size == 2 else d.copy()
    d[2] = 0.0
    far = face_along(T, s, unit(d, "push_direction"))
    if far.axis == k_up:
        raise InfeasibleSkill("push_direction has no horizontal component", condition="input")
    u = far.normal.copy()
    u[2] = 0.0
    u = unit(u)
    e = np.cross(zw, u)
    x_M = float(s[far.axis])  # depth along the push
    h = float(s[k_up])  # height
    G = c + R @ off
    # Pivot O: on the far bottom edge, in line with the CoM along ê; M in the same vertical plane.
    O = c + 0.5 * x_M * u - 0.5 * h * zw  # noqa: E741 - the paper's pivot O
    O = O + ((G - O) @ e) * e  # noqa: E741
    O2 = O + h * zw  # next pivot: the far top edge
    l = impact_height_ratio * h  # noqa: E741 - the paper's impact height l
    M = O - x_M * u + l * zw
    rG, rG2, rM = _planar(G - O, e), _planar(G - O2, e), _planar(M - O, e)
    g_u, g_z = float(-(rG @ u)), float(rG @ zw)
    d1, d2 = float(np.linalg.norm(rG)), float(np.linalg.norm(rG2))
    alpha1 = float(np.arctan2(g_z, g_u))
    psi = float(np.arctan2(l, x_M))  # Eq. 13: OM = [l cot ψ, 0, l].
    I_G = float(e @ (R @ I_c @ R.T) @ e)
    I_O = I_G + mass * d1 * d1  # parallel axes
    E_min = mass * g * d1 * (1.0 - np.sin(alpha1))  # Eq. 17.
    E = (1.0 + energy_margin) * E_min
    w = float(np.sqrt(2.0 * E / I_O))  # Eq. 18 (with the margin).
    r = np.cross(e, rM)  # v_M = ω r
    v_M = w * r  # Eq. 16 (corrected): ω+ ê × OM.
    v_G = np.cross(w * e, rG)
    # The impulse (module doc): on the line r·J = I_O ω+, the one with the most friction to spare at both
    # the pad and the pivot; the tool's approach velocity then realises it (v_tool = v_M+ + Λ⁻¹ J).
    # The plastic sticking impact with the arm (module doc): tool velocity k v_M+, impulse on the parcel.
    if arm_inertia is None:
        k, J = 1.0, I_O * w * r / float(r @ r)
    else:
        Lam = np.asarray(arm_inertia, float)
        if Lam.shape != (3, 3) or not np.all(np.isfinite(Lam)) or not float(r @ Lam @ r) > 0:
            raise InfeasibleSkill("arm_inertia must be a finite positive 3x3 matrix", condition="input")
        k = 1.0 + I_O / float(r @ Lam @ r)
        J = (k - 1.0) * w * (Lam @ r)
    v_tool = k * v_M
    J_n = float(J @ u)
    pad_need = float(np.linalg.norm(J - J_n * u)) / J_n if J_n > 0 else np.inf
    Rimp = mass * v_G - J
    R_u, R_z = float(Rimp @ u), float(Rimp @ zw)
    R_h = float(np.linalg.norm(Rimp - R_z * zw))
    hold = R_z + mass * g * impact_duration  # the table's normal impulse, the weight's over Δt included
    need = R_h / hold if hold > 0 else np.inf
    F_mean = J_n / impact_duration
    # S2: landing on the far face, then possibly tipping over O2.
    ke_land = (E - E_min) + mass * g * (d1 - g_u)  # at S1 the KE is E - E_min; then falls to CoM height g_u
    I_O2 = I_G + mass * d2 * d2
    rho = max((I_G + mass * float(rG @ rG2)) / I_O2, 0.0)  # ω'/ω, angular momentum about O2 (Housner)
    ratio_w = max(rho, restitution)
    ke_after = ratio_w * ratio_w * ke_land * I_O2 / I_O  # KE = ½ I ω²
    e_tip2 = mass * g * (d2 - g_u)  # energy to lift the CoM over O2 from its rest height g_u
    roll = ke_after / e_tip2 if e_tip2 > 0 else np.inf
    R_after = axis_angle(e, tilt)
    pose_after = transform(R_after @ R, O + R_after @ (c - O))

    v_norm = float(np.linalg.norm(v_tool))
    lift_hold = mass * g * CONTACT_S
    sticking = None if arm_inertia is None and not sticking_conditions else True
    conds = [
        Condition("tilt", abs(tilt - np.pi / 2) <= TILT_TOL,
                  f"tilt = {tilt:.4f} rad, but one impulse tips the parcel by one quarter turn (π/2)"),
        Condition("eq. 14 (unilateral)", g_u > 0 and (sticking is None or (J_n > 0 and R_z >= -lift_hold)),
                  f"the CoM must lie on the arm's side of the pivot (horizontal distance {g_u:.4f} m)"
                  + ("" if sticking is None else
                     f", the pad must push (J_n = {J_n:.4g} N s) and the table must push up at the pivot "
                     f"(R_z = {R_z:.4g} N s < -m g Δt = {-lift_hold:.4g} N s: the pad's friction lifts the "
                     "parcel off its pivot)")),
        *([] if sticking is None else [Condition(
            "eq. 20", pad_need <= pad_friction,
            f"the pad slides on the face: the impulse needs |J_t|/J_n = {pad_need:.3f} > μ_pad = "
            f"{pad_friction:.3f} (ψ = {psi:.2f} rad: impact height l = {l:.3f} m, depth x_M = {x_M:.3f} m; "
            f"x_M/l must stay below μ_pad)")]),
        Condition("eq. 19 (thickness)", l >= min_impact_height,
                  f"the parcel is too thin: impact height l = {l:.4f} m < {min_impact_height} m"),
        Condition("eq. 19 (torque)", l * F_mean > mass * g * g_u,
                  f"impact moment l·F = {l * F_mean:.4g} N m ≤ gravity moment m g d1 cos α1 = "
                  f"{mass * g * g_u:.4g} N m"),
        Condition("eq. 22", d1 <= d2 * (1.0 + 1e-12),
                  f"d1 = {d1:.4f} m > d2 = {d2:.4f} m: the parcel would tip over the next edge"),
        Condition("S2 roll-over", roll < 1.0,
                  f"after landing on the far face the parcel keeps {ke_after:.4g} J ≥ {e_tip2:.4g} J needed to "
                  f"tip over the next edge (restitution {restitution}, margin {energy_margin})"),
    ]
    if tool_speed_limit is not None:
        conds.append(Condition("tool speed", v_norm <= tool_speed_limit,
                               f"|v_tool| = {v_norm:.3f} m/s exceeds the tool speed limit {tool_speed_limit} m/s"))
    return BoxingPrediction(push_direction=u, axis=e, pivot=O, impact_point=M, impact_height=l, depth=x_M, height=h,
                            psi=psi,
                            d1=d1, alpha1=alpha1, d2=d2, inertia_pivot=I_O, energy_min=E_min, energy=E,
                            energy_margin=float(energy_margin), omega_plus=w, impact_velocity=v_M,
                            tool_velocity=v_tool, speed_factor=k, tool_impulse=J, normal_impulse=J_n,
                            table_impulse=(R_u, R_z), friction_needed=need, pad_friction_needed=pad_need,
                            mean_force=F_mean,
                            rollover_energy=roll, tilt=float(tilt), pose_after=pose_after, conditions=tuple(conds))


def arm_inertia(jacobian: ArrayLike, mass_matrix: ArrayLike) -> np.ndarray:
    """Λ = (J_v M⁻¹ J_vᵀ)⁻¹, the arm's translational operational-space inertia at the tool point [kg]
    (what a force impulse at the tool point meets: Δv_tool = Λ⁻¹ J)."""
    Jv = np.asarray(jacobian, float)[:3]
    mobility = Jv @ np.linalg.solve(np.asarray(mass_matrix, float), Jv.T)
    return np.asarray(np.linalg.inv(mobility))
