"""The release-state optimisation of the toss skill (paper eq. 12), in CasADi + IPOPT.

Decision variables: the stacked (q, q̇) of the throwing arm(s), x = [q_1, q̇_1, (q_2, q̇_2)].

    min  w1 ||e_p||^2 + w2 ||e_o||^2 + w3 ||v_desired - v_impact||^2                      (eq. 12)
    s.t. q_min + m <= q <= q_max - m,  |q̇| <= 0.9 q̇_max (room to decelerate),
         every arm: q ± q̇|q̇| / (2 a_r) within [q_min + m, q_max - m], a_r = 0.5 q̈_max (every joint can
              brake to rest after the release, and accelerate into it, inside its position limits, on the
              1 kHz tracker's braking curve, so the tracker never clamps the release),
         [v_ee; w_ee] = J(q) q̇,  ||v_ee|| <= v_max,  ||w_ee|| <= w_max    (every arm),
         D = v_z^2 + 2 g (z_0 - z_d) >= D_min,  t_l >= t_min                (a real, future landing),
         dual arm: fk_2(q_2) = T_obj obj_T_tool2 and J_2 q̇_2 = the tool twist of the rigid grasp.

The object's CoM is held at ``tool_T_object`` of the first arm: p_o = p_1 + R_1 r, R_o = R_1 R_1o,
v_o = v_1 + w_1 x (R_1 r), w_o = w_1. The landing time is the closed form of eq. 9 (the larger root),
t_l = (v_z + sqrt(D)) / g, smooth on D > 0; the landing z equals z_d by construction, so e_p is the
horizontal miss and v_impact = [v_x, v_y, -sqrt(D)].

Orientation (only built when asked): eq. 10 is integrated symbolically with N fixed RK4 steps of t_l/N
from the body-frame rotation Q = identity, R_tl = R_o R(Q(t_l)). Instead of Im[Q_d ⊙ Q_tl^-1] itself
(eq. 11), whose quaternion would need a branchy matrix-to-quaternion conversion, the objective uses its
squared norm in closed form, ||e_o||^2 = sin^2(θ/2) = (3 - tr(R_d^T R_tl)) / 4 — the same value.

*Default throw* (no desired landing velocity; parameter flag = 1): the w3 term is replaced by
w_s · S, S = σ_t² ||∂p_l/∂t_r||² + σ_v² ||∂p_l/∂v_0||_F², the expected squared landing miss (eq. 9
linearised) for a release σ_t late (the CoM moves on with v_0) and a release velocity off by σ_v per
axis: with τ = 1 + v_z / sqrt(D), ∂p_l/∂t_r = v_xy τ and ∂p_l/∂v_0 = [t_l I_2 | v_xy τ / g]; and the
landing must be a throw: sqrt(D) >= tan(θ_min) ||v_xy|| (descent angle), D >= v_z,min², and the release
at least d_min (horizontally) from the target. See docs/skills.md for the numbers.

The constraint ``e_p`` has bounds chosen per solve: (-inf, inf) for the weighted problem of eq. 12, 0 for
the *polish* solve that makes the landing position exact and minimises the remaining terms.
All target/task values are CasADi parameters, so each NLP is built once per arm set and reused.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np
import numpy.typing as npt

from impactctl.planning.nlp_library import ipopt_solver
from impactctl.skills.ballistics import G
from impactctl.skills.mirror import PANDA_MIRROR

if TYPE_CHECKING:
    from impactctl.robot.model import Arm

D_MIN = 1e-3  # [m^2/s^2] smallest discriminant of eq. 9 (keeps sqrt(D) smooth; |v_z| at landing >= 3 cm/s)
T_MIN = 0.05  # [s] shortest flight
Q_MARGIN = 0.02  # [rad] margin inside the joint position limits
QD_FRACTION = 0.9  # |q̇| <= 0.9 q̇_max: the release state leaves room to decelerate
#: Two arms: |q̇| <= 0.5 q̇_max at the release, so that the carry's run-up into it (in the object's task
#: space, uniformly accelerated) stays within the joint acceleration limits.
DUAL_QD_FRACTION = 0.5
N_RK4 = 10  # RK4 steps of eq. 10 inside the NLP
MAX_ITER = 100  # IPOPT iterations per solve (converging starts need 10-60; the others are abandoned)
#: IPOPT iterations of the *quick* variant, which solves the starts of further (alternative) candidates once
#: the first ones are found: starts inside the bounds converge in about 5, most others land within 30.
QUICK_MAX_ITER = 30

#: IPOPT's overall tolerance (its scaled optimality error). The landing itself is a constraint held to
#: ``ipopt.constr_viol_tol`` = 1e-9 (the polish solve) and re-checked numerically to ``GOOD_TOL_M``; with w1 =
#: 1000, a stationarity error of 1e-6 is a landing-term gradient of a µm, so a tighter tolerance only adds
#: the last, slow interior-point iterations (54 -> 34 median per release solve, benchmarks/skills.py).
IPOPT_TOL = 1e-6

#: Braking room of a release state: it can stop at this fraction of the acceleration limits (stricter than
#: the one acceleration budget, impactctl.budget, at which the braking leg stops and the tracker's braking
#: margin lets it).
ROOM_FRACTION = 0.5
SIGMA_T = 0.005  # [s] release-time error of the default throw's sensitivity S
SIGMA_V = 0.05  # [m/s] per-axis release-velocity error of S

# Parameter layout: target (3), v_desired (3), weights (3), R_1o (9, column-major), r_1o (3),
# inertia (3), R_d (9, column-major), then for two arms R_o2 (9), r_o2 (3) (obj_T_tool2), ...; last
# the default throw's (flag, tan^2 theta_min, v_z,min^2, d_min^2, w_s).
_NP_SINGLE = 33
_NP_DUAL = _NP_SINGLE + 33  # + object_T_tool2 (12), current orientation (9), height (1), mirror (8), position (3)
_NP_THROW = 5
THROW_SIZE = _NP_THROW  # the default throw's parameters, last in the vector


def pack_size(n_arms: int) -> int:
    """Length of the parameter vector of the NLP of ``n_arms`` arms (:func:`pack_parameters`)."""
    return (_NP_DUAL if n_arms == 2 else _NP_SINGLE) + _NP_THROW


#: Where the two-arm parameters sit (after the one-arm ones; ``pack_parameters`` writes them in this order):
#: the second tool in the object frame (rotation column-major, position), the object's orientation now
#: (column-major), its height now, the mirror mode's flag and last-joint offset, the object's position now.
GRASP2_R, GRASP2_P = slice(33, 42), slice(42, 45)
CURRENT_R, CURRENT_Z = slice(45, 54), 54
MIRROR_FLAG, OFFSET = 55, slice(56, 63)
CURRENT_P = slice(63, 66)


@dataclass(frozen=True)
class ArmKinematics:
    """What the NLP needs of one arm: CasADi FK/Jacobian functions and its limits."""

    fk_fun: ca.Function  # q -> (p (3,1), R (3,3)) world frame
    jac_fun: ca.Function  # q -> J (6, n) world-aligned [v; w]
    q_min: np.ndarray
    q_max: np.ndarray
    v_max: np.ndarray
    ee_v_max: float
    ee_w_max: float
    a_max: np.ndarray

    @property
    def nq(self) -> int:
        return int(self.q_min.size)


@dataclass(frozen=True)
class ReducedVariables:
    """The variables of a mirrored two-arm NLP: the first arm's (q_1, q̇_1) only; the second arm is its mirror
    image, q_2 = signs q_1 + offset, q̇_2 = signs q̇_1, the offset being parameters ``OFFSET`` (mirror mode).

    Attributes:
        signs: The joint-space reflection (:data:`~impactctl.skills.mirror.PANDA_MIRROR`).
        lbx, ubx: Bounds of the reduced variables.
    """

    signs: np.ndarray
    lbx: np.ndarray
    ubx: np.ndarray

    def reduce(self, x: np.ndarray) -> np.ndarray:
        """The first arm's part of a stacked x = [q_1, q̇_1, q_2, q̇_2]."""
        return np.asarray(x, dtype=float)[:2 * self.signs.size]

    def expand(self, xr: np.ndarray, params: np.ndarray) -> np.ndarray:
        """The stacked x of both arms from the first arm's part (the second mirrored)."""
        n = self.signs.size
        q, qd = xr[:n], xr[n:2 * n]
        return np.concatenate([q, qd, self.signs * q + params[OFFSET], self.signs * qd])


