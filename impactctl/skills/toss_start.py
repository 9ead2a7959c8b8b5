"""Closed-form initial guesses of the toss release solve (paper eq. 9 run backwards, eq. 12's optimum).

A desired landing (target p_d, velocity v_d) fixes the whole ballistic arc: released τ seconds before
landing, the CoM is at and moves with

    p_0(τ) = p_d - v_d τ - ½ g τ² e_z,    v_0(τ) = v_d + g τ e_z                                  (eq. 9)

so every release on that arc zeroes both terms of eq. 12's weighted objective. A start is one point of
the arc: the CoM placed at p_0(τ) by a position-only IK of the CoM point (the tool orientation is free,
so a 7-joint arm has four spare degrees of freedom), and a joint velocity moving the CoM with v_0(τ)
inside the NLP's joint velocity and braking-room bounds (a bounded least-squares problem that also keeps
|q̇|/q̇_max and the tool's angular speed small). Starts that already satisfy the NLP's bounds
converge in a handful of IPOPT iterations; the others are still good guesses.

The default throw has no desired landing velocity: :func:`throw_velocities` picks landing velocities
that meet its criterion (descent angle and speed, from the arm towards the target) and the arcs of
those are used the same way.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from impactctl.skills.ballistics import G
from impactctl.spatial import skew
from impactctl.types import JointState

if TYPE_CHECKING:
    from impactctl.robot.model import Arm
    from impactctl.skills.toss_nlp import ThrowCriterion

__all__ = ["ArcStart", "arc_starts", "facing_seeds", "motion_time", "robust_fan", "throw_velocities", "tool_reach",
           "two_arm_arc_starts"]

TAU_GRID = np.linspace(0.12, 1.2, 28)  # [s] release times before landing considered on the arc
TAU_SPACING = 0.05 # [s] starts on one arc are at least this far apart in τ (distinct releases)
IK_MARGIN = 0.05  # [rad] the IK keeps this far inside the joint position limits
IK_ITERATIONS = 40
IK_TOL_M = 1e-9  # [m] CoM position accuracy of the start's IK (a closed-form candidate lands this close)
ARC_VELOCITY_TOL = 1e-9  # [m/s] a feasible start moves the CoM with v_0(τ) to this accuracy
VELOCITY_ROW_WEIGHT = 1e5  # weight of the CoM velocity rows of the start's joint velocity problem
ANGULAR_ROW_WEIGHT = 3.0  # weight of the tool angular speed rows (relative to the joint speed rows)
BRANCH_TOL = 0.05  # [rad] IK solutions of one arc point closer than this are one branch
REACH_M = 0.9  # [m] the arc point must lie this close to the shoulder (a Panda's reach without the wrist)
SHOULDER_M = 0.333  # [m] shoulder height above the arm's base


@dataclass(frozen=True)
class ArcStart:
    """One closed-form start: the stacked x0 = [q, q̇], its time before landing and whether it is feasible:
    on the arc (the CoM velocity is v_0(τ)) and inside the NLP's bounds (then IPOPT converges from it in a
    few iterations). An infeasible start is the nearest within the joint bounds: off the arc's velocity."""

    x0: np.ndarray
    tau_s: float
    feasible: bool
    velocity_error: float = 0.0  # [m/s] |v_CoM - v_0(τ)|; inf when outside the NLP's bounds


def tool_reach(arm: Arm) -> tuple[np.ndarray, float] | None:
    """A sphere (centre [m], radius [m]) the tool point never leaves, whatever the configuration: centred
    on the origin of the chain's first joint (fixed in the world for a revolute joint), its radius the sum
    of the lengths of the chain's later joint placements and of the tool frame's offset (the triangle
    inequality along the chain). A pose outside it has no IK solution. None when a joint of the tool's chain
    is not revolute (its origin would move)."""
    model = arm.model
    frame = model.frames[arm.tool_frame_id]
    chain = []
    j = int(frame.parentJoint)
    while j > 0:
        chain.append(j)
        j = int(model.parents[j])
    if not chain or any(not model.joints[j].shortname().startswith("JointModelR") for j in chain):  # revolute
        return None
    first = chain[-1]
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    radius = sum(float(np.linalg.norm(model.jointPlacements[j].translation)) for j in chain[:-1])
    return np.array(data.oMi[first].translation), radius + float(np.linalg.norm(frame.placement.translation))


