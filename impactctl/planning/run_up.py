"""The two-arm run-up into a release: the leg from the arms' state to a moving via-point while both hold
one object.

A joint-space plan of two arms would break the grasp, and an object-space run-up (a straight line at a
Cartesian acceleration) needs a long run to reach a throwing speed. The run-up is therefore planned in the
joint space of the *first* arm (the leader), and the second arm follows the held object by IK:

1. Run-up: every joint of the leader accelerates uniformly from rest into its release velocity q̇_r over
   the same τ = max_j |q̇_r,j| / (``fraction`` q̈_max,j), the maximum over *both* arms' release velocities
   (the follower's run-up is about as long), from the wind-up q_w = q_r - q̇_r τ / 2. A run-up of one
   time for all joints moves the parcel about along its release velocity; the release NLP keeps the room
   for it inside the position limits and above the parcel's current height (:mod:`impactctl.skills.toss_nlp`,
   ``ROOM_FRACTION`` = ``fraction``).
2. Wind-up: a minimum-time DIMIT steer of the leader from its current state to the wind-up at rest.
3. The follower: at samples every ``dt`` (and at every break of the leader's profile), the object pose
   T_o = FK_1(q_1) · tool_T_object_1 gives the follower's tool pose T_o · (tool_T_object_2)⁻¹; IK
   warm-started from the previous sample (same branch) and the rigid-body tool twist give (q_2, q̇_2).
4. Both arms' joint trajectories are the cubic Hermite interpolants of the samples (exact for the leader,
   whose profile is piecewise quadratic with knots at its breaks), checked exactly against the
   velocity and acceleration limits; when the follower breaks one, the wind-up and then the run-up are
   slowed down (``WINDUP_SCALES``, ``RUNUP_SCALES``), and then the other arm leads. The samples are
   judged as they come: one outside the follower's position limits ends the wind-up's tries as the whole
   segment's check would (the Hermite passes through it); one over a velocity limit (the follower's
   joints, either tool's speed) refuses its try at once (:class:`OverLimit`), since no later sample can
   make it pass. (The one difference to judging the whole try: a try over a velocity limit before a later
   sample that would end the wind-up's tries -- one the follower cannot reach, or the segment leaving the
   position limits between two samples -- goes on to the next slower wind-up, not the next run-up.) Last,
   the leg is collision-checked at 1 kHz like every other leg (:func:`impactctl.planning.validity.leg_collision`).

With the arms' ``loads`` (their shares of the object and the pads' squeeze,
:func:`impactctl.planning.torque.held_loads`) the run-up is checked against the torque budget at every 1 ms
sample (:func:`~impactctl.planning.torque.torque_excess`, once, not slowed: the release NLP keeps the room of
this run-up's speed only) and reports the excess (``RunUp.torque``) for the caller to judge (the sequencer
tries the via-point's next candidate).

A run-up planned without a checker (a two-arm toss's release check plans one per candidate) carries the
exact inputs it was planned from (:func:`run_up_key`); :func:`reuse_run_up` then only collision-checks it
for the same leg instead of planning it again.

The object reaches the release pose and twist of the via-point exactly; the follower's configuration there
may differ from the via-point's in the arm's self-motion (the object state is what the toss needs).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from impactctl.errors import PlanningError
from impactctl.planning.carry import follow_arm, hermite, limit_ratios, position_limit_excess
from impactctl.planning.torque import HeldLoad, TorqueExcess, torque_excess
from impactctl.planning.validity import CollisionModel, require_clear
from impactctl.steering import dimit
from impactctl.steering.trajectory import Segment, Trajectory
from impactctl.types import JointLimits, JointState

if TYPE_CHECKING:
    from impactctl.robot.cell import Cell
    from impactctl.robot.model import Arm

__all__ = ["RUNUP_FRACTION", "RunUp", "reuse_run_up", "run_up", "run_up_key"]

#: Fraction of the leader's acceleration limits its run-up uses (= toss_nlp.ROOM_FRACTION, the room the
#: release NLP keeps inside the position limits).
RUNUP_FRACTION = 0.5
#: Slow-downs of the run-up tried when the follower breaks a limit (a longer run-up from further back).
RUNUP_SCALES = (1.0, 0.7, 0.5)
#: Slow-downs of the wind-up leg (fractions of the planning acceleration limits).
WINDUP_SCALES = (1.0, 0.5, 0.25)
#: A limit ratio above 1 + RATIO_TOL refuses a try (rounding of the follower's kinematics aside).
RATIO_TOL = 1e-9


@dataclass(frozen=True)
class RunUp:
    """A planned two-arm run-up.

    Attributes:
        trajectory: Stacked joint trajectory of the arms (leader first), ending at the release.
        arms: The arms, in stacking order.
        windup_s: Duration of the wind-up leg [s]; the run-up follows it.
        duration: [s]. max_velocity_ratio, max_acceleration_ratio: over both arms and the whole leg.
        key: The exact inputs it was planned from (:func:`run_up_key`; empty: unknown), so that a run-up
            planned once (a two-arm toss's release check) is reused only for the same leg
            (:func:`reuse_run_up`).
        torque: The worst sample over the torque budget with the ``loads`` it was checked with (None: within
            it, or not checked).
    """

    trajectory: Trajectory
    arms: tuple[str, ...]
    windup_s: float
    duration: float
    max_velocity_ratio: float
    max_acceleration_ratio: float
    key: bytes = b""
    torque: TorqueExcess | None = None


def runup_profile(q_release: np.ndarray, qd_release: np.ndarray, tau: float) -> Segment:
    """The leader's run-up: every joint accelerates uniformly from rest into ``qd_release`` in ``tau`` [s]
    (step 1 of the module doc), from the wind-up q_r - q̇_r τ / 2. One quadratic piece."""
    a = qd_release / tau
    coeffs = np.stack([q_release - 0.5 * qd_release * tau, np.zeros_like(a), 0.5 * a, np.zeros_like(a)], axis=-1)
    return Segment(np.array([0.0, tau]), coeffs[None])


def runup_time(release: JointState, a_max: np.ndarray, fraction: float) -> float:
    """Shortest uniform run-up [s] into ``release`` (both arms' joints) at ``fraction`` of ``a_max``:
    τ = max_j |q̇_r,j| / (fraction q̈_max,j)."""
    return float(max(np.max(np.abs(release.qd) / (fraction * a_max)), 1e-3))


def run_up(cell: Cell, arms: Sequence[str], grasps: dict[str, np.ndarray], start: JointState, release: JointState,
           limits: JointLimits, *, rng: np.random.Generator, checker: CollisionModel | None = None,
           fraction: float = RUNUP_FRACTION, dt: float = 0.01, loads: Sequence[HeldLoad] | None = None) -> RunUp:
    """Plan the run-up of two arms holding one object from ``start`` into the ``release`` state.

    Args:
        cell: The robot cell. arms: (leader, follower). grasps: per arm ``tool_T_object`` (4x4).
        start: Stacked joint state now (a rigid grasp). release: Stacked release state (a rigid grasp).
        limits: Stacked planning limits (positions, velocities, accelerations the leg must respect).
        rng: IK restarts of the follower. checker: Collision model of the leg (None: not checked).
        fraction: Of the leader's acceleration limits its run-up uses. dt: Follower sample spacing [s].
        loads: What the arms hold: the run-up's torque excess is checked (``RunUp.torque``); None: not checked.

    Raises:
        PlanningError: No wind-up/run-up within the joint limits, the follower cannot follow, or the leg
            collides (the message names what with what, and when).
    """
    arms = tuple(arms)
    if len(arms) != 2:
        raise PlanningError(f"a run-up moves two arms holding one object, got {len(arms)}")
    key = run_up_key(arms, grasps, start, release, limits, fraction, dt)
    n = cell.arms[arms[0]].nq
    label = f"the run-up of {', '.join(arms)} to the release"
    try:
        res = _run_up(cell, arms, grasps, start, release, limits, rng, fraction, dt)
        if checker is not None:
            require_clear(res.trajectory, checker, label)
        return _torque_checked(replace(res, key=key), cell, loads)
    except PlanningError as first:  # the other arm leads
        swap = (arms[1], arms[0])
        try:
            res = _run_up(cell, swap, grasps, _swapped(start, n), _swapped(release, n), _swapped_limits(limits, n),
                          rng, fraction, dt)
            seg = res.trajectory.segments[0]
            traj = Trajectory((Segment(seg.breaks, np.concatenate([seg.coeffs[:, n:], seg.coeffs[:, :n]], axis=1)),))
            if checker is not None:  # in the checker's (the caller's) stacking order
                require_clear(traj, checker, label)
        except PlanningError:
            raise first from None
        return _torque_checked(replace(res, trajectory=traj, arms=arms, key=key), cell, loads)


def _torque_checked(run: RunUp, cell: Cell, loads: Sequence[HeldLoad] | None) -> RunUp:
    """``run`` with its torque excess under ``loads`` (module doc; None: unchecked, as given)."""
    if loads is None:
        return run
    return replace(run, torque=torque_excess([cell.arms[a] for a in run.arms], run.trajectory, loads))


def run_up_key(arms: Sequence[str], grasps: dict[str, np.ndarray], start: JointState, release: JointState,
               limits: JointLimits, fraction: float = RUNUP_FRACTION, dt: float = 0.01) -> bytes:
    """The exact inputs of :func:`run_up` (bit for bit; the cell is the caller's one): equal keys plan the same
    run-up."""
    parts = [np.asarray(grasps[a], float).ravel() for a in arms]
    parts += [start.q, start.qd, release.q, release.qd, limits.q_min, limits.q_max, limits.v_max, limits.a_max,
              np.array([fraction, dt])]
    return "\0".join(arms).encode() + b"\0" + np.concatenate([np.asarray(x, float).ravel() for x in parts]).tobytes()


def reuse_run_up(planned: RunUp | None, cell: Cell, arms: Sequence[str], grasps: dict[str, np.ndarray],
                 start: JointState, release: JointState, limits: JointLimits, *, rng: np.random.Generator,
                 checker: CollisionModel | None = None, fraction: float = RUNUP_FRACTION,
                 dt: float = 0.01, loads: Sequence[HeldLoad] | None = None) -> RunUp:
    """:func:`run_up`, reusing ``planned`` — a run-up :func:`run_up` planned without a checker, e.g. by a
    two-arm toss's release check (:class:`~impactctl.skills.toss_two_arm.TwoArmClearance`) — when it was
    planned from exactly these inputs (:func:`run_up_key`): then only its collision check is left. When the
    check fails, or ``planned`` is another leg's, the full :func:`run_up` (whose other leader may be clear):
    the result is :func:`run_up`'s either way, the follower's IK only once; with ``loads``, torque-checked."""
    if planned is not None and planned.key == run_up_key(arms, grasps, start, release, limits, fraction, dt):
        if checker is None:
            return _torque_checked(planned, cell, loads)
        try:
            require_clear(planned.trajectory, checker, f"the run-up of {', '.join(arms)} to the release")
            return _torque_checked(planned, cell, loads)
        except PlanningError:
            pass
    return run_up(cell, arms, grasps, start, release, limits, rng=rng, checker=checker, fraction=fraction, dt=dt,
                  loads=loads)


def _swapped(state: JointState, n: int) -> JointState:
    return JointState(np.r_[state.q[n:], state.q[:n]], np.r_[state.qd[n:], state.qd[:n]])


def _swapped_limits(lim: JointLimits, n: int) -> JointLimits:
    def sw(x: np.ndarray) -> np.ndarray:
        return np.r_[x[n:], x[:n]]
    return JointLimits(sw(lim.q_min), sw(lim.q_max), sw(lim.v_max), sw(lim.a_max))


def _run_up(cell: Cell, arms: tuple[str, ...], grasps: dict[str, np.ndarray], start: JointState,
            release: JointState, limits: JointLimits, rng: np.random.Generator, fraction: float, dt: float) -> RunUp:
    """:func:`run_up` with ``arms[0]`` leading, its collision check left to the caller."""
    n = cell.arms[arms[0]].nq
    q1r, qd1r = release.q[:n], release.qd[:n]
    lim1 = JointLimits(limits.q_min[:n], limits.q_max[:n], limits.v_max[:n], limits.a_max[:n])
    why = "no attempt"
    tau0 = runup_time(release, limits.a_max, fraction)
    for k_run in RUNUP_SCALES:
        run = runup_profile(q1r, qd1r, tau0 / k_run)
        q_w = run.start_state.q
        if np.any(q_w < lim1.q_min) or np.any(q_w > lim1.q_max):
            why = "the leader's wind-up leaves its position limits"
            continue
        for k_wind in WINDUP_SCALES:
            wind = dimit.steer(JointState(start.q[:n], start.qd[:n]), JointState(q_w), replace(
                lim1, a_max=k_wind * lim1.a_max), check_position_limits=True)
            if wind is None:
                why = "no wind-up steer within the leader's limits"
                continue
            leader = Trajectory((wind, run))
            try:
                res = _follow(cell, arms, grasps, leader, start, limits, rng, dt, wind.duration)
            except PlanningError as err:
                why = str(err)
                break  # the follower's path does not change with the wind-up's speed
            if isinstance(res, OverLimit):
                why = f"the follower exceeds its velocity limits (x{res.ratio:.2f} at t = {res.time_s:.3f} s)"
                continue
            if res.max_velocity_ratio <= 1.0 + RATIO_TOL and res.max_acceleration_ratio <= 1.0 + RATIO_TOL:
                return res
            why = (f"the follower exceeds its limits (velocity x{res.max_velocity_ratio:.2f}, acceleration "
                   f"x{res.max_acceleration_ratio:.2f})")
    raise PlanningError(f"no run-up of {', '.join(arms)} into the release: {why}",
                        hint="move the target closer, or ask for a slower landing velocity")


@dataclass(frozen=True)
class OverLimit:
    """A try of the run-up refused at its first sample over a velocity limit: ``ratio`` (> 1) of the limit
    (the follower's joints, or either tool's speed) at ``time_s`` [s] from the leg's start."""

    ratio: float
    time_s: float


def _follow(cell: Cell, arms: tuple[str, ...], grasps: dict[str, np.ndarray], leader: Trajectory,
            start: JointState, limits: JointLimits, rng: np.random.Generator, dt: float,
            windup_s: float, stop_early: bool = True) -> RunUp | OverLimit:
    """Step 3-4 of the module doc: the follower's samples and the stacked Hermite trajectory, or the first
    sample over a velocity limit (the try is refused whatever the later samples are; ``stop_early=False``:
    every sample, the whole try judged at the end)."""
    lead, follow = (cell.arms[a] for a in arms)
    n = lead.nq
    T = leader.duration
    knots = np.concatenate([s.breaks + t0 for s, t0 in zip(leader.segments, leader.segment_starts, strict=True)])
    times = np.unique(np.concatenate([np.linspace(0.0, T, max(int(np.ceil(T / dt)), 2) + 1), knots]))
    Q1, QD1, _ = leader.at_time(times)
    G1 = np.asarray(grasps[arms[0]], float)
    tool2 = np.linalg.inv(np.asarray(grasps[arms[1]], float))  # object_T_tool2
    Q2, QD2 = [start.q[n:]], [start.qd[n:]]
    over = 0.0
    for k in range(1, times.size):
        M1, tw1 = _tool_pose_and_twist(lead, Q1[k], QD1[k])
        T2 = M1 @ G1 @ tool2
        v1, w1 = tw1[:3], tw1[3:]
        tw2 = np.concatenate([v1 + _cross(w1, T2[:3, 3] - M1[:3, 3]), w1])
        q2, qd2, ratio = follow_arm(follow, arms[1], T2, tw2, Q2[-1], QD2[-1], times[k] - times[k - 1],
                                    float(times[k]), rng)
        over = max(over, ratio, math.sqrt(float(v1 @ v1)) / lead.ee_v_max, math.sqrt(float(w1 @ w1)) / lead.ee_w_max)
        if (j := _outside(q2, limits.q_min[n:], limits.q_max[n:])) is not None:
            raise PlanningError(f"the run-up leaves the position limits of joint {n + j} of {arms[1]}")
        if stop_early and over > 1.0 + RATIO_TOL:
            return OverLimit(over, float(times[k]))
        Q2.append(q2)
        QD2.append(qd2)
    Q = np.hstack([Q1, np.array(Q2)])
    QD = np.hstack([QD1, np.array(QD2)])
    seg = hermite(times, Q, QD)
    if (j := position_limit_excess(seg, limits)) is not None:
        raise PlanningError(f"the run-up leaves the position limits of joint {j} of {arms[j // n]}")
    vr, ar = limit_ratios(seg, limits)
    return RunUp(Trajectory((seg,)), arms, windup_s, T, max(vr, over), ar)


def _outside(q: np.ndarray, lo: np.ndarray, hi: np.ndarray, tol: float = 1e-9) -> int | None:
    """The joint of a sample farthest outside [lo, hi] by more than ``tol`` [rad] (the tolerance of
    :func:`~impactctl.planning.carry.position_limit_excess`, whose segment passes through the samples), or None."""
    over = np.maximum(lo - q, q - hi)
    return int(np.argmax(over)) if np.any(over > tol) else None


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b of two 3-vectors: the products and differences of :func:`numpy.cross` (the same value bit for bit)
    without its array bookkeeping."""
    a0, a1, a2 = a.tolist()
    b0, b1, b2 = b.tolist()
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def _tool_pose_and_twist(arm: Arm, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The tool's world pose (4x4) and twist [v; w] at (q, q̇) from one kinematics pass (the Jacobian's):
    the values of :meth:`Arm.fk` and :meth:`Arm.twist` bit for bit, without their per-call checks."""
    J = pin.computeFrameJacobian(arm.model, arm.data, q, arm.tool_frame_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    M = pin.updateFramePlacement(arm.model, arm.data, arm.tool_frame_id)
    return M.homogeneous, J @ qd