@dataclass(frozen=True)
class TossNLP:
    """A built release-state NLP: the IPOPT solver, variable bounds and constraint layout.

    Attributes:
        solver: ``casadi.nlpsol`` (IPOPT).
        lbx, ubx: Variable bounds.
        lbg, ubg: Constraint bounds of the weighted problem (the first two rows are e_p).
        n_arms: 1 or 2.
        nq: Joints per arm.
        with_orientation: Whether the objective includes the eq. 10/11 orientation term.
        evaluate: ``casadi.Function`` (x, p) -> (t_l, p_land (3), v_land (3), f) for diagnostics.
        reduced: The solver's own variables when they are fewer than x (the mirrored two-arm NLP of
            :mod:`~impactctl.skills.toss_mirror_nlp`), else None.
        polisher: The same problem's IPOPT warm-started from a weighted solve's primal and dual point (the
            polish solve), or None (the polish starts from the primal point alone).
        landing_rows: The first rows of the constraints are the landing miss e_p (2 rows; the mirrored NLP:
            its component in the plane, 1 row), which the polish holds at 0.
        restorer: The polisher with IPOPT expecting an infeasible problem (its restoration phase from the
            first iteration on), or None: the retry of a polish that ended off the landing (``solve``'s
            ``restore``). When no point holds every row with the landing exact (a default throw whose
            weighted optimum holds the release at its smallest distance from the target and lands short),
            it ends at a landing-exact point violating the other rows as little as its restoration finds.
        throw_rows: The rows of the default throw's criterion (descent angle, descent speed, release distance):
            the only rows a restored point may violate (:func:`violated_rows`).
    """

    solver: ca.Function
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    n_arms: int
    nq: int
    with_orientation: bool
    evaluate: ca.Function
    reduced: ReducedVariables | None = None
    polisher: ca.Function | None = None
    landing_rows: int = 2
    restorer: ca.Function | None = None
    throw_rows: frozenset[int] = frozenset()

    @property
    def nx(self) -> int:
        return 2 * self.nq * self.n_arms


