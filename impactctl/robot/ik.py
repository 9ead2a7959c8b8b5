"""Inverse kinematics: several distinct solutions for one tool pose, and joint velocities for a tool twist.

Position IK is Levenberg-Marquardt on the SE(3) log error with random restarts; every iterate is
projected onto the joint position limits. The Panda is redundant (7 joints, 6-D pose), so a generic pose
has a one-dimensional family of solutions; restarts from random configurations land at different points
of it, and solutions closer than ``distinct_tol`` are merged. A start that does not converge is given up
(``GIVE_UP_ITER``), sooner when its full Gauss-Newton steps stall (``STALL_STEPS``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
import pinocchio as pin
from scipy.linalg.lapack import dgesv as _gesv

from impactctl.errors import RobotModelError

if TYPE_CHECKING:
    from impactctl.robot.model import Arm

_LOCAL = pin.ReferenceFrame.LOCAL


def _check_pose(pose: object) -> pin.SE3:
    if not isinstance(pose, pin.SE3):
        raise RobotModelError(f"IK target must be a pinocchio.SE3, got {type(pose).__name__}")
    if not (np.isfinite(pose.translation).all() and np.isfinite(pose.rotation).all()):
        raise RobotModelError("IK target pose is not finite")
    R = pose.rotation
    if np.abs(R.T @ R - np.eye(3)).max() > 1e-6 or np.linalg.det(R) < 0:
        raise RobotModelError("IK target rotation is not a rotation matrix (R^T R != I or det R < 0)")
    return pose


def solve_small(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """x with A x = b for a small square A: LAPACK ``gesv`` (LU with partial pivoting) called directly, the
    routine ``np.linalg.solve`` runs (the same result) without its per-call overhead (~4x faster at 6x6).

    Raises:
        numpy.linalg.LinAlgError: A is singular.
    """
    _, _, x, info = _gesv(A, b)
    if info != 0:
        raise np.linalg.LinAlgError(f"singular matrix (gesv info {info})")
    return x


def pose_error(arm: Arm, q: npt.ArrayLike, pose: pin.SE3) -> np.ndarray:
    """(6,) SE(3) log of current^-1 * target for the tool point: [translation (m); rotation (rad)] (local)."""
    return pin.log6(arm.fk(q).actInv(pose)).vector


#: A start still this far off (squared SE(3) log error) after ``GIVE_UP_ITER`` iterations is abandoned.
GIVE_UP_E2 = 1e-4
GIVE_UP_ITER = 25
#: Stall: after ``STALL_STEPS`` full (uncapped) Gauss-Newton steps in a row the squared error has not fallen
#: below ``STALL_RATIO`` times its value before them, while still above ``GIVE_UP_E2``. Near a solution the
#: full steps converge quadratically (or, with a joint pinned at its limit, linearly by ~3x a step), so a
#: start that stalls so sits at a local minimum of the error or in a corner of the joint limits: it is
#: abandoned then instead of at ``GIVE_UP_ITER``. In the plans of tasks/*.yaml (seeds 0-5) no converging
#: start stalls so and 19 % of the failing starts' iterations are saved; of random (pose, start) pairs ~2 % of
#: the converging starts do stall and would have converged later (the multi-start then takes the next one).
STALL_STEPS = 4
STALL_RATIO = 0.3
MAX_STEP_RAD = 0.5  # [rad] largest joint change of one step (a longer one is scaled down: a capped step)


def _solve_from(arm: Arm, target: pin.SE3, q0: np.ndarray, tol: float, max_iter: int) -> np.ndarray | None:
    """One Levenberg-Marquardt run from q0; the converged configuration or None (given up: still
    ``GIVE_UP_E2`` off after ``GIVE_UP_ITER`` iterations, or stalled, see ``STALL_STEPS``).

    The small products are ``ndarray.dot`` (the same BLAS kernels as ``@``, without its dispatch overhead),
    and the step is computed with the Jacobian's sign flipped (G = -J, so J Jᵀ = G Gᵀ and -Jᵀx = Gᵀx exactly):
    the iterates are bit-identical to the textbook form."""
    model, data, fid = arm.model, arm.data, arm.tool_frame_id
    lo, hi = arm.limits.q_min, arm.limits.q_max
    q = q0.copy()
    eye = np.eye(6)
    tol2 = tol * tol
    e2_before = [math.inf] * STALL_STEPS  # the squared error STALL_STEPS iterations ago, ... (a ring)
    full_steps = 0  # uncapped steps in a row
    for it in range(max_iter):
        pin.computeJointJacobians(model, data, q)
        iMd = pin.updateFramePlacement(model, data, fid).actInv(target)
        err = pin.log6(iMd).vector  # e(q) = log(oMt(q)^-1 oMd)
        e2 = float(err.dot(err))
        if e2 < tol2:
            return q
        if e2 > GIVE_UP_E2 and (it > GIVE_UP_ITER or (full_steps >= STALL_STEPS
                                                       and e2 > STALL_RATIO * e2_before[it % STALL_STEPS])):
            return None  # not converging towards this pose from here: restart elsewhere
        e2_before[it % STALL_STEPS] = e2
        # de/dq = J = -Jlog6(iMd^-1) J_local (derivative of the log map); G = -J.
        G = pin.Jlog6(iMd.inverse()).dot(pin.getFrameJacobian(model, data, fid, _LOCAL))
        lam = 1e-3 * e2 + 1e-12  # LM damping, vanishing at the solution (quadratic convergence)
        dq = G.T.dot(solve_small(G.dot(G.T) + lam * eye, err))  # -Jᵀ (J Jᵀ + λI)⁻¹ e
        step = max(map(abs, dq.tolist()))
        if step > MAX_STEP_RAD:
            dq *= MAX_STEP_RAD / step
            full_steps = 0
        else:
            full_steps += 1
        q = np.minimum(np.maximum(q + dq, lo), hi)  # np.clip, without its overhead
    pin.computeJointJacobians(model, data, q)
    err = pin.log6(pin.updateFramePlacement(model, data, fid).actInv(target)).vector
    return q if float(err.dot(err)) < tol2 else None


def solve_ik(arm: Arm, pose: pin.SE3, rng: np.random.Generator, n_solutions: int = 4, max_restarts: int = 50,
             tol: float = 1e-9, q_seed: npt.ArrayLike | None = None, distinct_tol: float = 1e-2,
             max_iter: int = 100) -> list[np.ndarray]:
    """Up to ``n_solutions`` distinct joint configurations whose tool pose equals ``pose`` (world frame).

    Args:
        pose: Target world pose of the tool point.
        rng: Random generator for the restarts (uniform within the joint limits).
        n_solutions: Stop after this many distinct solutions.
        max_restarts: Maximum number of starting points (the first is ``q_seed`` if given, then home).
        tol: Convergence threshold on the norm of the SE(3) log error [m, rad].
        q_seed: Preferred configuration [rad]: the first start, and the reference the result is sorted by.
        distinct_tol: Two solutions whose max joint difference is below this [rad] are the same.
        max_iter: Levenberg-Marquardt iterations per start.

    Returns:
        Solutions within the joint limits sorted by distance to ``q_seed`` (or home); empty if none found.
    """
    target = _check_pose(pose)
    if not isinstance(rng, np.random.Generator):
        raise RobotModelError("rng must be a numpy.random.Generator (np.random.default_rng(seed))")
    if n_solutions < 1 or max_restarts < 1 or not tol > 0:
        raise RobotModelError("n_solutions and max_restarts must be >= 1 and tol > 0")
    ref = arm.home if q_seed is None else arm.check_q(q_seed, "q_seed")
    lo, hi = arm.limits.q_min, arm.limits.q_max
    starts = [np.clip(ref, lo, hi)]
    if q_seed is not None:
        starts.append(np.array(arm.home))
    # a start equal to an earlier one (to the bit: q_seed at home) would run the same iterations to the same end, a
    # failure or a solution already found: it is skipped, still counted among the restarts (the draws unchanged)
    again = [any(s.tobytes() == t.tobytes() for t in starts[:i]) for i, s in enumerate(starts)]
    solutions: list[np.ndarray] = []
    for k in range(max_restarts):
        if k < len(starts) and again[k]:
            continue
        q0 = starts[k] if k < len(starts) else rng.uniform(lo, hi)
        q = _solve_from(arm, target, q0, tol, max_iter)
        if q is None:
            continue
        if all(np.abs(q - s).max() >= distinct_tol for s in solutions):
            solutions.append(q)
            if len(solutions) >= n_solutions:
                break
    solutions.sort(key=lambda s: float(np.linalg.norm(s - ref)))
    return solutions


@dataclass(frozen=True)
class TwistSolution:
    """Joint velocity for a desired tool twist.

    Attributes:
        qd: Joint velocity [rad/s] (the best one within the velocity limits, even when not achievable).
        achievable: Whether J qd = twist holds (to 1e-6 relative) within every joint and Cartesian limit.
        residual: |J qd - twist| [m/s, rad/s mixed norm].
        message: Why the twist is not achievable (empty when it is).
    """

    qd: np.ndarray
    achievable: bool
    residual: float
    message: str = ""


def min_norm_step(J: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Minimum-norm solution x = Jᵀ (J Jᵀ)⁻¹ b of J x = b for a (6, n) Jacobian of full row rank (what
    ``lstsq`` returns then, from a 6x6 solve instead of an SVD); ``lstsq`` when J J^T is singular."""
    try:
        return J.T @ solve_small(J @ J.T, b)
    except np.linalg.LinAlgError:
        return np.linalg.lstsq(J, b, rcond=None)[0]


