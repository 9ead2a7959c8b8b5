"""The sticking approaches into a box impact: every pre-impact pad velocity that leaves the face with ω⁺.

With the arm's inertia at the contact point Λ_C and the parcel pinned at its pivot O (contact-point
mobility r rᵀ/I_O, r = ê × OC, rank 1), a plastic impact in which the pad sticks gives

    J = W⁻¹ c⁻,  W = Λ_C⁻¹ + r rᵀ / I_O        (eqs. 13 and 16 with the arm's momentum)

for the pad's pre-impact velocity c⁻ (the face at rest), and the parcel turns at ω = rᵀJ / I_O. The pad
leaves with the face's velocity ω r (sticking), whatever c⁻ was. So c⁻ need **not** be parallel to v_M⁺:
any impulse J with rᵀJ = I_O ω⁺ that lies in the pad's friction cone (|J_t| ≤ μ_pad J_n, eq. 20 re-derived)
and leaves the pivot on the table (R_z = m (ê × OG)_z ω⁺ − J_z ≥ −m g Δt_c, eq. 14) is a sticking impact,
reached from c⁻ = W J. The feasible set is a convex two-dimensional set of impulses (a plane section of the
friction cone), mapped linearly to pre-impact pad velocities.

:func:`sticking_approach` chooses, at one impact configuration q, the joint velocity q̇⁻ with the pad's
velocity J_C q̇⁻ = W J for such a J that needs the least fraction s of the joint velocity limits
(|q̇⁻_i| ≤ s q̇_max,i and the post-impact |q̇⁺_i| = |q̇⁻ − M⁻¹ J_Cᵀ J|_i ≤ s q̇_max,i; s ≤ 1), the tool point within its
speed limit. One linear program (HiGHS); the friction cone by the inscribed ``CONE_SIDES``-gon at
``FRICTION_USE`` of μ_pad (a saturated cone slides in simulation), the tool's speed limits by cuts along the
violating velocity (``SPEED_CUTS`` at most). Two more conditions keep the impulse the model's:

* **no impulse along the pivot edge** (J·ê = 0): the hinge model gives the parcel no mobility along ê; a
  sideways impulse is taken by the table's friction at a pivot carrying little load, and it slides
  (measured: ω⁺ 8-10 % low with the sideways impulse the unconstrained optimum uses);
* **the pad may turn, within bounds.** The pad is flush with the face at the impact instant (its pose is
  the IK target), so every point of it reaches the face at t = 0 whatever the tool's angular velocity w;
  after the impact a point h above the lowest edge and s along it has the normal velocity (pad − face)
  h (w⁺·ê − ω⁺) − s (w⁺·ẑ). The pad's top leaves the face when w⁺·ê < ω⁺ (bound: ``TOP_TURN_FRACTION``
  ω⁺), one end of the edge keeps pressing when the tool yaws after the impact (|w⁺·ẑ| ≤
  ``MAX_PAD_YAW_RAD_S``); before it, a yaw only spreads the approach speed along the edge (its ends at
  c⁻·û ± a w⁻·ẑ, a the half length; bound: a |w⁻·ẑ| ≤ ``YAW_SPREAD`` c⁻·û — the former 0.5 rad/s bound
  before the impact too was what held the heavy cases at 1.1-1.5 of the joint limits, without a reason in
  the physics); a spin about û only slides the pad in the face's plane. Each component of w stays within the
  tool's angular speed limit / √3 before and after the impact, or (``full_turn``, the skill's retry) |w|
  within the limit (cuts along the violating turn, like the tool speed). This freedom (4 of the 7 joint
  velocities instead of 1 with w = 0) is what makes most of the approaches the pure translation along v_M⁺
  cannot reach reachable.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.optimize import linprog

from impactctl.skills.box_impact import contact_jacobian

if TYPE_CHECKING:
    from impactctl.robot.model import Arm

__all__ = ["CONE_SIDES", "FRICTION_USE", "FULL_TURN_CUTS", "IMPULSE_MARGIN_NS", "MAX_PAD_YAW_RAD_S",
           "PIVOT_FRICTION_USE", "TOP_TURN_FRACTION", "YAW_SPREAD", "StickingApproach", "StickingProblem",
           "impulse_rows", "no_impulse", "no_impulse_reason", "sticking_approach"]

#: Sides of the polygon inscribed in the pad's friction cone.
CONE_SIDES = 12
#: The tool's yaw rate (about ẑ) after the impact stays within this [rad/s]: a yawing pad keeps one end
#: of its lowest edge pressing on the face after the impact.
MAX_PAD_YAW_RAD_S = 0.5
#: Before the impact the yaw only makes the ends of the pad's lowest edge approach the face faster and
#: slower than its middle (all of it reaches the face at t = 0, the pad flush there): |w·ẑ| a ≤
#: ``YAW_SPREAD`` (c⁻·û), a the edge's half length.
YAW_SPREAD = 0.05
#: After the impact the tool turns about ê at most this fraction of ω+ (the pad's top then leaves the face).
TOP_TURN_FRACTION = 0.5
#: Fraction of the pad's friction the impulse may use (the cone's interior: a saturated cone slides).
FRICTION_USE = 0.8
#: Fraction of the table's friction the pivot's impulse may use (measured: where the model's pivot impulse
#: needs more than μ the pivot slides in simulation and ω+ is 7-22 % low).
PIVOT_FRICTION_USE = 0.9
#: The run-up's start and the braking stop stay this far inside the joint position limits [rad].
LIMIT_MARGIN_RAD = 0.02
#: Cuts added for the tool's speed limits (linear and angular) before giving up.
SPEED_CUTS = 6
#: ... with the tool's turn bounded in norm (``full_turn``, the skill's retry): the norm ball is cut along
#: each violating turn in turn, and 6 cuts were measured to stop short of a feasible approach the LP
#: reaches after 10-25 (fidelity box_table seed 0 #1: refused after 6 cuts, 0.94 of the joint limits
#: after 30).
FULL_TURN_CUTS = 40


@dataclass(frozen=True)
class StickingProblem:
    """What the impact must do (world frame, SI): the contact point's lever r = ê × OC [m], I_O [kg m²],
    ω⁺ [rad/s], the push direction û (into the face), the pivot axis ê, μ_pad, the largest upward impulse
    on the parcel the pivot tolerates: J_z ≤ ``max_up_impulse`` = m v_G⁺_z + m g Δt_c (eq. 14), the
    parcel's post-impact momentum m v_G⁺ [N s] and the table's friction μ at the pivot: the pivot's impulse
    R = m v_G⁺ − J keeps |R_u| ≤ μ (R_z + m g Δt_c) (eq. 14's |f_t| ≤ μ₀ f_n)."""

    lever: np.ndarray
    inertia_pivot: float
    omega_plus: float
    push: np.ndarray
    axis: np.ndarray
    pad_friction: float
    max_up_impulse: float
    parcel_momentum: np.ndarray
    table_friction: float


@dataclass(frozen=True)
class StickingApproach:
    """The chosen approach: joint velocity q̇⁻ [rad/s], the pad's pre-impact velocity c⁻ [m/s], the impulse
    on the parcel J [N s] (world) and the fraction of the joint velocity limits used."""

    qd: np.ndarray
    pad_velocity: np.ndarray
    impulse: np.ndarray
    use: float


def sticking_approach(arm: Arm, q: np.ndarray, offset: np.ndarray, prob: StickingProblem,
                      a_brake: np.ndarray, full_turn: bool = False,
                      half_edge: float = 0.015) -> StickingApproach | str:
    """The least joint-speed sticking approach at the impact configuration ``q`` with the contact point at
    ``offset`` from the tool point (module doc), or why there is none. Every joint accelerating from rest
    at ``a_brake`` [rad/s²] into q̇⁻ (the straight run-up) and braking at it from q̇⁺ stays within the
    position limits: q̇ q̇| / (2a) to the limit, a box bound on each joint velocity. The tool's turn: each
    component within its angular speed limit / √3, or with ``full_turn`` its norm within the limit (cuts;
    the skill's retry: measured ω⁺ up to +7.4 % instead of +3.2 % in the same case, see module doc).
    ``half_edge``: the half length of the pad's lowest edge [m] (the yaw before the impact, module doc)."""
    n = arm.nq
    Jc = contact_jacobian(arm, q, offset)
    Jfull = arm.jacobian(q)
    Minv_JcT = np.linalg.solve(arm.mass_matrix(q), Jc.T)
    W = Jc @ Minv_JcT + np.outer(prob.lever, prob.lever) / prob.inertia_pivot
    vmax = np.asarray(arm.limits.v_max, float)
    u, e = np.asarray(prob.push, float), np.asarray(prob.axis, float)
    z = np.cross(u, e)  # up, in the face's plane
    # x = [q̇ (n), J (3), s]
    nx = n + 4
    A_eq = np.zeros((5, nx))
    A_eq[:3, :n], A_eq[:3, n:n + 3] = Jc, -W
    A_eq[3, n:n + 3] = prob.lever
    A_eq[4, n:n + 3] = e  # no impulse along the pivot edge: the hinge takes none
    b_eq = np.array([0.0, 0.0, 0.0, prob.inertia_pivot * prob.omega_plus, 0.0])
    G, h = impulse_rows(prob)
    blocks = [_embed(G, n, nx), _speed_rows(n, nx, vmax, Minv_JcT),
              _turn_rows(n, nx, u, e, z, Jc, Jfull[3:], Minv_JcT, half_edge, prob.omega_plus)]
    w_max = float(arm.ee_w_max)
    turn_bound = w_max if full_turn else w_max / np.sqrt(3.0)
    rhs_turn = [*[turn_bound] * 6, MAX_PAD_YAW_RAD_S, 0.0, *[turn_bound] * 6, MAX_PAD_YAW_RAD_S, 0.0,
                TOP_TURN_FRACTION * prob.omega_plus]
    room_rows, room_rhs = _room_rows(n, nx, q, arm, a_brake, Minv_JcT)
    rows: list[np.ndarray] = [np.vstack([*blocks, room_rows])]
    rhs: list[float] = [*h.tolist(), *[0.0] * (4 * n), *rhs_turn, *room_rhs.tolist()]
    Jw = Jfull[3:]

    def add(row: np.ndarray, b: float) -> None:
        rows.append(row[None, :])
        rhs.append(b)

    cost = np.zeros(nx)
    cost[-1] = 1.0
    bounds = [(None, None)] * (n + 3) + [(0.0, None)]
    for _ in range(FULL_TURN_CUTS if full_turn else SPEED_CUTS):
        res = linprog(cost, A_ub=np.vstack(rows), b_ub=np.array(rhs), A_eq=A_eq, b_eq=b_eq, bounds=bounds,
                      method="highs")
        if res.status != 0:
            return no_impulse_reason(prob)
        qd, J, s = res.x[:n], res.x[n:n + 3], float(res.x[-1])
        if s > 1.0:
            return (f"the least joint speed of a sticking approach is {s:.2f} of the joint velocity limits "
                    f"(the pad at {np.linalg.norm(Jc @ qd):.3f} m/s before the impact, with the face's "
                    f"{prob.omega_plus * np.linalg.norm(prob.lever):.3f} m/s after it)")
        v = Jfull[:3] @ qd
        speed = float(np.linalg.norm(v))
        turns = [(Jw @ qd, np.zeros(3)), (Jw @ (qd - Minv_JcT @ J), Jw @ Minv_JcT)]
        over = [(w, dw) for w, dw in turns if np.linalg.norm(w) > w_max * (1 + 1e-6)]
        if speed <= arm.ee_v_max * (1 + 1e-6) and not over:
            return StickingApproach(qd, Jc @ qd, J, s)
        if speed > arm.ee_v_max * (1 + 1e-6):
            row = np.zeros(nx)
            row[:n] = (v / speed) @ Jfull[:3]
            add(row, arm.ee_v_max)
        for w, dw in over:  # a cut along the turn that is too fast (before or after the impact)
            row = np.zeros(nx)
            w_hat = w / np.linalg.norm(w)
            row[:n], row[n:n + 3] = w_hat @ Jw, -w_hat @ dw
            add(row, w_max)
    return f"no sticking approach within the tool speed limits {arm.ee_v_max} m/s and {w_max} rad/s"


def no_impulse_reason(prob: StickingProblem) -> str:
    """Why :func:`sticking_approach` finds no approach when its linear program is infeasible."""
    return (f"no sticking impulse inside {FRICTION_USE:g} of the pad's friction cone (μ_pad = "
            f"{prob.pad_friction:.2f}) keeps the pivot down and from sliding (table μ = "
            f"{prob.table_friction:.2f}) with the arm within its joint limits")


def impulse_rows(prob: StickingProblem) -> tuple[np.ndarray, np.ndarray]:
    """The conditions on the impulse J alone, G J <= h (G (k, 3), h (k,)): the pad's friction polygon
    (``CONE_SIDES`` rows, at ``FRICTION_USE`` of μ_pad), the pivot held down (J_z <= ``max_up_impulse``,
    eq. 14) and not sliding (±R_u <= μ' R_z' with R_u = m v_G+·û − J·û, R_z' = max_up_impulse − J_z)."""
    u, e = np.asarray(prob.push, float), np.asarray(prob.axis, float)
    z = np.cross(u, e)
    mu_in = FRICTION_USE * prob.pad_friction * np.cos(np.pi / CONE_SIDES)
    cone = [np.cos(phi) * z + np.sin(phi) * e - mu_in * u for phi in np.arange(CONE_SIDES) * 2 * np.pi / CONE_SIDES]
    mu_t = PIVOT_FRICTION_USE * prob.table_friction
    pu = float(np.asarray(prob.parcel_momentum, float) @ u)
    slide = [-sgn * u - mu_t * np.array([0.0, 0.0, -1.0]) for sgn in (1.0, -1.0)]
    G = np.array([*cone, [0.0, 0.0, 1.0], *slide])
    h = np.array([*[0.0] * CONE_SIDES, prob.max_up_impulse, *(mu_t * prob.max_up_impulse - sgn * pu
                                                              for sgn in (1.0, -1.0))])
    return G, h


def _embed(G: np.ndarray, n: int, nx: int) -> np.ndarray:
    """Rows on J (columns n..n+2 of x = [q̇, J, s])."""
    rows = np.zeros((len(G), nx))
    rows[:, n:n + 3] = G
    return rows


def _speed_rows(n: int, nx: int, vmax: np.ndarray, Minv_JcT: np.ndarray) -> np.ndarray:
    """|q̇⁻_i| <= s q̇_max,i and |q̇⁺_i| = |q̇⁻ − M⁻¹ J_Cᵀ J|_i <= s q̇_max,i: per joint, per sign, before then
    after (rhs 0)."""
    rows = np.zeros((n, 2, 2, nx))
    for k, sgn in enumerate((1.0, -1.0)):
        rows[np.arange(n), k, :, np.arange(n)] = sgn
        rows[:, k, 1, n:n + 3] = -sgn * Minv_JcT
    rows[:, :, :, -1] = -vmax[:, None, None]
    return rows.reshape(-1, nx)


def _turn_rows(n: int, nx: int, u: np.ndarray, e: np.ndarray, z: np.ndarray, Jc: np.ndarray, Jw: np.ndarray,
               Minv_JcT: np.ndarray, half_edge: float, omega_plus: float) -> np.ndarray:
    """The tool's turn before (q̇) and after (q̇ − A J) the impact about û, ê, ẑ, the yaw after and before,
    per sign; then the pad's top leaving the face (module doc)."""
    rows = []
    for sgn in (1.0, -1.0):
        for axis in (u, e, z):
            for post in (False, True):
                row = np.zeros(nx)
                row[:n] = sgn * axis @ Jw
                if post:
                    row[n:n + 3] = -sgn * axis @ Jw @ Minv_JcT
                rows.append(row)
        row = np.zeros(nx)  # yaw after: one end of the pad's edge would keep pressing
        row[:n], row[n:n + 3] = sgn * z @ Jw, -sgn * z @ Jw @ Minv_JcT
        rows.append(row)
        row = np.zeros(nx)  # yaw before: the edge's ends approach within YAW_SPREAD of its middle's speed
        row[:n] = sgn * half_edge * (z @ Jw) - YAW_SPREAD * (u @ Jc)
        rows.append(row)
    row = np.zeros(nx)  # the pad's top leaves the turning face: ω_tool+·ê <= TOP_TURN_FRACTION ω+
    row[:n], row[n:n + 3] = e @ Jw, -e @ Jw @ Minv_JcT
    rows.append(row)
    return np.array(rows)


def _room_rows(n: int, nx: int, q: np.ndarray, arm: Arm, a_brake: np.ndarray, Minv_JcT: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
    """Run-up: q − q̇⁻|q̇⁻|/(2a) in the limits; braking: q + q̇⁺|q̇⁺|/(2a) in the limits (a box bound on each
    joint velocity before and after, ``LIMIT_MARGIN_RAD`` inside): per joint, before (±) then after (±)."""
    a = np.asarray(a_brake, float)
    room_lo = np.sqrt(2.0 * a * np.maximum(q - arm.limits.q_min - LIMIT_MARGIN_RAD, 0.0))
    room_hi = np.sqrt(2.0 * a * np.maximum(arm.limits.q_max - q - LIMIT_MARGIN_RAD, 0.0))
    rows = np.zeros((n, 4, nx))
    rows[np.arange(n), :, np.arange(n)] = [1.0, -1.0, 1.0, -1.0]
    rows[:, 2, n:n + 3] = -1.0 * Minv_JcT
    rows[:, 3, n:n + 3] = 1.0 * Minv_JcT
    return rows.reshape(-1, nx), np.stack([room_lo, room_hi, room_hi, room_lo], axis=1).reshape(-1)


#: An impulse condition relaxed by this [N s] (times its row's norm) in :func:`no_impulse`: far above the linear
#: program's feasibility tolerance (1e-7), far below the impulses of a box impact (0.05-2 N s).
IMPULSE_MARGIN_NS = 1e-4


def no_impulse(prob: StickingProblem) -> bool:
    """Whether no impulse meets the conditions on J alone (:func:`impulse_rows`, rᵀJ = I_O ω⁺, J·ê = 0)
    even with each inequality relaxed by ``IMPULSE_MARGIN_NS``: then the linear program of
    :func:`sticking_approach` is infeasible at every configuration (those are its rows) and need not be
    solved. J on the line J(t) = J₀ + t d of the plane J·ê = 0 where rᵀJ = I_O ω⁺; each row bounds t."""
    e = np.asarray(prob.axis, float)
    r = np.asarray(prob.lever, float) - (np.asarray(prob.lever, float) @ e) * e
    if not float(r @ r) > 0:
        return False
    J0 = prob.inertia_pivot * prob.omega_plus * r / float(r @ r)
    d = np.cross(e, r) / np.linalg.norm(r)
    G, h = impulse_rows(prob)
    slope = G @ d
    room = h - G @ J0 + IMPULSE_MARGIN_NS * np.linalg.norm(G, axis=1)  # slope t <= room
    flat = np.abs(slope) <= 1e-12
    if np.any(room[flat] < 0.0):
        return True
    up, down = slope > 1e-12, slope < -1e-12
    hi = float(np.min(room[up] / slope[up])) if np.any(up) else np.inf
    lo = float(np.max(room[down] / slope[down])) if np.any(down) else -np.inf
    return lo > hi
