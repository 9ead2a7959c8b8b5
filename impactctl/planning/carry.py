"""Dual-arm carry planning: moving an object held by several arms without breaking the grasp.

A joint-space interpolation of two arms that hold one rigid object would change the tools' relative pose
(and crush or drop the object), so a carry is planned in the *object's* task space and mapped to the
joints:

1. The object's 6-D motion x = [p; φ] (position [m] and rotation vector φ [rad] of R0ᵀ R(t), i.e.
   R(t) = R0 Exp(φ(t))) is one synchronised DIMIT steer (:func:`impactctl.steering.dimit.steer`) from
   the start state to the goal state. Boundary rates: φ̇ = Jr(φ)⁻¹ Rᵀ ω (Jr = right Jacobian of Exp).
2. At samples every ``dt`` the tool poses T_tool = T_obj · (tool_T_object)⁻¹ and twists
   (v_tool = v + ω × (p_tool - p)) are mapped to joints by IK warm-started from the previous sample and
   by :meth:`Arm.joint_velocity_for_twist`.
3. The joint trajectory is the piecewise cubic Hermite interpolant of those (q, q̇) samples, checked
   against the joint position, velocity and acceleration limits (exactly, per cubic piece). When it
   breaks a velocity/acceleration limit (or a sample's twist needs joint velocities beyond the limits),
   every Cartesian limit is halved and the carry re-planned (up to ``max_retries`` times).

The relative tool poses are exact at the samples (IK to 1e-9) and within the interpolation error between
them (O(dt^4) for a smooth motion).

4. With the arms' ``loads`` (their shares of the object and the pads' squeeze,
   :func:`impactctl.planning.torque.held_loads`), a carry within the joint limits is checked against the torque
   budget at every 1 ms sample (:func:`~impactctl.planning.torque.torque_excess`); one over it is planned again
   with every Cartesian limit scaled by the excess's acceleration scale (up to ``TORQUE_REPLANS`` times, to
   ``MIN_SCALE`` of the limits at most: the inertial torques shrink, gravity and the squeeze do not), and the
   carry kept reports the excess left
   (``CarryResult.torque``) for the caller to judge.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from impactctl.errors import PlanningError, UnreachableTarget
from impactctl.planning.torque import MIN_SCALE, HeldLoad, TorqueExcess, torque_excess
from impactctl.planning.validity import CollisionModel, require_clear
from impactctl.robot.ik import min_norm_step, solve_small, twist_within_limits
from impactctl.spatial import exp3, inverse, log3, matrix_to_se3, right_jacobian, se3_to_matrix, transform
from impactctl.steering import dimit
from impactctl.steering.trajectory import Segment, Trajectory
from impactctl.types import JointLimits, JointState

if TYPE_CHECKING:
    from impactctl.robot.cell import Cell
    from impactctl.robot.model import Arm

_WORLD_ALIGNED = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
#: Largest joint step between two samples before the IK branch is considered to have jumped [rad].
MAX_JOINT_STEP = 0.25
#: Tolerance on the start grasp consistency FK(q0) · tool_T_object = T_obj0 [m].
GRASP_TOL = 1e-4
#: A carry over the torque budget is planned again slower at most this often (step 4 of the module doc).
TORQUE_REPLANS = 3


@dataclass(frozen=True)
class CarryLimits:
    """Cartesian limits of the carried object's motion (norms; the tool is bounded at 1.7 m/s, 2.5 rad/s).

    The accelerations are chosen here: 3 m/s² and 8 rad/s² keep the Panda's joint accelerations within
    limits for the carries of the built-in tasks, and a 0.5 kg parcel's inertial load (1.5 N) well below
    a 20 N squeeze.

    Attributes:
        v_max: Linear speed [m/s]. w_max: angular speed [rad/s].
        a_lin: Linear acceleration [m/s^2]. a_ang: angular acceleration [rad/s^2].
    """

    v_max: float = 1.7
    w_max: float = 2.5
    a_lin: float = 3.0
    a_ang: float = 8.0

    def scaled(self, k: float) -> CarryLimits:
        """Every limit times k (the steer still admits the boundary velocities, see ``_steer_object``)."""
        return CarryLimits(k * self.v_max, k * self.w_max, k * self.a_lin, k * self.a_ang)


@dataclass(frozen=True)
class ObjectTarget:
    """A goal state of the carried object: world pose (4x4) and twist [v (m/s); w (rad/s)] at its CoM."""

    pose: np.ndarray
    twist: np.ndarray

    @staticmethod
    def of(value: Any) -> ObjectTarget:
        """From an ObjectTarget, a dict ``{"pose": 4x4, "twist": 6}``, an ObjectState, or a 4x4 (at rest)."""
        if isinstance(value, ObjectTarget):
            return value
        if isinstance(value, dict):
            pose, twist = value.get("pose"), value.get("twist", np.zeros(6))
        elif hasattr(value, "pose") and hasattr(value.pose, "as_matrix"):
            pose, twist = value.pose.as_matrix(), getattr(value, "twist", np.zeros(6))
        else:
            pose, twist = value, np.zeros(6)
        pose = np.asarray(pose, float)
        twist = np.asarray(twist, float).reshape(-1)
        if pose.shape != (4, 4) or twist.shape != (6,) or not (np.isfinite(pose).all() and np.isfinite(twist).all()):
            raise PlanningError(f"carry target must be a finite 4x4 pose and a 6-vector twist, got shapes "
                                f"{pose.shape}, {twist.shape}")
        return ObjectTarget(pose, twist)


@dataclass(frozen=True)
class CarryResult:
    """A planned carry.

    Attributes:
        trajectory: Joint trajectory over the stacked DoF of ``arms`` (cubic Hermite pieces).
        arms: Arm order of the stacking.
        duration: [s]. lower_bound_s: the object-space minimum time under ``limits`` [s].
        times: Sample times [s]; q_samples: (N, dof) joint samples; object_poses: (N, 4, 4).
        max_velocity_ratio, max_acceleration_ratio: max over joints of |q̇|/v_max and |q̈|/a_max.
        max_speed, max_angular_speed: of the object [m/s], [rad/s] at the samples.
        limits: The Cartesian limits finally used.
        note: Why the last attempt broke a joint limit (empty when it did not).
        torque: The worst sample over the torque budget with the ``loads`` :func:`carry` was given (None: within
            it, or not checked).
    """

    trajectory: Trajectory
    arms: tuple[str, ...]
    duration: float
    lower_bound_s: float
    times: np.ndarray
    q_samples: np.ndarray
    object_poses: np.ndarray
    max_velocity_ratio: float
    max_acceleration_ratio: float
    max_speed: float
    max_angular_speed: float
    limits: CarryLimits
    note: str = ""
    torque: TorqueExcess | None = None


#: One arm's samples along a carry: (q, q̇, |q̇|/q̇_max ratio) per sample time.
FollowPath = list[tuple[np.ndarray, np.ndarray, float]]


@dataclass(frozen=True)
class FollowMemo:
    """The arms' followed samples of the carries planned so far, by everything they depend on (the arm, its
    start state and grasp, the object's start and goal states, the Cartesian limits and the sample spacing):
    a skill that checks several candidate carries of one object (the grab's lift from each contact pair)
    follows an arm's path once per distinct start and grasp instead of once per carry. Only paths followed
    without the global IK fallback are kept (it draws from the generator): a path replayed from the memo is the
    path :func:`carry` would follow again, and the generator is where it would be, bit for bit."""

    paths: dict[tuple, FollowPath] = field(default_factory=dict)
    #: The object's sampled motions by (start pose, start twist, goal pose, goal twist, limits, spacing): every
    #: candidate carry of one lift samples the same object motion (:class:`ObjectMotion`).
    motions: dict[tuple, ObjectMotion] = field(default_factory=dict)


@dataclass(frozen=True)
class ObjectMotion:
    """The object's motion along a carry, sampled: what :func:`carry` follows with every arm, the same for
    every grasp.

    Attributes:
        duration: The object-space minimum time [s] (of the double-integrator steer in (p, φ)).
        times: Sample times [s], from 0 to ``duration``.
        poses: Per sample, the object pose (4x4); the last one is the goal pose exactly.
        linear, angular: Per sample, the object's linear [m/s] and angular [rad/s] velocity (world frame).
        speeds, angular_speeds: Their norms per sample.
    """

    duration: float
    times: np.ndarray
    poses: tuple[np.ndarray, ...]
    linear: tuple[np.ndarray, ...]
    angular: tuple[np.ndarray, ...]
    speeds: tuple[float, ...]
    angular_speeds: tuple[float, ...]


def object_motion(T0: np.ndarray, tw0: np.ndarray, target: ObjectTarget, lim: CarryLimits,
                  dt: float) -> ObjectMotion:
    """The object's motion from pose ``T0`` with twist ``tw0`` to ``target`` under ``lim``, sampled every
    ``dt`` [s] at most: the minimum-time steer in (p, φ) with R = R0 exp(φ), ω = R J_r(φ) φ̇."""
    seg, R0 = _steer_object(T0, tw0, target.pose, target.twist, lim)
    T = seg.duration
    n = max(int(np.ceil(T / dt)), 2)
    times = np.linspace(0.0, T, n + 1)
    X, XD, _ = seg.at_time(times)
    poses, linear, angular = [], [], []
    for k in range(len(times)):
        p, phi, v, phid = X[k, :3], X[k, 3:], XD[k, :3], XD[k, 3:]
        R = R0 @ exp3(phi)
        w = R @ (right_jacobian(phi) @ phid)
        if k == len(times) - 1:  # land exactly on the goal
            R, p, v, w = target.pose[:3, :3], target.pose[:3, 3], target.twist[:3], target.twist[3:]
        poses.append(transform(R, p))
        linear.append(v)
        angular.append(w)
    return ObjectMotion(T, times, tuple(poses), tuple(linear), tuple(angular),
                        tuple(float(np.linalg.norm(v)) for v in linear),
                        tuple(float(np.linalg.norm(w)) for w in angular))


def _object_twist(cell: Cell, arms: Sequence[str], grasps: dict[str, np.ndarray], state: JointState,
                  T_obj: np.ndarray) -> np.ndarray:
    """Object twist from the arms' joint state (must agree between arms for a rigid grasp)."""
    twists = []
    for arm, qa, qda in zip(arms, *(_split(cell, arms, x) for x in (state.q, state.qd)), strict=True):
        A = cell.arms[arm]
        tw = A.twist(qa, qda)
        p_tool = A.fk(qa).translation
        twists.append(np.concatenate([tw[:3] + np.cross(tw[3:], T_obj[:3, 3] - p_tool), tw[3:]]))
    for arm, tw in zip(arms[1:], twists[1:], strict=True):
        if np.abs(tw - twists[0]).max() > 1e-3 * (1.0 + np.abs(twists[0]).max()):
            raise PlanningError(f"the arms' start velocities move the held object differently ({arms[0]}: "
                                f"{np.round(twists[0], 4).tolist()}, {arm}: {np.round(tw, 4).tolist()})",
                                hint="a dual-arm carry must start from a rigid grasp")
    return twists[0]


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b of two 3-vectors (``np.cross``'s formula without its per-call overhead, on Python floats: the same
    IEEE products and differences as on numpy scalars, a third of the cost)."""
    (a0, a1, a2), (b0, b1, b2) = a.tolist(), b.tolist()
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def _split(cell: Cell, arms: Sequence[str], x: Any) -> list[np.ndarray]:
    sizes = np.cumsum([cell.arms[a].nq for a in arms])[:-1]
    return np.split(np.asarray(x, float), sizes)


def _steer_object(T0: np.ndarray, tw0: np.ndarray, T1: np.ndarray, tw1: np.ndarray,
                  lim: CarryLimits) -> tuple[Segment, np.ndarray]:
    R0, R1 = T0[:3, :3], T1[:3, :3]
    phi1 = log3(R0.T @ R1)
    x0 = np.concatenate([T0[:3, 3], np.zeros(3)])
    x1 = np.concatenate([T1[:3, 3], phi1])
    xd0 = np.concatenate([tw0[:3], R0.T @ tw0[3:]])  # Jr(0) = I
    xd1 = np.concatenate([tw1[:3], np.linalg.solve(right_jacobian(phi1), R1.T @ tw1[3:])])
    # Per-axis bounds: the norm bound / sqrt(3) (so the norm holds), widened to the boundary rates.
    k = 1.0 / np.sqrt(3.0)
    vmax = np.array([lim.v_max * k] * 3 + [lim.w_max * k] * 3)
    vmax = np.maximum(vmax, np.abs(np.concatenate([xd0, xd1]).reshape(2, 6)).max(axis=0) * (1 + 1e-9))
    amax = np.array([lim.a_lin * k] * 3 + [lim.a_ang * k] * 3)
    lo = np.minimum(x0, x1) - 100.0
    hi = np.maximum(x0, x1) + 100.0
    seg = dimit.steer(JointState(x0, xd0), JointState(x1, xd1), JointLimits(lo, hi, vmax, amax),
                      check_position_limits=False)
    if seg is None:
        raise PlanningError("no object-space steer between the carry's start and goal states")
    return seg, R0


def hermite(times: np.ndarray, Q: np.ndarray, QD: np.ndarray) -> Segment:
    h = np.diff(times)[:, None]
    q0, q1, v0, v1 = Q[:-1], Q[1:], QD[:-1], QD[1:]
    """The piecewise cubic Hermite interpolant of the samples (q, q̇) at ``times`` [s]."""
    dq = q1 - q0
    c2 = (3.0 * dq / h - 2.0 * v0 - v1) / h
    c3 = (-2.0 * dq / h + v0 + v1) / (h * h)
    # order=2: q and q̇ are continuous at the knots (q̈ is not).
    return Segment(times - times[0], np.stack([q0, v0, c2, c3], axis=-1), order=2)


def position_limit_excess(seg: Segment, limits: JointLimits, tol: float = 1e-9) -> int | None:
    """The joint whose exact position extremum over ``seg`` leaves ``limits`` the most (by more than ``tol``
    [rad]), or None: the position check of a carry or run-up Hermite segment."""
    lo, hi = seg.position_extrema()
    over = np.maximum(limits.q_min - lo, hi - limits.q_max)
    return int(np.argmax(over)) if np.any(over > tol) else None


def limit_ratios(seg: Segment, limits: JointLimits) -> tuple[float, float]:
    """Exact max |q̇|/v_max and |q̈|/a_max over the cubic pieces."""
    h = np.diff(seg.breaks)[:, None]
    c1, c2, c3 = seg.coeffs[..., 1], seg.coeffs[..., 2], seg.coeffs[..., 3]
    acc = np.maximum(np.abs(2 * c2), np.abs(2 * c2 + 6 * c3 * h))
    vel = np.maximum(np.abs(c1), np.abs(c1 + 2 * c2 * h + 3 * c3 * h * h))
    with np.errstate(divide="ignore", invalid="ignore"):
        ts = np.where(c3 != 0, -c2 / (3 * c3), -1.0)
    inside = (ts > 0) & (ts < h)
    vel = np.where(inside, np.maximum(vel, np.abs(c1 + 2 * c2 * ts + 3 * c3 * ts * ts)), vel)
    return float((vel / limits.v_max).max()), float((acc / limits.a_max).max())


def carry(cell: Cell, arms: Sequence[str], grasps: dict, start: JointState, start_object: Any, goal: Any, *,
          limits: CarryLimits | None = None, rng: np.random.Generator, dt: float = 0.01,
          max_retries: int = 4, checker: CollisionModel | None = None, memo: FollowMemo | None = None,
          loads: Sequence[HeldLoad] | None = None) -> CarryResult:
    """Plan a carry of an object held by ``arms`` from the current state to ``goal``.

    Args:
        cell: The robot cell. arms: Arm names in stacking order.
        grasps: Per arm, the object pose in its tool frame ``tool_T_object`` (4x4).
        start: The arms' stacked joint state (the object's start twist follows from it).
        start_object: The object's start pose: an ObjectState, a 4x4, or an :class:`ObjectTarget`.
        goal: Object goal (anything :meth:`ObjectTarget.of` accepts): pose and twist.
        limits: Cartesian limits (default :class:`CarryLimits`). rng: IK restarts.
        dt: Sample spacing [s]. max_retries: Times the Cartesian accelerations may be halved.
        checker: The leg's collision model (:mod:`impactctl.planning.world_model`): the carry is checked at
            the tracker's rate like every other leg (:func:`impactctl.planning.validity.leg_collision`).
        memo: Arms' paths of earlier carries to replay (:class:`FollowMemo`; the same result either way).
        loads: What the arms hold (:func:`impactctl.planning.torque.held_loads`): the carry is checked against
            the torque budget and planned slower when over it (module doc, step 4); None: not checked.

    Raises:
        UnreachableTarget: IK fails or jumps branch along the carry (the object leaves the arms' workspace).
        PlanningError: Joint limits cannot be met, the start state is not a rigid grasp, or the carry
            collides (the message names what with what, and when).
    """
    arms = tuple(arms)
    if not isinstance(rng, np.random.Generator):
        raise PlanningError("rng must be a numpy.random.Generator")
    if not (np.isfinite(dt) and dt > 0):
        raise PlanningError(f"dt = {dt} must be > 0 [s]")
    missing = [a for a in arms if a not in grasps]
    if missing:
        raise PlanningError(f"no grasp (tool_T_object) for arm(s) {missing}")
    lim = limits or CarryLimits()
    for name in ("v_max", "w_max", "a_lin", "a_ang"):
        v = getattr(lim, name)
        if not (np.isfinite(v) and v > 0):
            raise PlanningError(f"carry limit {name} = {v} must be > 0")
    T0 = ObjectTarget.of(start_object).pose
    target = ObjectTarget.of(goal)
    q_start = _split(cell, arms, start.q)
    G = {a: np.asarray(grasps[a], float) for a in arms}
    for a, qa in zip(arms, q_start, strict=True):
        err = np.linalg.norm(se3_to_matrix(cell.arms[a].fk(qa)) @ G[a] - T0, axis=0)[3]
        if not err <= GRASP_TOL:
            raise PlanningError(f"arm {a}: FK(q) · tool_T_object is {err:.3g} m from the object's start pose",
                                hint="the grasp offsets must be those of the current joint state")
    tw0 = _object_twist(cell, arms, G, start, T0)
    jl = cell.limits(list(arms))
    last = None
    for _ in range(max_retries + 1):
        res = _carry_once(cell, arms, G, q_start, start, T0, tw0, target, lim, jl, rng, dt, memo)
        if res.max_velocity_ratio <= 1.0 + 1e-9 and res.max_acceleration_ratio <= 1.0 + 1e-9:
            if loads is not None:
                res = _within_torque(res, cell, arms, G, q_start, start, T0, tw0, target, jl, rng, dt, memo, loads)
            if checker is not None:
                require_clear(res.trajectory, checker, f"the carry of {', '.join(arms)}",
                              hint="move the obstacle named, or carry the object elsewhere")
            return res
        last = res
        lim = lim.scaled(0.5)
    assert last is not None  # the loop ran at least once
    raise PlanningError(f"the carry of arms {', '.join(arms)} exceeds the joint limits (velocity x"
                        f"{last.max_velocity_ratio:.2f}, acceleration x{last.max_acceleration_ratio:.2f}) even with "
                        f"the Cartesian limits down to {last.limits.v_max:.3g} m/s, {last.limits.a_lin:.3g} m/s^2"
                        + (f"; {last.note}" if last.note else ""),
                        hint="carry a shorter distance or ask for a lower goal velocity")


def _within_torque(res: CarryResult, cell: Cell, arms: tuple[str, ...], G: dict[str, np.ndarray],
                   q_start: list[np.ndarray], start: JointState, T0: np.ndarray, tw0: np.ndarray,
                   target: ObjectTarget, jl: JointLimits, rng: np.random.Generator, dt: float,
                   memo: FollowMemo | None, loads: Sequence[HeldLoad]) -> CarryResult:
    """Step 4 of the module doc: ``res`` when within the torque budget, else the carry planned again with the
    Cartesian limits scaled by the excess's acceleration scale (5 % more room, at most 0.95 a time, never below
    ``MIN_SCALE`` of ``res``'s limits in all) until it is within it or ``TORQUE_REPLANS`` re-plans are spent; the
    carry kept carries its excess (``torque``)."""
    robots = [cell.arms[a] for a in arms]
    excess = torque_excess(robots, res.trajectory, loads)
    base, total = res.limits, 1.0
    for _ in range(TORQUE_REPLANS):
        if excess is None or excess.scale <= 0.0 or total <= MIN_SCALE:
            break  # within the budget, not even holding still fits, or as slow as it gets
        total = max(total * min(0.95 * excess.scale, 0.95), MIN_SCALE)
        slower = _carry_once(cell, arms, G, q_start, start, T0, tw0, target, base.scaled(total), jl, rng, dt, memo)
        if slower.max_velocity_ratio > 1.0 + 1e-9 or slower.max_acceleration_ratio > 1.0 + 1e-9:
            break
        res, excess = slower, torque_excess(robots, slower.trajectory, loads)
    return res if excess is None else replace(res, torque=excess)


def follow_arm(arm: Arm, name: str, T_tool: np.ndarray, twist: np.ndarray, q_prev: np.ndarray, qd_prev: np.ndarray,
               dt: float, t: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, float]:
    """One sample of an arm following a held object: (q, q̇, |q̇|/q̇_max ratio) for tool pose ``T_tool`` and
    twist ``twist`` [v; w], on the IK branch of the previous sample (``dt`` [s] earlier).

    The common case costs two or three kinematics passes: :func:`_follow_ik` converges from the predictor
    and hands back the Jacobian at the solution, from which the joint velocity is the minimum-norm solution
    (:func:`impactctl.robot.ik.twist_within_limits`). Only when that breaks a limit does the bounded
    least-squares solve (:meth:`Arm.joint_velocity_for_twist`) run, and only when the Newton iteration
    fails the global IK (:meth:`Arm.ik`, seeded at the previous sample).

    The ratio exceeds 1 when no joint velocity within the limits gives the twist here (the caller slows down).

    Raises:
        UnreachableTarget: No IK solution near the previous sample, or only on another branch.
    """
    q, qd, ratio, _ = _follow(arm, name, T_tool, twist, q_prev, qd_prev, dt, t, rng)
    return q, qd, ratio


def _follow(arm: Arm, name: str, T_tool: np.ndarray, twist: np.ndarray, q_prev: np.ndarray, qd_prev: np.ndarray,
            dt: float, t: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, float, bool]:
    """:func:`follow_arm`, and whether the sample was found without the global IK (without drawing from
    ``rng``)."""
    local = _follow_ik(arm, T_tool, q_prev, qd_prev, dt)
    J = None
    if local is not None:
        q, J = local
        sols = [q]
    else:
        sols = arm.ik(matrix_to_se3(T_tool), rng, n_solutions=1, max_restarts=2, q_seed=q_prev)
    if not sols or np.abs(sols[0] - q_prev).max() > MAX_JOINT_STEP:
        raise UnreachableTarget(f"arm {name} cannot follow the carried object at t = {t:.3f} s (tool at "
                                f"{np.round(T_tool[:3, 3], 3).tolist()}): "
                                + ("no IK solution" if not sols else "the IK branch jumps"))
    q = sols[0]
    qd = None if J is None else twist_within_limits(arm, J, twist)
    if qd is not None:
        return q, qd, float(np.max(np.abs(qd) / arm.limits.v_max)), True
    sol = arm.joint_velocity_for_twist(q, twist)
    ratio = float(np.max(np.abs(sol.qd) / arm.limits.v_max))
    if not sol.achievable:  # too fast for the joint velocity limits here (or singular)
        qd_free = np.linalg.lstsq(arm.jacobian(q), twist, rcond=None)[0]
        ratio = max(float(np.max(np.abs(qd_free) / arm.limits.v_max)), 1.0 + 1e-6)
    return q, sol.qd, ratio, local is not None


def _follow_ik(arm: Arm, T_des: np.ndarray, q_prev: np.ndarray, qd_prev: np.ndarray, dt: float,
               tol: float = 1e-10, max_iter: int = 30) -> tuple[np.ndarray, np.ndarray] | None:
    """Tool pose ``T_des`` reached from the previous sample of a carry, on the same IK branch:
    (q, world-aligned Jacobian at q).

    Predictor ``q_prev + dt qd_prev`` (first order in dt: the pose error it leaves is O(dt²)), then
    unclipped Gauss-Newton with minimum-norm steps (:func:`impactctl.robot.ik.min_norm_step`) on the
    world-aligned pose error [p_des - p; log(R_des R^T)], each iterate's pose and Jacobian from one
    kinematics pass (``computeJointJacobians``, no copies); the convergence is quadratic, so two or three passes
    reach ``tol``. The limits are checked on the converged configuration (projecting every iterate onto the
    limits, as the global IK does, stalls next to a limit that the solution itself respects). None when it
    does not converge, or converges outside.
    """
    p_des, R_des = T_des[:3, 3], T_des[:3, :3]
    q = q_prev + dt * qd_prev
    model, data, fid = arm.model, arm.data, arm.tool_frame_id
    e = np.empty(6)
    tol2 = tol * tol
    for _ in range(max_iter):
        # one kinematics pass, the pose read in place (copies of it cost a third of a sample)
        pin.computeJointJacobians(model, data, q)
        M = pin.updateFramePlacement(model, data, fid)
        J = pin.getFrameJacobian(model, data, fid, _WORLD_ALIGNED)
        e[:3] = p_des - M.translation
        e[3:] = pin.log3(R_des.dot(M.rotation.T))
        if e.dot(e) < tol2:
            break
        try:  # the minimum-norm step Jᵀ (J Jᵀ)⁻¹ e (min_norm_step, its products without @'s dispatch)
            q = q + J.T.dot(solve_small(J.dot(J.T), e))
        except np.linalg.LinAlgError:  # J Jᵀ singular: the least-squares step
            q = q + min_norm_step(J, e)
    else:
        return None
    if (q < arm.limits.q_min).any() or (q > arm.limits.q_max).any():
        return None
    return q, J


def _carry_once(cell: Cell, arms: tuple[str, ...], G: dict[str, np.ndarray], q_start: list[np.ndarray],
                start: JointState, T0: np.ndarray, tw0: np.ndarray, target: ObjectTarget, lim: CarryLimits,
                jl: JointLimits, rng: np.random.Generator, dt: float, memo: FollowMemo | None = None) -> CarryResult:
    motion_key = (T0.tobytes(), tw0.tobytes(), target.pose.tobytes(), target.twist.tobytes(), lim, float(dt))
    om = None if memo is None else memo.motions.get(motion_key)
    if om is None:
        om = object_motion(T0, tw0, target, lim, dt)
        if memo is not None:
            memo.motions[motion_key] = om
    T = om.duration
    if T <= 1e-9:  # already there (e.g. lift_height = 0): hold the start state
        q0 = np.concatenate(q_start)
        return CarryResult(Trajectory((Segment.constant(q0, start.qd),)), arms, 0.0, 0.0, np.zeros(1), q0[None],
                           T0[None], float(np.max(np.abs(start.qd) / jl.v_max)), 0.0, 0.0, 0.0, lim)
    times = om.times
    Qs, QDs = [], []
    q_prev = list(q_start)
    qd_prev = [s.qd for s in start.split([cell.arms[a].nq for a in arms])]
    over, why = 0.0, ""
    object_T_tool = {a: inverse(G[a]) for a in arms}  # constant along the carry
    # each arm's path depends on its start state and grasp and on the object's motion only
    keys = [(a, q_prev[i].tobytes(), qd_prev[i].tobytes(), G[a].tobytes(), *motion_key) for i, a in enumerate(arms)]
    replay = [None if memo is None else memo.paths.get(key) for key in keys]
    record: list[FollowPath | None] = [[] if path is None and memo is not None else None for path in replay]
    poses = om.poses
    for k, t in enumerate(times):
        T_obj, v, w = poses[k], om.linear[k], om.angular[k]
        p = T_obj[:3, 3]
        q_row, qd_row = [], []
        for i, a in enumerate(arms):
            path = replay[i]
            if path is not None:  # followed before: the same samples
                q, qd, ratio = path[k]
            else:
                A = cell.arms[a]
                T_tool = T_obj @ object_T_tool[a]
                tw = np.concatenate([v + _cross(w, T_tool[:3, 3] - p), w])
                if k == 0:
                    q, qd, ratio = q_start[i].copy(), A.joint_velocity_for_twist(q_start[i], tw).qd, 0.0
                else:
                    try:
                        q, qd, ratio, local = _follow(A, a, T_tool, tw, q_prev[i], qd_prev[i],
                                                      times[k] - times[k - 1], float(t), rng)
                    except UnreachableTarget as err:
                        err.closest = poses[k - 1][:3, 3].tolist()
                        raise
                    if not local:
                        record[i] = None  # drew from the generator: not replayable
            rec = record[i]
            if rec is not None:
                rec.append((q, qd, ratio))
            if ratio > 1.0:
                over = max(over, ratio)
                why = f"arm {a} at t = {t:.3f} s: too fast for its joint velocity limits"
            q_prev[i] = q
            qd_prev[i] = qd
            q_row.append(q)
            qd_row.append(qd)
        Qs.append(np.concatenate(q_row))
        QDs.append(np.concatenate(qd_row))
    if memo is not None:
        memo.paths.update((key, rec) for key, rec in zip(keys, record, strict=True) if rec is not None)
    Q, QD = np.array(Qs), np.array(QDs)
    QD[0] = start.qd  # the trajectory must continue exactly from the arms' state
    hseg = hermite(times, Q, QD)
    if (j := position_limit_excess(hseg, jl)) is not None:
        raise PlanningError(f"the carry leaves the position limits of {jl.names[j] if jl.names else j}")
    vr, ar = limit_ratios(hseg, jl)
    return CarryResult(Trajectory((hseg,)), arms, T, T, times, Q, np.array(poses), max(vr, over), ar,
                       max(om.speeds), max(om.angular_speeds), lim, why)


__all__ = ["TORQUE_REPLANS", "CarryLimits", "CarryResult", "FollowMemo", "ObjectMotion", "ObjectTarget", "carry",
           "follow_arm", "hermite", "limit_ratios", "object_motion", "position_limit_excess"]