def _point_ik(arm: Arm, r_tool: np.ndarray, p_want: np.ndarray, q0: np.ndarray) -> np.ndarray | None:
    """Damped least squares placing the point ``r_tool`` (tool frame) at ``p_want`` [m]; None if it fails."""
    lo, hi = arm.limits.q_min + IK_MARGIN, arm.limits.q_max - IK_MARGIN
    q = np.clip(q0, lo, hi)
    for _ in range(IK_ITERATIONS):
        M = arm.fk(q)
        lever = M.rotation @ r_tool
        e = p_want - (M.translation + lever)
        if float(e @ e) < IK_TOL_M**2:
            return q
        J = arm.jacobian(q)
        A = J[:3] - skew(lever) @ J[3:]  # d(p_tool + lever)/dq: v + w x lever
        dq = A.T @ np.linalg.solve(A @ A.T + 1e-4 * np.eye(3), e)
        step = float(np.abs(dq).max())
        if step > 0.4:
            dq *= 0.4 / step
        q = np.clip(q + dq, lo, hi)
    return None


def _release_velocity(arm: Arm, q: np.ndarray, r_tool: np.ndarray, v_com: np.ndarray, qd_fraction: float,
                      room_fraction: float, q_margin: float, qd_prefer: np.ndarray | None = None) -> np.ndarray:
    """The joint velocity giving the CoM the velocity ``v_com`` (module doc): a bounded least-squares problem,
    the CoM velocity rows weighted heavily, small |q̇_i| (weighted by ā / (q̈_max,i q̇_max,i): a joint that
    accelerates slowly makes the run-up and the braking long) and tool angular speed, and each |q̇_i| within
    the NLP's velocity bound and its braking room (|q̇_i| <= sqrt(2 a_r d_i), d_i the distance to the nearer
    position limit)."""
    from scipy.optimize import lsq_linear

    M = arm.fk(q)
    J = arm.jacobian(q)
    A = J[:3] - skew(M.rotation @ r_tool) @ J[3:]
    lim = arm.limits
    d = np.maximum(np.minimum(q - lim.q_min, lim.q_max - q) - q_margin, 0.0)
    bound = (1.0 - 1e-6) * np.minimum(qd_fraction * lim.v_max, np.sqrt(2.0 * room_fraction * lim.a_max * d))
    joint_rows = np.diag(np.mean(lim.a_max) / (lim.a_max * lim.v_max))  # slow-accelerating joints cost more
    rows = np.vstack([VELOCITY_ROW_WEIGHT * A, joint_rows, ANGULAR_ROW_WEIGHT * J[3:] / arm.ee_w_max])
    pref = np.zeros(q.size) if qd_prefer is None else joint_rows @ qd_prefer  # small |q̇ - q̇_prefer| instead
    rhs = np.concatenate([VELOCITY_ROW_WEIGHT * v_com, pref, np.zeros(3)])
    qd = np.linalg.lstsq(rows, rhs, rcond=None)[0]  # the bounds inactive: the same solution, 20x cheaper
    if np.any(np.abs(qd) > bound):
        qd = lsq_linear(rows, rhs, bounds=(-bound - 1e-12, bound + 1e-12), method="bvls").x
    return np.asarray(np.clip(qd, -bound, bound), dtype=float)


