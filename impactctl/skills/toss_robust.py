"""The robust release of a one-arm toss: the release state that minimises the landing dispersion under a
release-time error (``robustness: {release_jitter_s: σ}``), and the dispersion of a planned release.

*The executed motion at the release* (:mod:`impactctl.skills.release_motion`): after the release (ε > 0)
the arm is on the braking leg, q̈_+ = -f a_max sgn(q̇), exact for any release state; before it (ε < 0) on the
planner's leg into the via-point, known only once planned. The optimisation models that leg as the
planner's direct time-synchronised double-integrator leg (:func:`impactctl.steering.dimit.steer`, at the
planning acceleration limits) from the arm's state at the step start; the plan reports the dispersion of the
legs actually planned (:func:`impactctl.skills.release_motion.executed_dispersion`).

*The robust stage* (:class:`RobustRelease`): from every nominal candidate of eq. 12, a second NLP over the
release state x = (q, q̇) built on the same symbolic kinematics (toss_nlp's ``fk_fun``/``jac_fun``):

    min  tr C(x) / tol² + V_k(x) / s_tol²                     (eqs. D2, D3 per σ²: the expected squared miss
                                                               in units of the step's tolerances)
    s.t. e_p(x) = 0 (the landing point of eq. 9 on the target), D >= D_min, t_l >= t_min,
         the bounds, braking room and tool speed limits of eq. 12, and a descent at least as steep as the
         nominal candidate's (or 30°, whichever is less), so the parcel still enters its container.

tol is the step's ``tolerance_m`` and s_tol its ``speed_tolerance`` (a toss passes when it lands within tol
of the target with a landing speed within s_tol of the predicted one): the landing point's dispersion is the
main term; the second keeps a slow drop, whose relative speed error under jitter is large, from winning.
sgn(q̇) is smoothed as q̇ / √(q̇² + δ²) and the run-up q̈_- is frozen per solve and re-derived at the
solution (``N_PASSES`` passes). Every solution is re-checked numerically (landing within ``GOOD_TOL_M``,
bounds, the skill's clearance), its dispersion re-evaluated with the exact model; the candidates within
``KEEP_RATIO`` of the smallest score are offered to the planner, smallest first.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from impactctl.errors import InfeasibleSkill
from impactctl.planning.braking import BRAKE_FRACTION, braking_trajectory
from impactctl.skills import toss_nlp, toss_start
from impactctl.skills.ballistics import G, landing, landing_time, rigid_body_orientation
from impactctl.skills.release_motion import (
    KINEMATICS,
    braking_qdd,
    executed_dispersion,
    object_motion,
    register,
    release_point_dispersion,
    run_up_qdd,
)
from impactctl.skills.toss_dispersion import (
    LandingDispersion,
    horizontal_variance,
    scalar_variance,
    sensitivity,
    speed_sensitivity,
)
from impactctl.skills.toss_limits import orientation_error_rad
from impactctl.skills.toss_release import (
    GOOD_TOL_M,
    ReleaseCandidate,
    ReleaseSolution,
    ReleaseSolver,
    object_release_state,
    with_landing_rotation,
)
from impactctl.steering.dimit import steer
from impactctl.steering.trajectory import Trajectory
from impactctl.types import JointLimits, JointState

if TYPE_CHECKING:
    from impactctl.skills.base import SkillContext
    from impactctl.skills.steps import TossStep

__all__ = ["KEEP_RATIO", "RobustCandidate", "RobustRelease", "robust_release"]

SIGN_SMOOTHING = 0.02  # [rad/s] δ of the smoothed sgn(q̇) of the braking leg
N_PASSES = 2  # robust solves per candidate (the run-up acceleration re-derived in between)
KEEP_RATIO = 1.1  # offer the candidates whose dispersion is within this factor of the smallest
MIN_DESCENT_DEG = 30.0  # [deg] the robust release descends at least this steeply (or as the nominal one)
MAX_ITER = 200
SCREEN_ITER = 25  # IPOPT iterations of the quick robust solve that ranks the starts
N_ROBUST_STARTS = 4  # full robust solves per step (from the best-ranked starts)
DISTINCT_TOL = 1e-2  # [rad, rad/s] starts closer than this (max norm over q, q̇) are the same
BOUND_TOL = 1e-6  # tolerance of the numeric re-check of the bounds


@dataclass(frozen=True)
class _RobustNLP:
    solver: ca.Function
    lbg: np.ndarray
    ubg: np.ndarray


@lru_cache(maxsize=16)
def _robust_nlp(key: tuple, max_iter: int = MAX_ITER) -> _RobustNLP:
    """The robust release NLP of one arm (module doc); parameters: target (3), lever r (3), run-up q̈ (n),
    braking deceleration f a_max (n), tan² of the smallest descent angle, 1 / tol², 1 / s_tol²."""
    kin = KINEMATICS[key]
    n = kin.nq
    x = ca.SX.sym("x", 2 * n)
    q, qd = x[:n], x[n:]
    P = ca.SX.sym("p", 9 + 2 * n)
    target, r, qdd_m, a_brake, tan2 = P[0:3], P[3:6], P[6:6 + n], P[6 + n:6 + 2 * n], P[6 + 2 * n]
    w_p, w_s = P[7 + 2 * n], P[8 + 2 * n]  # 1 / tol², 1 / s_tol²
    qdd_p = -a_brake * qd / ca.sqrt(qd * qd + SIGN_SMOOTHING**2)
    p_o, v_o, a_m, twist = object_motion(kin.fk_fun, kin.jac_fun, q, qd, qdd_m, r)
    a_p = object_motion(kin.fk_fun, kin.jac_fun, q, qd, qdd_p, r)[2]
    D = v_o[2] ** 2 + 2.0 * G * (p_o[2] - target[2])
    sqrt_d = ca.sqrt(ca.fmax(D, 1e-12))
    t_l = (v_o[2] + sqrt_d) / G
    f = w_p * horizontal_variance(sensitivity(v_o, t_l, sqrt_d, a_m), sensitivity(v_o, t_l, sqrt_d, a_p)) + \
        w_s * scalar_variance(speed_sensitivity(v_o, sqrt_d, a_m), speed_sensitivity(v_o, sqrt_d, a_p))
    room = qd * ca.fabs(qd) / (2.0 * toss_nlp.ROOM_FRACTION * kin.a_max)
    rows = [p_o[:2] + v_o[:2] * t_l - target[:2], D, t_l, D - tan2 * ca.sumsqr(v_o[:2]), q + room, q - room,
            ca.sumsqr(twist[:3]), ca.sumsqr(twist[3:])]
    q_lo, q_hi = list(kin.q_min + toss_nlp.Q_MARGIN), list(kin.q_max - toss_nlp.Q_MARGIN)
    lbg = [0.0, 0.0, toss_nlp.D_MIN, toss_nlp.T_MIN, 0.0, *q_lo, *q_lo, -np.inf, -np.inf]
    ubg = [0.0, 0.0, np.inf, np.inf, np.inf, *q_hi, *q_hi, kin.ee_v_max**2, kin.ee_w_max**2]
    opts: dict[str, str | int | float | bool] = {
        "ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False, "ipopt.max_iter": max_iter,
        "ipopt.tol": 1e-9, "ipopt.constr_viol_tol": 1e-10, "ipopt.mu_strategy": "adaptive"}
    solver = ca.nlpsol("toss_robust", "ipopt", {"x": x, "p": P, "f": f, "g": ca.vertcat(*rows)}, opts)
    return _RobustNLP(solver, np.array(lbg, dtype=float), np.array(ubg, dtype=float))


@dataclass(frozen=True)
class _Iterate:
    """Where one robust IPOPT solve got to: x = (q, q̇), the objective there, and whether IPOPT converged."""

    x: np.ndarray
    objective: float
    success: bool


@dataclass(frozen=True)
class RobustCandidate:
    """A release candidate and its predicted dispersion (with the modelled run-up)."""

    candidate: ReleaseCandidate
    dispersion: LandingDispersion


class RobustRelease:
    """The robust stage of a one-arm toss (module doc).

    Args:
        solver: The nominal release solver of the arm (its NLP bounds and numeric re-check are reused).
        start: The arm's state at the step start (the run-up leg's start).
        limits: The planning joint limits of the arm (the planner's acceleration share).
    """

    def __init__(self, solver: ReleaseSolver, start: JointState, limits: JointLimits, tolerance_m: float,
                 speed_tolerance: float, jitter_s: float) -> None:
        if len(solver.arms) != 1:
            raise ValueError("the robust release is for one-arm tosses")
        self.solver = solver
        self.arm = solver.arms[0]
        self.key = register(self.arm)
        self.start = start
        self.limits = limits
        self.weights = (1.0 / tolerance_m**2, 1.0 / speed_tolerance**2)
        self.jitter_s = jitter_s

    def score(self, d: LandingDispersion) -> float:
        """The robust objective of a dispersion (per σ²): the expected squared miss in tolerance units."""
        return self.weights[0] * d.horizontal_std_m(1.0) ** 2 + self.weights[1] * d.speed_std_rel_per_s**2

    def curve_score(self, state: JointState, tool_T_object: np.ndarray, z_target: float) -> float:
        """The robust objective with the landing point's std read from the landing curve of the modelled legs
        (the direct run-up into ``state``, the braking leg after it) at the step's jitter, as the plan reports
        it (:func:`impactctl.skills.release_motion.executed_dispersion`): where the first-order term of eq. D2
        is small, the curvature of the motion decides. Per σ², like :meth:`score`."""
        into = steer(self.start, state, self.limits, check_position_limits=False)
        if into is None:
            return np.inf
        after = braking_trajectory(state, self.limits.a_max)
        report = executed_dispersion(self.arm, tool_T_object, Trajectory((into,)), after, z_target, self.jitter_s)
        std = report.prediction.get("predicted_landing_std_m")
        if std is None:
            return np.inf
        d = self.dispersion(state, tool_T_object, z_target)
        return (self.weights[0] * float(np.sum(np.square(std[:2]))) / self.jitter_s**2
                + self.weights[1] * d.speed_std_rel_per_s**2)

    def dispersion(self, state: JointState, tool_T_object: np.ndarray, z_target: float) -> LandingDispersion:
        """Eqs. D1-D2 of a release state: the modelled run-up before it, the braking leg after it."""
        r = np.asarray(tool_T_object, dtype=float)[:3, 3]
        before = run_up_qdd(self.start, state, self.limits)
        after = braking_qdd(state.qd, self.arm.limits.a_max)
        return release_point_dispersion(self.key, state, r, z_target, before, after)

    def refine(self, nominal: ReleaseSolution, tool_T_object: np.ndarray, target: np.ndarray, inertia: np.ndarray,
               keep: Callable[[ReleaseCandidate], bool]) -> tuple[RobustCandidate, ...]:
        """The robust candidates (smallest score first); ``keep``: the skill's acceptance of a candidate
        (clearance, orientation). The robust NLP starts from the nominal candidates and from the stage's own
        starts (:meth:`starts`), so its optimum does not depend on how the nominal multi-start went; the
        nominal candidates compete too."""
        target = np.asarray(target, dtype=float)
        z = float(target[2])
        pool = [RobustCandidate(c, self.dispersion(c.state, tool_T_object, z)) for c in nominal.candidates]
        v = nominal.candidates[0].landing.velocity
        descent = min(np.radians(MIN_DESCENT_DEG), float(np.arctan2(-v[2], np.linalg.norm(v[:2]))))
        for x0 in self.starts(nominal, tool_T_object, target, descent):
            refined = self._solve(x0, descent, tool_T_object, target, inertia)
            if refined is not None and keep(refined):
                pool.append(RobustCandidate(refined, self.dispersion(refined.state, tool_T_object, z)))
        scores = [self.curve_score(rc.candidate.state, tool_T_object, z) for rc in pool]
        order = sorted(range(len(pool)), key=lambda i: scores[i])
        best = scores[order[0]]
        return tuple(pool[i] for i in order if scores[i] <= KEEP_RATIO * best + 1e-12)

    def starts(self, nominal: ReleaseSolution, tool_T_object: np.ndarray, target: np.ndarray, descent: float
               ) -> list[np.ndarray]:
        """The ``N_ROBUST_STARTS`` most promising starts of the full robust solve: from every nominal candidate
        and every closed-form start on a fan of arcs into the target (:func:`toss_start.robust_fan`, one start
        per arc), one quick robust solve (``SCREEN_ITER`` iterations, one pass); ranked by the score of where
        it got to plus the squared landing miss in tolerance units, near-duplicates dropped."""
        n = self.arm.nq
        guesses = [np.concatenate([c.state.q, c.state.qd]) for c in nominal.candidates]
        for v_land in toss_start.robust_fan(self.arm, target, descent):
            first = next(toss_start.arc_starts(self.arm, [self.start.q, self.arm.home], tool_T_object, target, v_land,
                                               toss_nlp.QD_FRACTION, toss_nlp.ROOM_FRACTION, toss_nlp.Q_MARGIN,
                                               run_up_from=self.start.q), None)
            if first is not None and first.feasible:
                guesses.append(first.x0)
        ranked: list[tuple[float, np.ndarray]] = []
        for x0 in guesses:
            x = self._iterate(x0, descent, tool_T_object, target, SCREEN_ITER).x
            T_obj, twist, _, _ = object_release_state([self.arm], [x[:n]], [x[n:]], tool_T_object)
            if not np.isfinite(x).all() or landing_time(T_obj[:3, 3], twist[:3], float(target[2])) is None:
                continue
            miss = float(np.linalg.norm(landing(T_obj[:3, 3], twist[:3], float(target[2])).position - target))
            score = self.curve_score(JointState(x[:n], x[n:]), tool_T_object, float(target[2]))
            ranked.append((score + self.weights[0] * (miss / self.jitter_s) ** 2, x))  # a miss, per σ² too
        ranked.sort(key=lambda t: t[0])
        chosen: list[np.ndarray] = []
        for _, x in ranked:
            if all(np.max(np.abs(x - c)) > DISTINCT_TOL for c in chosen):
                chosen.append(x)
            if len(chosen) >= N_ROBUST_STARTS:
                break
        return chosen

    def _iterate(self, x: np.ndarray, descent: float, tool_T_object: np.ndarray, target: np.ndarray,
                 max_iter: int) -> _Iterate:
        """One robust solve from ``x`` (the run-up acceleration frozen at x's), whatever IPOPT's status."""
        nlp = _robust_nlp(self.key, max_iter)
        base = self.solver.nlp(False)
        r = np.asarray(tool_T_object, dtype=float)[:3, 3]
        before = run_up_qdd(self.start, JointState(x[:x.size // 2], x[x.size // 2:]), self.limits)
        a_brake = BRAKE_FRACTION * self.arm.limits.a_max
        params = np.concatenate([target, r, before, a_brake, [np.tan(descent) ** 2, *self.weights]])
        sol = nlp.solver(x0=np.clip(x, base.lbx, base.ubx), p=params, lbx=base.lbx, ubx=base.ubx,
                         lbg=nlp.lbg, ubg=nlp.ubg)
        return _Iterate(np.asarray(sol["x"], dtype=float).reshape(-1), float(sol["f"]),
                        bool(nlp.solver.stats()["success"]))

    def _solve(self, x: np.ndarray, descent: float, tool_T_object: np.ndarray, target: np.ndarray,
               inertia: np.ndarray) -> ReleaseCandidate | None:
        """The full robust solve from ``x``: ``N_PASSES`` passes, the run-up acceleration re-derived in between;
        None unless every pass converges and the result passes the numeric re-check."""
        objective = np.inf
        for _ in range(N_PASSES):
            it = self._iterate(x, descent, tool_T_object, target, MAX_ITER)
            if not it.success:
                return None
            x, objective = it.x, it.objective
        return self._checked(x, objective, self.solver.nlp(False), tool_T_object, target, inertia)

    def _checked(self, x: np.ndarray, objective: float, base: toss_nlp.TossNLP, tool_T_object: np.ndarray,
                 target: np.ndarray, inertia: np.ndarray) -> ReleaseCandidate | None:
        """Numeric re-check of a robust solution (Pinocchio kinematics, numpy ballistics): None if it leaves a
        bound or lands farther than ``GOOD_TOL_M`` from the target."""
        n = self.arm.nq
        q, qd = x[:n], x[n:]
        if not np.isfinite(x).all() or np.any(x < base.lbx - BOUND_TOL) or np.any(x > base.ubx + BOUND_TOL):
            return None
        T_obj, twist, positions, twists = object_release_state([self.arm], [q], [qd], tool_T_object)
        if (np.linalg.norm(twists[0][:3]) > self.arm.ee_v_max + BOUND_TOL
                or np.linalg.norm(twists[0][3:]) > self.arm.ee_w_max + BOUND_TOL
                or landing_time(T_obj[:3, 3], twist[:3], float(target[2])) is None):
            return None
        land = landing(T_obj[:3, 3], twist[:3], float(target[2]))
        error = float(np.linalg.norm(land.position - target))
        if error > GOOD_TOL_M:
            return None
        rot = rigid_body_orientation(T_obj[:3, :3], twist[3:], inertia, land.time_s, steps=100).rotation  # eq. 10
        return ReleaseCandidate(JointState(q.copy(), qd.copy()), objective, T_obj, twist, twists, positions, land,
                                rot, error)


def robust_release(solver: ReleaseSolver, step: TossStep, ctx: SkillContext, nominal: ReleaseSolution,
                   tool_T_object: np.ndarray, inertia: np.ndarray,
                   accept: Callable[[ReleaseCandidate], str | None] | None,
                   R_desired: np.ndarray | None) -> ReleaseSolution:
    """The toss skill's robust stage: ``nominal`` with its candidates replaced by the robust ones (smallest
    predicted dispersion first). ``accept``: the skill's clearance check; with ``R_desired`` a candidate must
    also land within ``orientation_tolerance_rad`` of it."""
    if len(solver.arms) != 1:
        raise InfeasibleSkill("robustness is available for one-arm tosses only", field="robustness",
                              hint="remove `robustness` from this two-arm toss")
    if step.robustness is None:
        raise ValueError("robust_release is for a toss step with `robustness`")
    name = step.robots_used()[0]
    limits = ctx.cell.limits([name])
    limits = replace(limits, a_max=limits.a_max * ctx.task.planner.acceleration_fraction)  # as the planner's

    def keep(c: ReleaseCandidate) -> bool:
        if accept is not None and accept(c) is not None:
            return False
        return R_desired is None or (c.landing_rotation is not None and orientation_error_rad(
            R_desired, c.landing_rotation) <= step.orientation_tolerance_rad)

    stage = RobustRelease(solver, ctx.world.robots[name], limits, step.tolerance_m, step.speed_tolerance,
                          step.robustness.release_jitter_s)
    robust = stage.refine(nominal, tool_T_object, np.asarray(step.target.position, dtype=float), inertia, keep)
    return replace(nominal, candidates=tuple(with_landing_rotation(rc.candidate, inertia) for rc in robust))