def _rotation_of_quat(q: ca.SX) -> ca.SX:
    w, x, y, z = q[0], q[1], q[2], q[3]
    return ca.vertcat(
        ca.horzcat(1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        ca.horzcat(2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        ca.horzcat(2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
    )


def _free_body_rhs(s: ca.SX, inertia: ca.SX) -> ca.SX:
    """Eq. 10 with τ = 0: Q̇ = 1/2 Q ⊙ [0; ω_b], ω̇_b = -I^-1 (ω_b x I ω_b)."""
    q, w = s[:4], s[4:]
    qv = q[1:]
    qdot = 0.5 * ca.vertcat(-ca.dot(qv, w), q[0] * w + ca.cross(qv, w))
    wdot = -ca.cross(w, inertia * w) / inertia
    return ca.vertcat(qdot, wdot)


#: Weight of the joint-speed penalty of two-arm release states [per (rad/s)^2].
DUAL_QD_WEIGHT = 0.05
#: Weight of the distance of a two-arm release from the parcel's current position [per m^2].
DUAL_MOVE_WEIGHT = 10.0
#: Largest angular speed of an object released by two arms [rad/s].
DUAL_W_MAX = 0.5
#: Largest rotation of an object held by two arms between its current and its release orientation [rad].
DUAL_TURN_MAX = 0.35


def landing_rotation_expr(R_o: ca.SX, omega_world: ca.SX, inertia: ca.SX, t_l: ca.SX,
                          n_steps: int = N_RK4) -> ca.SX:
    """Symbolic R(t_l) of the torque-free body released with R_o, ω (world) — eq. 10, RK4."""
    s = ca.vertcat(1.0, 0.0, 0.0, 0.0, ca.mtimes(R_o.T, omega_world))
    h = t_l / n_steps
    for _ in range(n_steps):
        k1 = _free_body_rhs(s, inertia)
        k2 = _free_body_rhs(s + 0.5 * h * k1, inertia)
        k3 = _free_body_rhs(s + 0.5 * h * k2, inertia)
        k4 = _free_body_rhs(s + h * k3, inertia)
        s = s + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        s = ca.vertcat(s[:4] / ca.norm_2(s[:4]), s[4:])
    return ca.mtimes(R_o, _rotation_of_quat(s[:4]))


@dataclass(frozen=True)
class ReleaseTerms:
    """The expressions every release NLP shares (module doc): the held object's release state, eq. 9's landing
    and eq. 12's objective with the rows of the landing and the default throw."""

    p_o: ca.SX
    R_o: ca.SX
    v_o: ca.SX
    w_o: ca.SX
    t_l: ca.SX
    e_p: ca.SX
    v_imp: ca.SX
    f: ca.SX
    rows: list[ca.SX]
    lbg: list[float]
    ubg: list[float]


def release_terms(P: ca.SX, n_base: int, tool: tuple[ca.SX, ca.SX, ca.SX, ca.SX], with_orientation: bool,
                  n_rk4: int, g: float) -> ReleaseTerms:
    """The object held at ``tool_T_object`` of the first arm's ``tool`` (p, R, v, w), its landing (eq. 9, the
    larger root) and eq. 12's objective; ``P``: the parameters (layout in the module source), ``n_base``:
    where the default throw's start."""
    throw, tan2, vz2, d2, w_s = (P[n_base + k] for k in range(_NP_THROW))
    target, v_des, w = P[0:3], P[3:6], P[6:9]
    R_1o, r_1o = ca.reshape(P[9:18], 3, 3), P[18:21]
    inertia, R_d = P[21:24], ca.reshape(P[24:33], 3, 3)
    p1, R1, v1, w1 = tool
    lever = ca.mtimes(R1, r_1o)
    p_o = p1 + lever
    R_o = ca.mtimes(R1, R_1o)
    v_o = v1 + ca.cross(w1, lever)
    w_o = w1

    # Eq. 9, closed form of the descending crossing of z_d.
    D = v_o[2] ** 2 + 2.0 * g * (p_o[2] - target[2])
    sqrtD = ca.sqrt(ca.fmax(D, 1e-12))
    t_l = (v_o[2] + sqrtD) / g
    e_p = p_o[:2] + v_o[:2] * t_l - target[:2]
    v_imp = ca.vertcat(v_o[0], v_o[1], -sqrtD)
    dv = v_des - v_imp
    tau = 1.0 + v_o[2] / sqrtD
    sens = SIGMA_T**2 * ca.sumsqr(v_o[:2] * tau) + SIGMA_V**2 * (2.0 * t_l**2 + ca.sumsqr(v_o[:2] * tau / g))
    f = w[0] * ca.sumsqr(e_p) + (1.0 - throw) * w[2] * ca.sumsqr(dv) + throw * w_s * sens
    if with_orientation:  # eqs. 10-11
        R_tl = landing_rotation_expr(R_o, w_o, inertia, t_l, n_rk4)
        f = f + w[1] * (3.0 - ca.sum1(ca.sum2(R_d * R_tl))) / 4.0

    rows = [e_p, D, t_l]
    lbg = [-np.inf, -np.inf, D_MIN, T_MIN]
    ubg = [np.inf, np.inf, np.inf, np.inf]
    # the default throw (flag = 1): descent angle, descent speed, release distance from the target
    rows += [throw * (D - tan2 * ca.sumsqr(v_o[:2])), throw * (D - vz2),
             throw * (ca.sumsqr(p_o[:2] - target[:2]) - d2)]
    lbg += [0.0, 0.0, 0.0]
    ubg += [np.inf, np.inf, np.inf]
    return ReleaseTerms(p_o, R_o, v_o, w_o, t_l, e_p, v_imp, f, rows, lbg, ubg)


def braking_rows(a: ArmKinematics, q: ca.SX, qd: ca.SX) -> tuple[list[ca.SX], list[float], list[float]]:
    """Braking (and run-up) room of one arm inside its position limits: q ± q̇|q̇| / (2 a_r) (module doc)."""
    room = qd * ca.fabs(qd) / (2.0 * ROOM_FRACTION * a.a_max)
    return [q + room, q - room], list(a.q_min + Q_MARGIN) * 2, list(a.q_max - Q_MARGIN) * 2


def two_arm_rows(P: ca.SX, t: ReleaseTerms, arms: Sequence[ArmKinematics], qds: Sequence[ca.SX]
                 ) -> tuple[list[ca.SX], list[ca.SX], list[float], list[float]]:
    """What a release by two arms adds (module doc): the parcel's spin, its turn from the current orientation
    and its run-up height (rows), the joint-speed and run-up-length penalties (the objective terms, in the
    order they are added)."""
    # Two pads squeezing a parcel release it cleanly only if it barely spins, and the two-arm
    # run-up (a carry in the object's task space) stays short: bound the release spin.
    # ... and turn the parcel little from its current orientation R_cur: trace(R_cur^T R_o) =
    # 1 + 2 cos(angle) >= 1 + 2 cos(DUAL_TURN_MAX).
    R_cur = ca.reshape(P[CURRENT_R], 3, 3)
    rows = [ca.sumsqr(t.w_o), ca.trace(ca.mtimes(R_cur.T, t.R_o))]
    lbg = [-np.inf, 1.0 + 2.0 * np.cos(DUAL_TURN_MAX)]
    ubg = [DUAL_W_MAX**2, np.inf]
    # The two-arm run-up accelerates the arms' joints uniformly from rest into the release velocity in
    # tau = max_j |q̇_j| / (ROOM_FRACTION q̈_max,j) (impactctl.planning.run_up; here a smooth upper bound,
    # the 8-norm); the parcel rises by about v_z tau / 2 on the way, from no lower than now (z_cur,
    # lifted clear of its support), and the release rises (v_z >= 0).
    z_cur = P[CURRENT_Z]
    rates = ca.vertcat(*[qd / (ROOM_FRACTION * a.a_max) for a, qd in zip(arms, qds, strict=True)])
    tau = (ca.sum1(rates**8) + 1e-12) ** 0.125
    rows += [t.p_o[2] - z_cur - 0.5 * t.v_o[2] * tau, t.v_o[2]]
    lbg += [0.0, 0.0]
    ubg += [np.inf, np.inf]
    # prefer well-conditioned releases: a small penalty on joint speed (the carry into the release
    # must reach it within the joint acceleration limits)
    terms = [DUAL_QD_WEIGHT * (ca.sumsqr(qds[0]) + ca.sumsqr(qds[1]))]
    # ... and near the parcel's current position P[CURRENT_P]: a short run-up, whose follower stays in the
    # well-conditioned part of its workspace (releases pulled far forward stretch both arms).
    terms.append(DUAL_MOVE_WEIGHT * ca.sumsqr(t.p_o - P[CURRENT_P]))
    return terms, rows, lbg, ubg


def ipopt_options(max_iter: int) -> dict[str, str | int | float | bool]:
    """IPOPT's options of the release solves (module doc, ``IPOPT_TOL``)."""
    return {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False,
            "ipopt.max_iter": max_iter, "ipopt.tol": IPOPT_TOL, "ipopt.acceptable_tol": 1e-7,
            "ipopt.constr_viol_tol": 1e-9, "ipopt.mu_strategy": "adaptive"}


def build_toss_nlp(arms: tuple[ArmKinematics, ...], with_orientation: bool,
                   n_rk4: int = N_RK4, g: float = G, max_iter: int = MAX_ITER) -> TossNLP:
    """Build the eq. 12 NLP for one arm or two arms rigidly holding one object (see module doc);
    ``max_iter``: IPOPT's iteration limit per solve."""
    n_arms = len(arms)
    nq = arms[0].nq
    xs = [ca.SX.sym(f"x{i}", 2 * a.nq) for i, a in enumerate(arms)]
    x = ca.vertcat(*xs)
    n_base = _NP_DUAL if n_arms == 2 else _NP_SINGLE
    P = ca.SX.sym("p", n_base + _NP_THROW)
    tools = []
    for a, xi in zip(arms, xs, strict=True):
        q, qd = xi[:a.nq], xi[a.nq:]
        p, R = a.fk_fun(q)
        twist = ca.mtimes(a.jac_fun(q), qd)
        tools.append((p, R, twist[:3], twist[3:]))
    t = release_terms(P, n_base, tools[0], with_orientation, n_rk4, g)
    f, g_rows, lbg, ubg = t.f, list(t.rows), list(t.lbg), list(t.ubg)
    for a, xa in zip(arms, xs, strict=True):
        rows, lo, hi = braking_rows(a, xa[:a.nq], xa[a.nq:])
        g_rows += rows
        lbg += lo
        ubg += hi
    for a, (_, _, v, wv) in zip(arms, tools, strict=True):
        g_rows += [ca.sumsqr(v), ca.sumsqr(wv)]
        lbg += [-np.inf, -np.inf]
        ubg += [a.ee_v_max**2, a.ee_w_max**2]
    if n_arms == 2:  # the second arm's tool is rigidly attached to the object
        p_o, R_o, v_o, w_o = t.p_o, t.R_o, t.v_o, t.w_o
        R_o2, r_o2 = ca.reshape(P[GRASP2_R], 3, 3), P[GRASP2_P]
        p2, R2, v2, w2 = tools[1]
        p2_want = p_o + ca.mtimes(R_o, r_o2)
        R2_want = ca.mtimes(R_o, R_o2)
        E = ca.mtimes(R2_want.T, R2)  # identity when the grasp holds
        skew = 0.5 * ca.vertcat(E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1])
        v2_want = v_o + ca.cross(w_o, p2_want - p_o)
        g_rows += [p2 - p2_want, skew, v2 - v2_want, w2 - w_o, ca.trace(E)]
        lbg += [0.0] * 12 + [2.0]
        ubg += [0.0] * 12 + [np.inf]
        penalties, rows, lo, hi = two_arm_rows(P, t, arms, [xa[a.nq:] for a, xa in zip(arms, xs, strict=True)])
        g_rows += rows
        lbg += lo
        ubg += hi
        # Mirror mode (flag P[MIRROR_FLAG] = 1): the second arm is the mirror image of the first,
        # q_2 = signs q_1 + offset, qd_2 = signs qd_1 (impactctl.skills.mirror); with the grasp constraints
        # this keeps the parcel in the symmetry plane, and the two-arm run-up is a mirrored joint motion.
        # (The mirrored NLP of toss_mirror_nlp eliminates the second arm instead: these rows and the grasp
        # rows are redundant together, which leaves IPOPT's multipliers undetermined.)
        flag, offset = P[MIRROR_FLAG], P[OFFSET]
        n0 = arms[0].nq
        signs = ca.DM(PANDA_MIRROR)
        q_1, qd_1 = xs[0][:n0], xs[0][n0:]
        q_2, qd_2 = xs[1][:n0], xs[1][n0:]
        g_rows += [flag * (q_2 - signs * q_1 - offset), flag * (qd_2 - signs * qd_1)]
        for term in penalties:
            f = f + term
        lbg += [0.0] * (2 * n0)
        ubg += [0.0] * (2 * n0)

    gexpr = ca.vertcat(*g_rows)
    solver = ipopt_solver("toss_release", {"x": x, "p": P, "f": f, "g": gexpr}, ipopt_options(max_iter))
    lbx, ubx = [], []
    for a in arms:
        frac = QD_FRACTION if n_arms == 1 else DUAL_QD_FRACTION
        lbx += [a.q_min + Q_MARGIN, -frac * a.v_max]
        ubx += [a.q_max - Q_MARGIN, frac * a.v_max]
    evaluate = ca.Function("toss_eval", [x, P], [t.t_l, ca.vertcat(t.p_o[:2] + t.v_o[:2] * t.t_l, P[2]),
                                                 t.v_imp, f])
    return TossNLP(solver, np.concatenate(lbx), np.concatenate(ubx), np.array(lbg, float),
                   np.array(ubg, float), n_arms, nq, with_orientation, evaluate)


@dataclass(frozen=True)
class ThrowCriterion:
    """The default throw's constraints and sensitivity weight (module doc).

    Attributes:
        descent_deg: Smallest descent angle below horizontal at landing [deg].
        descent_speed: Smallest |v_z| at landing [m/s].
        release_distance_m: Smallest horizontal distance of the release from the target [m].
        weight: w_s of the sensitivity term [1/m^2].
    """

    descent_deg: float
    descent_speed: float
    release_distance_m: float
    weight: float = 1000.0

    def values(self) -> list[float]:
        return [1.0, float(np.tan(np.radians(self.descent_deg)) ** 2), self.descent_speed**2,
                self.release_distance_m**2, self.weight]


def pack_parameters(target: npt.ArrayLike, v_desired: npt.ArrayLike, weights: npt.ArrayLike,
                    tool_T_object: np.ndarray, inertia: npt.ArrayLike, R_desired: npt.ArrayLike,
                    object_T_tool2: np.ndarray | None = None, R_current: np.ndarray | None = None,
                    z_current: float = -np.inf, mirror_offset: np.ndarray | None = None,
                    throw: ThrowCriterion | None = None, p_current: npt.ArrayLike | None = None) -> np.ndarray:
    """The NLP parameter vector (layout in the module source); ``throw``: the default throw's criterion."""
    T = np.asarray(tool_T_object, dtype=float)
    parts: list[npt.ArrayLike] = [np.asarray(target, float), np.asarray(v_desired, float), np.asarray(weights, float),
             T[:3, :3].flatten(order="F"), T[:3, 3], np.asarray(inertia, float),
             np.asarray(R_desired, float).flatten(order="F")]
    if object_T_tool2 is not None:
        T2 = np.asarray(object_T_tool2, dtype=float)
        R_c = np.eye(3) if R_current is None else np.asarray(R_current, dtype=float)
        parts += [T2[:3, :3].flatten(order="F"), T2[:3, 3], R_c.flatten(order="F"),
                  [max(float(z_current), -1e3)],
                  [0.0 if mirror_offset is None else 1.0],
                  np.zeros(7) if mirror_offset is None else np.asarray(mirror_offset, dtype=float),
                  np.zeros(3) if p_current is None else np.asarray(p_current, dtype=float)]
    parts.append(np.zeros(_NP_THROW) if throw is None else np.asarray(throw.values()))
    return np.concatenate(parts)


@dataclass(frozen=True)
class NLPResult:
    """One IPOPT solve: the stacked x = [q, q̇, ...], the objective, whether IPOPT succeeded, its iterations."""

    x: np.ndarray
    objective: float
    success: bool
    status: str
    iterations: int = 0
    lam_x: np.ndarray | None = None  # IPOPT's multipliers there (of its own variables and constraints)
    lam_g: np.ndarray | None = None


def solve(nlp: TossNLP, x0: np.ndarray, params: np.ndarray, exact_position: bool,
          warm: NLPResult | None = None, restore: bool = False) -> NLPResult:
    """One solve from ``x0``; ``exact_position`` turns e_p into an equality (the polish solve). ``warm``: the
    weighted solve the polish continues (x0 is its x): with a ``polisher``, IPOPT starts from its primal and
    dual point, and reaches the polished optimum next to it in a few iterations; with ``restore`` (and a
    ``restorer``), the same start expecting an infeasible problem (``TossNLP.restorer``)."""
    lbg, ubg = nlp.lbg.copy(), nlp.ubg.copy()
    if exact_position:
        lbg[:nlp.landing_rows] = 0.0
        ubg[:nlp.landing_rows] = 0.0
    red = nlp.reduced
    lbx, ubx = (nlp.lbx, nlp.ubx) if red is None else (red.lbx, red.ubx)
    start = np.clip(x0 if red is None else red.reduce(x0), lbx, ubx)
    solver = nlp.solver
    if warm is not None and nlp.polisher is not None and warm.lam_x is not None and warm.lam_g is not None:
        solver = nlp.restorer if restore and nlp.restorer is not None else nlp.polisher
        sol = solver(x0=start, p=params, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, lam_x0=warm.lam_x, lam_g0=warm.lam_g)
    else:
        sol = solver(x0=start, p=params, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    stats = solver.stats()
    x = np.asarray(sol["x"], dtype=float).reshape(-1)
    return NLPResult(x if red is None else red.expand(x, params), float(sol["f"]), bool(stats["success"]),
                     str(stats["return_status"]), int(stats.get("iter_count", 0)),
                     np.asarray(sol["lam_x"], dtype=float).reshape(-1),
                     np.asarray(sol["lam_g"], dtype=float).reshape(-1))


def violated_rows(nlp: TossNLP, x: np.ndarray, params: np.ndarray, tol: float = 1e-6) -> frozenset[int]:
    """The constraint rows of the polish (the landing exact) that ``x`` (stacked, as a result's) violates by more
    than ``tol``."""
    red = nlp.reduced
    g = np.asarray(nlp.solver.get_function("nlp_g")(x if red is None else red.reduce(x), params), float).ravel()
    lbg, ubg = nlp.lbg.copy(), nlp.ubg.copy()
    lbg[:nlp.landing_rows] = 0.0
    ubg[:nlp.landing_rows] = 0.0
    return frozenset(int(k) for k in np.flatnonzero((g < lbg - tol) | (g > ubg + tol)))


def evaluated(nlp: TossNLP, x: np.ndarray, params: np.ndarray) -> NLPResult:
    """``x`` itself as a result, with its objective (no solve): for a start that is already an optimum."""
    x = np.asarray(x, dtype=float)
    f = float(nlp.evaluate(x, params)[3])
    return NLPResult(x.copy(), f, True, "closed form", 0)


@lru_cache(maxsize=32)
def cached_nlp(key: tuple, with_orientation: bool, max_iter: int = MAX_ITER) -> TossNLP:
    """The NLP for an arm set (built on the first call, then reused); ``key`` from :func:`register_arms`."""
    return build_toss_nlp(_REGISTERED[key], with_orientation, max_iter=max_iter)


_REGISTERED: dict[tuple, tuple[ArmKinematics, ...]] = {}


def registered_kinematics(key: tuple) -> tuple[ArmKinematics, ...]:
    """The kinematics of the arms registered as ``key`` (:func:`register_arms`)."""
    return _REGISTERED[key]


def register_arms(arms: Iterable[Arm]) -> tuple:
    """A hashable key for :func:`cached_nlp` of these :class:`~impactctl.robot.model.Arm` objects.

    Arms with the same URDF, base pose, tool frame and limits share one key (and one built NLP), even
    across freshly loaded cells.
    """
    parts = []
    for arm in arms:
        frame = arm.model.frames[arm.tool_frame_id]
        lim = arm.limits
        parts.append((str(arm.urdf_path), np.round(arm.base.homogeneous, 12).tobytes(), frame.parentJoint,
                      np.round(frame.placement.homogeneous, 12).tobytes(), lim.q_min.tobytes(),
                      lim.q_max.tobytes(), lim.v_max.tobytes(), lim.a_max.tobytes(), arm.ee_v_max, arm.ee_w_max))
    key = tuple(parts)
    if key not in _REGISTERED:
        kin = []
        for arm in arms:
            fns = arm.symbolic().functions
            kin.append(ArmKinematics(fns.fk_fun, fns.jac_fun, arm.limits.q_min.copy(), arm.limits.q_max.copy(),
                                     arm.limits.v_max.copy(), arm.ee_v_max, arm.ee_w_max,
                                     arm.limits.a_max.copy()))
        _REGISTERED[key] = tuple(kin)
    return key
