"""The two-arm release NLP in mirror mode (paper eq. 12), over the first arm's variables only.

Two arms that are mirror images of each other about a plane (:mod:`impactctl.skills.mirror`) hold the
parcel as mirror images of each other, and the target lies in that plane: the release is searched among
mirrored states, q_2 = S q_1 + o, q̇_2 = S q̇_1 (S the joint-space reflection, o the constant last-joint
offset of the grasp). :func:`~impactctl.skills.toss_nlp.build_toss_nlp` states this as 14 equality rows
beside the 12 rows of the rigid grasp, over both arms' 28 variables. The two sets are redundant together:
for mirrored arms the grasp holds exactly when the parcel's pose and twist are symmetric about the plane,
3 + 3 conditions, so 6 of the grasp rows repeat the mirror rows. The constraint Jacobian is then rank
deficient (5 zero singular values at the release of ``tasks/box_grab_toss.yaml``), IPOPT's multipliers are
undetermined (thousands), its steps erratic: the weighted solves take 37-86 iterations, a restoration
phase on the way, and the polish (the landing as an equality) ends 0.42 rad apart from two starts of one
weighted optimum.

Here the second arm is eliminated: x = [q_1, q̇_1] (14 variables), and the grasp is the parcel's symmetry,
six independent rows — with n the plane's unit normal, c a point on it, t_1, t_2 two unit vectors in it
and m = R_cur^T n the normal in the parcel's frame now:

    n · (p_o - c) = 0,   t_i · (R_o m) = 0,   n · v_o = 0,   t_i · ω_o = 0      (i = 1, 2)

(the parcel in the plane, the normal fixed in the parcel, its velocity in the plane and its spin about the
normal). Mirrored tools are then exactly where the grasp puts them: the second tool is M T_1 F (M the
reflection, F a constant flip) and the grasp M T_o F' = T_o holds for every symmetric pose with the F' of
the current one. The second arm's joint limits and braking room are rows on S q_1 + o; its tool speeds are
the first's. Objective and every other row are those of the two-arm NLP (:func:`toss_nlp.release_terms`,
:func:`toss_nlp.two_arm_rows`). The polish is warm-started from the weighted solve's primal and dual point
(``polisher``): its multipliers are unique now, and it takes 3 iterations on ``tasks/box_grab_toss.yaml``.

Eliminating the mirror rows also shows what they hid: each arm's self-motion (the joint-space direction
that leaves its tool where it is) is almost free in eq. 12 — only the joint-speed penalty sees it — and
without more the optimum lies far from the arms' current self-motion. The run-up starts there (the wind-up
steer of the leader, the follower's IK warm-started from its current configuration,
:mod:`impactctl.planning.run_up`), so the objective adds ``STAY_WEIGHT`` ||q_1 - q_1,now||^2 (q_1,now:
the parameters after the two-arm ones). ``tasks/box_grab_toss.yaml``: the run-up takes 0.80 s with it,
1.14 s without it (the follower slowed twice over its velocity limits), 0.85 s into the candidate the
28-variable multi-start picked.
"""

from __future__ import annotations

from functools import lru_cache
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from impactctl.planning.nlp_library import ipopt_solver
from impactctl.skills import toss_nlp
from impactctl.skills.ballistics import G
from impactctl.skills.mirror import PANDA_MIRROR, MirrorPlane, mirror_plane_of

if TYPE_CHECKING:
    from impactctl.robot.model import Arm

__all__ = ["POLISH_OPTIONS", "RESTORE_OPTIONS", "STAY_WEIGHT", "build_mirrored_nlp", "cached_mirrored_nlp",
           "mirror_plane_for"]

#: IPOPT's warm start of the polish from the weighted solve's primal and dual point (bounds pushed in by
#: no more than 1e-9, a barrier parameter that treats the point as nearly optimal).
POLISH_OPTIONS: dict[str, str | int | float | bool] = {
    "ipopt.warm_start_init_point": "yes", "ipopt.mu_init": 1e-4, "ipopt.warm_start_bound_push": 1e-9,
    "ipopt.warm_start_mult_bound_push": 1e-9, "ipopt.warm_start_slack_bound_push": 1e-9}