def twist_within_limits(arm: Arm, J: np.ndarray, twist: np.ndarray, rel_tol: float = 1e-6) -> np.ndarray | None:
    """The first branch of :func:`joint_velocity_for_twist` from a Jacobian already at hand: the minimum-norm
    joint velocity for ``twist`` when it is achievable (every joint within its velocity limit, the tool
    within its speed limits, J q̇ = twist to ``rel_tol``); None otherwise (then call the full function)."""
    qd = min_norm_step(J, twist)
    if (np.abs(qd) > arm.limits.v_max).any():
        return None
    v, w, e = twist[:3], twist[3:], J @ qd - twist  # the norms as np.linalg.norm takes them (sqrt of x.x)
    if math.sqrt(v.dot(v)) > arm.ee_v_max or math.sqrt(w.dot(w)) > arm.ee_w_max:
        return None
    if math.sqrt(e.dot(e)) > rel_tol * max(1.0, math.sqrt(twist.dot(twist))):
        return None
    return qd


def joint_velocity_for_twist(arm: Arm, q: npt.ArrayLike, twist: npt.ArrayLike, rel_tol: float = 1e-6) -> TwistSolution:
    """Least-squares joint velocity for a tool twist [v (m/s); w (rad/s)] in world axes, |qd| <= v_max.

    First the minimum-norm solution qd = J^+ twist; if it violates a joint velocity limit, a bounded
    least-squares problem min |J qd - twist|^2 + eps^2 |qd|^2, -v_max <= qd <= v_max is solved, which
    uses the arm's redundancy (null space) to stay within limits.
    """
    q = arm.check_q(q)
    twist = np.asarray(twist, dtype=float)
    if twist.shape != (6,) or not np.isfinite(twist).all():
        raise RobotModelError(f"twist must be 6 finite values [v; w], got {twist.tolist()}")
    J = arm.jacobian(q)
    vmax = arm.limits.v_max
    tol = rel_tol * max(1.0, float(np.linalg.norm(twist)))
    qd = np.linalg.lstsq(J, twist, rcond=None)[0]
    if np.any(np.abs(qd) > vmax):
        from scipy.optimize import lsq_linear

        eps = 1e-6
        A = np.vstack([J, eps * np.eye(arm.nq)])
        b = np.concatenate([twist, np.zeros(arm.nq)])
        qd = np.clip(lsq_linear(A, b, bounds=(-vmax, vmax), method="bvls", tol=1e-12).x, -vmax, vmax)
    residual = float(np.linalg.norm(J @ qd - twist))
    problems = []
    v, w = np.linalg.norm(twist[:3]), np.linalg.norm(twist[3:])
    if v > arm.ee_v_max:
        problems.append(f"|v| = {v:.3f} m/s exceeds the tool speed limit {arm.ee_v_max} m/s")
    if w > arm.ee_w_max:
        problems.append(f"|w| = {w:.3f} rad/s exceeds the tool angular speed limit {arm.ee_w_max} rad/s")
    if residual > tol:
        problems.append(f"no joint velocity within the limits produces this twist (residual {residual:.3g}; "
                        "joint velocity limits or a singular configuration)")
    return TwistSolution(qd=qd, achievable=not problems, residual=residual, message="; ".join(problems))