def _run_up_velocity(arm: Arm, q_now: np.ndarray, q: np.ndarray, room_fraction: float) -> np.ndarray:
    """The joint velocity at q of the quickest synchronised uniform acceleration from rest at ``q_now`` (at
    ``room_fraction`` of the limits): every joint covers its Δq_i in the same T = max_i sqrt(2 |Δq_i| / a_i)
    and arrives with 2 Δq_i / T."""
    dq = q - np.asarray(q_now, dtype=float)
    T = float(np.max(np.sqrt(2.0 * np.abs(dq) / (room_fraction * arm.limits.a_max))))
    return 2.0 * dq / max(T, 1e-6)


def _feasible(arm: Arm, q: np.ndarray, qd: np.ndarray, qd_fraction: float, room_fraction: float,
              q_margin: float) -> bool:
    """Whether (q, q̇) satisfies the one-arm NLP's bounds (toss_nlp: velocity, tool speed, braking room)."""
    lim = arm.limits
    if np.any(np.abs(qd) > qd_fraction * lim.v_max):
        return False
    room = qd * np.abs(qd) / (2.0 * room_fraction * lim.a_max)
    lo, hi = lim.q_min + q_margin, lim.q_max - q_margin
    if np.any(q + room < lo) or np.any(q + room > hi) or np.any(q - room < lo) or np.any(q - room > hi):
        return False
    tw = arm.jacobian(q) @ qd
    return bool(np.linalg.norm(tw[:3]) <= arm.ee_v_max and np.linalg.norm(tw[3:]) <= arm.ee_w_max)


def _arc_times(arm: Arm, target: np.ndarray, v_land: np.ndarray, lever_m: float, min_distance_m: float
               ) -> list[float]:
    """Release times τ whose arc point is within reach and whose CoM speed the tool can give it (at most
    v_max + ω_max |lever|), slowest release first, at least ``TAU_SPACING`` apart."""
    shoulder = np.asarray(arm.base.translation, dtype=float) + np.array([0.0, 0.0, SHOULDER_M])
    ok = []
    for tau in TAU_GRID:
        p0 = target - v_land * tau - np.array([0.0, 0.0, 0.5 * G * tau**2])
        v0 = v_land + np.array([0.0, 0.0, G * tau])
        speed = float(np.linalg.norm(v0))
        if speed > arm.ee_v_max + arm.ee_w_max * lever_m or np.linalg.norm(p0 - shoulder) > REACH_M + lever_m:
            continue
        if np.linalg.norm(p0[:2] - target[:2]) < min_distance_m:
            continue
        ok.append((speed, float(tau)))
    chosen: list[float] = []
    for _, tau in sorted(ok):
        if all(abs(tau - t) >= TAU_SPACING for t in chosen):
            chosen.append(tau)
    return chosen