#: The polish's retry when it ended off the landing (``toss_nlp.TossNLP.restorer``): IPOPT expects an infeasible
#: problem. A default throw in mirror mode whose weighted optimum holds the release at its smallest distance
#: from the target and lands 3-5 cm short has no landing-exact point that holds that distance (15 of 15
#: on-plane dual_toss cases): the plain polish then stops at its iteration limit off the landing (12 of 15),
#: the retry ends landing exactly with the release 0.14-0.16 m from the target in 15-45 ms — where the
#: 28-variable search's polish ends, and what its candidates are (docs/benchmarks.md, session 9).
RESTORE_OPTIONS: dict[str, str | int | float | bool] = {"ipopt.expect_infeasible_problem": "yes"}


#: Weight of the first arm's distance from its configuration now [per rad^2] (module doc; the second arm's is
#: the same by symmetry).
STAY_WEIGHT = 0.1


def _in_plane_axes(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors spanning the plane normal to ``normal``."""
    helper = np.eye(3)[int(np.argmin(np.abs(normal)))]
    t1 = np.cross(normal, helper)
    t1 /= np.linalg.norm(t1)
    return t1, np.cross(normal, t1)


def build_mirrored_nlp(arms: tuple[toss_nlp.ArmKinematics, ...], plane: MirrorPlane, with_orientation: bool,
                       n_rk4: int = toss_nlp.N_RK4, g: float = G, max_iter: int = toss_nlp.MAX_ITER
                       ) -> toss_nlp.TossNLP:
    """The mirror-mode NLP of two arms (module doc); its results are stacked [q_1, q̇_1, q_2, q̇_2] as the
    two-arm NLP's (:meth:`~impactctl.skills.toss_nlp.ReducedVariables.expand`)."""
    a, b = arms
    n = a.nq
    signs = np.asarray(plane.signs, dtype=float)
    x = ca.SX.sym("x", 2 * n)
    q, qd = x[:n], x[n:]
    P = ca.SX.sym("p", toss_nlp.pack_size(2) + n)  # + the first arm's configuration now
    p1, R1 = a.fk_fun(q)
    twist = ca.mtimes(a.jac_fun(q), qd)
    t = toss_nlp.release_terms(P, toss_nlp.pack_size(2) - toss_nlp.THROW_SIZE, (p1, R1, twist[:3], twist[3:]),
                               with_orientation, n_rk4, g)
    normal = np.asarray(plane.normal, dtype=float)
    along = np.cross(normal, [0.0, 0.0, 1.0])  # the horizontal direction in the plane
    along /= np.linalg.norm(along)
    # the landing miss across the plane is n·(p_o - c) + (n·v_o) t_l (the target in the plane): zero by the
    # symmetry rows below, so only its component along the plane is a row (the polish holds it at 0)
    f = t.f
    rows = [ca.dot(ca.DM(along[:2]), t.e_p), *t.rows[1:]]  # t.rows[0]: e_p (2 rows)
    lbg, ubg = [-np.inf, *t.lbg[2:]], [np.inf, *t.ubg[2:]]
    S = ca.DM(signs)
    q2, qd2 = S * q + P[toss_nlp.OFFSET], S * qd
    for arm, qa, qda in ((a, q, qd), (b, q2, qd2)):
        r, lo, hi = toss_nlp.braking_rows(arm, qa, qda)
        rows += r
        lbg += lo
        ubg += hi
    rows += [ca.sumsqr(twist[:3]), ca.sumsqr(twist[3:]), q2, qd2]  # the second tool's speeds are the first's
    lbg += [-np.inf, -np.inf, *(b.q_min + toss_nlp.Q_MARGIN), *(-toss_nlp.DUAL_QD_FRACTION * b.v_max)]
    ubg += [a.ee_v_max**2, a.ee_w_max**2, *(b.q_max - toss_nlp.Q_MARGIN), *(toss_nlp.DUAL_QD_FRACTION * b.v_max)]
    t1, t2 = _in_plane_axes(normal)
    nn = ca.DM(normal)
    m = ca.mtimes(ca.reshape(P[toss_nlp.CURRENT_R], 3, 3).T, nn)  # the plane's normal in the parcel's frame now
    R_m = ca.mtimes(t.R_o, m)
    rows += [ca.dot(nn, t.p_o - ca.DM(np.asarray(plane.point, dtype=float))), ca.dot(ca.DM(t1), R_m),
             ca.dot(ca.DM(t2), R_m), ca.dot(nn, t.v_o), ca.dot(ca.DM(t1), t.w_o), ca.dot(ca.DM(t2), t.w_o)]
    lbg += [0.0] * 6
    ubg += [0.0] * 6
    penalties, r, lo, hi = toss_nlp.two_arm_rows(P, t, (a, b), [qd, qd2])
    rows += r
    lbg += lo
    ubg += hi
    for term in penalties:
        f = f + term
    f = f + STAY_WEIGHT * ca.sumsqr(q - P[toss_nlp.pack_size(2):])
    problem = {"x": x, "p": P, "f": f, "g": ca.vertcat(*rows)}
    opts = toss_nlp.ipopt_options(max_iter)
    solver = ipopt_solver("toss_release_mirrored", problem, opts)
    polisher = ipopt_solver("toss_release_mirrored", problem, {**opts, **POLISH_OPTIONS})
    restorer = ipopt_solver("toss_release_mirrored", problem, {**opts, **POLISH_OPTIONS, **RESTORE_OPTIONS})
    frac = toss_nlp.DUAL_QD_FRACTION
    reduced = toss_nlp.ReducedVariables(signs, np.concatenate([a.q_min + toss_nlp.Q_MARGIN, -frac * a.v_max]),
                                        np.concatenate([a.q_max - toss_nlp.Q_MARGIN, frac * a.v_max]))
    lbx = np.concatenate([arm.q_min + toss_nlp.Q_MARGIN if k == 0 else -frac * arm.v_max
                          for arm in arms for k in range(2)])
    ubx = np.concatenate([arm.q_max - toss_nlp.Q_MARGIN if k == 0 else frac * arm.v_max
                          for arm in arms for k in range(2)])
    local = ca.Function("toss_eval_mirrored", [x, P], [t.t_l, ca.vertcat(t.p_o[:2] + t.v_o[:2] * t.t_l, P[2]),
                                                        t.v_imp, f])
    x_full = ca.SX.sym("x_full", 4 * n)
    evaluate = ca.Function("toss_eval", [x_full, P], list(local.call([x_full[:2 * n], P])))
    return toss_nlp.TossNLP(solver, lbx, ubx, np.array(lbg, float), np.array(ubg, float), 2, n, with_orientation,
                            evaluate, reduced, polisher, landing_rows=1, restorer=restorer,
                            throw_rows=frozenset({3, 4, 5}))  # after the landing row, D and t_l: t.rows[3:]


_PLANES: dict[tuple, MirrorPlane | None] = {}


def mirror_plane_for(key: tuple, arms: tuple[Arm, ...]) -> MirrorPlane | None:
    """The symmetry plane of the two arms registered as ``key`` (:func:`toss_nlp.register_arms`), or None
    (one arm, not mirror images with the Panda's reflection, or a plane within 26 deg of horizontal, which
    has no horizontal direction of its own to hold the landing along)."""
    if key not in _PLANES:
        plane = mirror_plane_of(arms[0], arms[1]) if len(arms) == 2 else None
        ok = plane is not None and np.array_equal(plane.signs, PANDA_MIRROR) and abs(plane.normal[2]) < 0.9
        _PLANES[key] = plane if ok else None
    return _PLANES[key]


@lru_cache(maxsize=8)
def cached_mirrored_nlp(key: tuple, with_orientation: bool, max_iter: int = toss_nlp.MAX_ITER) -> toss_nlp.TossNLP:
    """The mirror-mode NLP of the arms registered as ``key`` (built on the first call, then reused); their
    plane must have been found by :func:`mirror_plane_for`."""
    plane = _PLANES.get(key)
    if plane is None:
        raise ValueError("the arms of this key are not mirror images (call mirror_plane_for first)")
    return build_mirrored_nlp(toss_nlp.registered_kinematics(key), plane, with_orientation, max_iter=max_iter)