def arc_starts(arm: Arm, seeds: Sequence[np.ndarray], tool_T_object: np.ndarray, target: npt.ArrayLike,
               v_land: npt.ArrayLike, qd_fraction: float, room_fraction: float, q_margin: float,
               min_distance_m: float = 0.0, every_branch: bool = False,
               run_up_from: np.ndarray | None = None) -> Iterator[ArcStart]:
    """Starts on the arc landing at ``target`` with ``v_land`` (module doc), slowest release first: the feasible
    ones as they are found, the others at the end (inside the bounds and nearest the arc's velocity first).
    A generator: the IK runs on demand.

    Args:
        seeds: Configurations the IK starts from (the arm's current one first), in turn until one gives a
            feasible start for a τ (distinct IK branches only).
        tool_T_object: Object (CoM) pose in the tool frame (4x4).
        qd_fraction, room_fraction, q_margin: The NLP's bounds (:mod:`toss_nlp`) the feasibility check uses.
        min_distance_m: The release lies at least this far (horizontally) from the target [m].
        every_branch: Every seed's distinct IK branch per τ (else one feasible start per τ).
        run_up_from: If given, a configuration at rest: each IK solution first gets the joint velocity pulled
            towards that of the quickest synchronised run-up from there (:func:`_run_up_velocity`), then the
            plain one.
    """
    target = np.asarray(target, dtype=float)
    v_land = np.asarray(v_land, dtype=float)
    r_tool = np.asarray(tool_T_object, dtype=float)[:3, 3]
    later: list[ArcStart] = []
    unique_seeds: list[np.ndarray] = []
    for q_seed in (np.asarray(q, dtype=float) for q in seeds):
        if all(np.abs(q_seed - u).max() > 1e-9 for u in unique_seeds):
            unique_seeds.append(q_seed)
    for tau in _arc_times(arm, target, v_land, float(np.linalg.norm(r_tool)), min_distance_m):
        p0 = target - v_land * tau - np.array([0.0, 0.0, 0.5 * G * tau**2])
        v0 = v_land + np.array([0.0, 0.0, G * tau])
        branches: list[np.ndarray] = []
        feasible_tau = False
        for q_seed in unique_seeds:
            if feasible_tau and not every_branch:
                break  # one feasible start per τ
            q = _point_ik(arm, r_tool, p0, q_seed)
            if q is None or any(np.abs(q - b).max() < BRANCH_TOL for b in branches):
                continue
            branches.append(q)
            M, J = arm.fk(q), arm.jacobian(q)
            A = J[:3] - skew(M.rotation @ r_tool) @ J[3:]
            prefs = [None] if run_up_from is None else [_run_up_velocity(arm, run_up_from, q, room_fraction), None]
            for prefer in prefs:
                qd = _release_velocity(arm, q, r_tool, v0, qd_fraction, room_fraction, q_margin, prefer)
                qd = qd + np.linalg.pinv(A) @ (v0 - A @ qd)  # the CoM velocity exactly (a tiny correction)
                miss = float(np.linalg.norm(A @ qd - v0))
                in_bounds = _feasible(arm, q, qd, qd_fraction, room_fraction, q_margin)
                start = ArcStart(np.concatenate([q, qd]), tau, in_bounds and miss <= ARC_VELOCITY_TOL,
                                 miss if in_bounds else np.inf)
                if start.feasible:
                    feasible_tau = True
                    yield start
                else:
                    later.append(start)
    yield from sorted(later, key=lambda s: s.velocity_error)  # inside the bounds and nearest the arc first


def facing_seeds(arm: Arm, configurations: Sequence[np.ndarray], target: npt.ArrayLike) -> list[np.ndarray]:
    """IK seeds of the arc starts: each configuration, then it turned about the arm's first (vertical) joint
    to face the target (clipped to the joint's limits)."""
    target = np.asarray(target, dtype=float)
    d = target[:2] - np.asarray(arm.base.translation, dtype=float)[:2]
    out = [np.asarray(q, dtype=float) for q in configurations]
    for q in configurations:
        turned = np.asarray(q, dtype=float).copy()
        turned[0] = np.clip(np.arctan2(d[1], d[0]), arm.limits.q_min[0] + IK_MARGIN, arm.limits.q_max[0] - IK_MARGIN)
        out.append(turned)
    return out


def motion_time(arm: Arm, q_now: np.ndarray, x0: np.ndarray) -> float:
    """A lower bound [s] of the arm's motion through the release x0 = [q, q̇] from rest at ``q_now``: the direct
    minimum-time leg into it (the planner's double-integrator steering,
    :func:`impactctl.steering.dimit.sync_time`, at the arm's limits) plus the braking to rest after it at
    ``BRAKE_FRACTION`` of the acceleration limits (:mod:`impactctl.planning.braking`)."""
    from impactctl.planning.braking import BRAKE_FRACTION
    from impactctl.steering.dimit import sync_time

    n = arm.nq
    q_now = np.asarray(q_now, dtype=float)
    run_up = sync_time(JointState(q_now, np.zeros(n)), JointState(x0[:n], x0[n:]), arm.limits)
    return run_up + float(np.max(np.abs(x0[n:]) / (BRAKE_FRACTION * arm.limits.a_max)))


def throw_velocities(arm: Arm, current_q: np.ndarray, target: npt.ArrayLike, throw: ThrowCriterion,
                     turns_deg: Sequence[float] = (0.0,)) -> list[np.ndarray]:
    """Landing velocities meeting the default throw's criterion, thrown away from the arm towards the target:
    horizontal speeds 1.0 and 1.5 m/s, descending 10 deg steeper than the criterion's angle (at least its speed).

    ``turns_deg``: the horizontal directions, turned about the vertical from the one from the tool to the
    target [deg], each with both speeds (the criterion does not depend on the direction, so the direction of
    the arcs is the direction of the releases the solve finds from them)."""
    target = np.asarray(target, dtype=float)
    d = target[:2] - np.asarray(arm.fk(current_q).translation, dtype=float)[:2]
    if np.linalg.norm(d) < 1e-6:
        d = target[:2] - np.asarray(arm.base.translation, dtype=float)[:2]
    d = d / max(float(np.linalg.norm(d)), 1e-9)
    slope = np.tan(np.radians(min(throw.descent_deg + 10.0, 80.0)))
    speeds = [(s, max(throw.descent_speed * 1.05, slope * s)) for s in (1.0, 1.5)]  # (horizontal, descent)
    out = []
    for turn in np.radians(np.asarray(turns_deg, dtype=float)):
        c, s_ = np.cos(turn), np.sin(turn)
        h = np.array([c * d[0] - s_ * d[1], s_ * d[0] + c * d[1]])
        out += [np.array([h[0] * s, h[1] * s, -vz]) for s, vz in speeds]
    return out


#: The robust release's fan of landing velocities (:func:`robust_fan`): horizontal directions relative to the
#: direction from the arm to the target [deg], horizontal speeds [m/s], descent speeds [m/s].
FAN_DIRECTIONS_DEG = (-90.0, -45.0, 0.0, 45.0, 90.0)
FAN_SPEEDS = (0.25, 0.5, 1.0)
FAN_DESCENT_SPEEDS = (1.5, 2.5)


def robust_fan(arm: Arm, target: npt.ArrayLike, min_descent_rad: float) -> list[np.ndarray]:
    """Landing velocities spanning the arcs the robust release searches (the robust stage has no desired
    landing velocity, only a smallest descent angle): every direction of ``FAN_DIRECTIONS_DEG`` around the
    one from the arm's base to the target, every horizontal speed and descent speed of the fan whose descent
    is at least ``min_descent_rad`` below horizontal, slowest first."""
    target = np.asarray(target, dtype=float)
    d = target[:2] - np.asarray(arm.base.translation, dtype=float)[:2]
    phi0 = float(np.arctan2(d[1], d[0])) if np.linalg.norm(d) > 1e-9 else 0.0
    out = []
    for vz in FAN_DESCENT_SPEEDS:
        for h in FAN_SPEEDS:
            if np.arctan2(vz, h) < min_descent_rad:
                continue
            for dphi in np.radians(FAN_DIRECTIONS_DEG):
                out.append(np.array([h * np.cos(phi0 + dphi), h * np.sin(phi0 + dphi), -vz]))
    return out


def _out_of_reach(reach: tuple[np.ndarray, float] | None, p: np.ndarray) -> bool:
    """Whether the tool point cannot be at ``p`` [m] (outside the sphere of :func:`tool_reach`, by 1 µm)."""
    return reach is not None and float(np.linalg.norm(p - reach[0])) > reach[1] + 1e-6


def two_arm_arc_starts(arms: Sequence[Arm], current: Sequence[np.ndarray], rng: np.random.Generator,
                       tool_T_object: np.ndarray, object_T_tool2: np.ndarray, target: npt.ArrayLike,
                       v_land: npt.ArrayLike, qd_fraction: float, z_current: float, room_fraction: float,
                       max_starts: int = 4, mirror: tuple[np.ndarray, np.ndarray] | None = None
                       ) -> Iterator[ArcStart]:
    """Two arms holding one object: starts on the arc, the object translated (orientation as held now, no
    spin) to p_0(τ), both tools by their grasps (pose IK near the current configurations) moving with
    v_0(τ) (q̇_i = J_i⁺ [v_0; 0]). Only releases whose run-up starts above the object's current height
    ``z_current``, as the two-arm NLP requires: z − v_z τ_r / 2 >= z_current with the run-up time τ_r =
    max_j |q̇_j| / (``room_fraction`` q̈_max,j) over both arms (:mod:`impactctl.planning.run_up`).
    Feasible: every |q̇| within ``qd_fraction`` of its limit and the tools within their speed limits.
    ``mirror`` (signs, offset; mirror mode, :mod:`toss_mirror_nlp`): the second arm is the first's mirror
    image, q_2 = signs q_1 + offset, q̇_2 = signs q̇_1, without its IK (the mirrored NLP starts from the first
    arm's part alone)."""
    from impactctl.spatial import matrix_to_se3

    target = np.asarray(target, dtype=float)
    v_land = np.asarray(v_land, dtype=float)
    T_now = np.asarray(arms[0].fk(current[0]).homogeneous) @ np.asarray(tool_T_object, dtype=float)
    tool1 = np.linalg.inv(np.asarray(tool_T_object, dtype=float))
    grasp2 = np.asarray(object_T_tool2, dtype=float)
    tau_min = max(float(TAU_GRID[0]), -v_land[2] / G)
    reach = [tool_reach(arm) for arm in arms]
    later: list[ArcStart] = []
    found = 0
    for tau in np.arange(tau_min, float(TAU_GRID[-1]), TAU_SPACING):
        p0 = target - v_land * tau - np.array([0.0, 0.0, 0.5 * G * tau**2])
        v0 = v_land + np.array([0.0, 0.0, G * tau])
        T = T_now.copy()
        T[:3, 3] = p0
        parts: list[np.ndarray] = []
        feasible = True
        for arm, q0, T_tool in ((arms[0], current[0], T @ tool1), (arms[1], current[1], T @ grasp2)):
            if mirror is not None and parts:
                signs, offset = mirror
                n = arms[0].nq
                x2 = np.concatenate([signs * parts[0][:n] + offset, signs * parts[0][n:]])
                feasible = feasible and bool(np.all(np.abs(x2[n:]) <= qd_fraction * arm.limits.v_max))
                parts.append(x2)
                break
            if _out_of_reach(reach[len(parts)], T_tool[:3, 3]):
                break  # no IK solution (the IK, seeded twice, would draw nothing from rng)
            sol = arm.ik(matrix_to_se3(T_tool), rng, n_solutions=1, max_restarts=2, q_seed=q0)
            if not sol:
                break
            J = arm.jacobian(sol[0])
            qd = np.linalg.lstsq(J, np.concatenate([v0, np.zeros(3)]), rcond=None)[0]
            feasible = feasible and bool(np.all(np.abs(qd) <= qd_fraction * arm.limits.v_max)
                                         and np.linalg.norm(v0) <= arm.ee_v_max)
            parts.append(np.concatenate([sol[0], qd]))
        if len(parts) != 2:
            continue
        run_up_s = max(float(np.max(np.abs(x[arm.nq:]) / (room_fraction * arm.limits.a_max)))
                       for arm, x in zip(arms, parts, strict=True))
        if p0[2] - 0.5 * v0[2] * run_up_s < z_current:
            continue
        start = ArcStart(np.concatenate(parts), float(tau), feasible, 0.0 if feasible else np.inf)
        if feasible:
            found += 1
            yield start
        else:
            later.append(start)
        if found >= max_starts:
            break
    yield from later
