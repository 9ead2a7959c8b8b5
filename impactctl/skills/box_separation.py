"""The leg right after a box impact: the pad leaves the face at once (the impulse stays an impulse).

Every joint braking on its own (:func:`impactctl.planning.braking.braking_trajectory`) is a straight stop
in joint space, not for the tool: J q̈ + J̇ q̇ can point along the push. Measured (fidelity box_table seed 0
#11, a parcel pushed along its thin side, ω⁺ 2.25 rad/s): the pad *accelerated* from 0.506 to 0.566 m/s
along û in the first 10 ms of that leg and ran 1.3 mm ahead of the face, pressing on it for 66 ms.

:func:`separation_leg` brakes the tool in task space instead: q̈ = J⁺(a − J̇ q̇) − k_N (I − J⁺J) q̇ with the
tool's linear acceleration a = −A v̂ (``SEPARATION_DECEL_M_S2``, scaled down where a joint would leave
its acceleration budget) and its angular velocity damped, integrated tick by tick (1 ms, piecewise
quadratic) until the tool is slow, then every joint brakes to rest. :func:`separation_gap` checks that the
pad's edge stays behind the face as the parcel turns freely about its pivot (eq. 15).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from functools import cached_property, lru_cache
from typing import TYPE_CHECKING, overload

import numpy as np
import pinocchio as pin

from impactctl.pinv import pinv
from impactctl.planning.braking import braking_trajectory
from impactctl.steering.trajectory import Segment, Trajectory
from impactctl.types import JointState

if TYPE_CHECKING:
    from impactctl.robot.model import Arm
    from impactctl.skills.box_outcome import FreeRotation

__all__ = ["IMPULSE_TICKS", "SEPARATION_DECEL_M_S2", "PostImpactLeg", "gap_ticks", "impulse_drop", "position_check",
           "post_impact_leg", "separation_gap", "separation_leg", "tool_poses"]

#: The tool's deceleration right after the impact [m/s²].
SEPARATION_DECEL_M_S2 = 4.0
#: Tick of the integrated leg [s]; the tool is handed to the joint-wise braking below this speed [m/s].
TICK_S = 0.001
HANDOVER_SPEED_M_S = 0.05
#: Damping of the tool's angular velocity [1/s] and of the null-space joint velocity [1/s].
ANGULAR_DAMPING = 20.0
NULL_DAMPING = 10.0
#: Longest task-space braking [s].
MAX_LEG_S = 1.0
#: Why a candidate has no post-impact leg when both legs leave the position limits.
LIMITS_REFUSAL = "braking to rest after the impact would leave the joint limits"


#: Ticks over which the leg takes off the joint velocity the impulse takes from the arm (the impact lasts
#: one physics step; the execution reference's jerk filter spreads the drop over a few).
IMPULSE_TICKS = 2


def impulse_drop(state: JointState, dqd: np.ndarray) -> tuple[Segment, JointState]:
    """The first piece of the post-impact leg: the joint velocity changes by ``dqd`` [rad/s] (the impulse's
    M⁻¹ J_Cᵀ (−J)) within ``IMPULSE_TICKS`` ticks, as the arm's does in the impact, so that the tracker does
    not push the arm back to its approach speed (measured without it, fidelity seed 0 #4, k = 1.26: the
    tracker held the pad on the face with 1-2 N for 31 ms). Returns the piece and the state after it."""
    tau = IMPULSE_TICKS * TICK_S
    q, qd = np.asarray(state.q, float), np.asarray(state.qd, float)
    a = np.asarray(dqd, float) / tau
    coeffs = np.zeros((1, q.size, 4))
    coeffs[0, :, 0], coeffs[0, :, 1], coeffs[0, :, 2] = q, qd, 0.5 * a
    return Segment(np.array([0.0, tau]), coeffs), JointState(q + qd * tau + 0.5 * a * tau**2, qd + a * tau)


def _jacobian(arm: Arm, q: np.ndarray) -> np.ndarray:
    """:meth:`Arm.jacobian` without its input checks (``q`` a finite float array of shape (nq,): the
    integration's own state)."""
    return np.asarray(pin.computeFrameJacobian(arm.model, arm.data, q, arm.tool_frame_id,
                                               pin.ReferenceFrame.LOCAL_WORLD_ALIGNED))


def position_check(arm: Arm) -> Callable[[np.ndarray], bool]:
    """:meth:`Arm.within_limits` (no widening) for a finite float array of shape (nq,), the integration's own
    state: the same comparisons without its conversion and the limits' per-call arithmetic."""
    lo, hi = np.asarray(arm.limits.q_min, float), np.asarray(arm.limits.q_max, float)

    def inside(q: np.ndarray) -> bool:
        return bool((q >= lo).all() and (q <= hi).all())

    return inside


def _jdot_qd(arm: Arm, q: np.ndarray, qd: np.ndarray, J: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    """J̇ q̇ (6,) by a forward difference of the Jacobian along q̇ (``J``: the Jacobian at q)."""
    return np.asarray((_jacobian(arm, q + eps * qd) - J) @ qd / eps)


@overload
def separation_leg(arm: Arm, state: JointState, a_max: np.ndarray) -> Trajectory: ...
@overload
def separation_leg(arm: Arm, state: JointState, a_max: np.ndarray,
                   inside: Callable[[np.ndarray], bool]) -> Trajectory | None: ...
def separation_leg(arm: Arm, state: JointState, a_max: np.ndarray,
                   inside: Callable[[np.ndarray], bool] | None = None) -> Trajectory | None:
    """From the impact state: the tool brakes along its velocity at ``SEPARATION_DECEL_M_S2`` (module doc),
    every joint within ``a_max`` [rad/s²], then every joint brakes to rest at ``a_max``. With ``inside``
    (e.g. :meth:`Arm.within_limits`), None as soon as a tick's configuration fails it: the leg, which
    passes through every tick, would fail it too, and the rest need not be integrated."""
    q, qd = np.array(state.q, float), np.array(state.qd, float)
    a_max = np.asarray(a_max, float)
    eye = np.eye(arm.nq)
    qs, qds, qdds = [], [], []
    for _ in range(int(MAX_LEG_S / TICK_S)):
        if inside is not None and not inside(q):
            return None
        J = _jacobian(arm, q)
        tw = J @ qd
        v = tw[:3]
        speed = math.sqrt(v.dot(v))  # np.linalg.norm's own operations (a 1-D real vector): the same bits
        if speed < HANDOVER_SPEED_M_S:
            break
        a6 = np.concatenate([-SEPARATION_DECEL_M_S2 * v / speed, -ANGULAR_DAMPING * tw[3:]])
        Jp = pinv(J)  # np.linalg.pinv's value to the bit (impactctl.pinv)
        qdd = Jp @ (a6 - _jdot_qd(arm, q, qd, J)) - NULL_DAMPING * (eye - Jp @ J) @ qd
        over = float((np.abs(qdd) / a_max).max())
        if over > 1.0:
            qdd = qdd / over
        qs.append(q.copy())
        qds.append(qd.copy())
        qdds.append(qdd)
        q = q + qd * TICK_S + 0.5 * qdd * TICK_S**2
        qd = qd + qdd * TICK_S
    rest = braking_trajectory(JointState(q, qd), a_max)
    if not qs:
        return rest
    n = len(qs)
    coeffs = np.zeros((n, arm.nq, 4))
    coeffs[:, :, 0], coeffs[:, :, 1], coeffs[:, :, 2] = qs, qds, 0.5 * np.array(qdds)
    return Trajectory.concat(Segment(np.arange(n + 1) * TICK_S, coeffs), rest)


@lru_cache(maxsize=16)
def gap_ticks(rotation: FreeRotation, horizon_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The ticks t_k = k ``TICK_S`` (accumulated, as a 1 kHz clock) over ``horizon_s`` [s] and the face's tilt
    θ(t_k) [rad] integrated from ω(θ) of eq. 15 (explicit Euler, one step a tick). Read-only arrays, kept for
    the last few rotations (every candidate of one push direction and impact height shares its rotation)."""
    theta, t = 0.0, 0.0
    times, thetas = [], []
    while t < horizon_s:
        theta += rotation.omega_at(theta) * TICK_S
        t += TICK_S
        times.append(t)
        thetas.append(theta)
    out = np.array(times), np.array(thetas)
    for a in out:
        a.setflags(write=False)
    return out


def tool_poses(arm: Arm, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tool point positions (N, 3) and rotations (N, 3, 3) at the configurations ``Q`` (N, nq): one forward
    kinematics pass each (the values of :meth:`Arm.fk`, without its per-call checks)."""
    P, R = np.empty((len(Q), 3)), np.empty((len(Q), 3, 3))
    for k, q in enumerate(Q):
        pin.forwardKinematics(arm.model, arm.data, q)
        M = pin.updateFramePlacement(arm.model, arm.data, arm.tool_frame_id)
        P[k], R[k] = M.translation, M.rotation
    return P, R


def separation_gap(arm: Arm, leg: Trajectory, offset: np.ndarray, pivot: np.ndarray, push: np.ndarray,
                   depth: float, rotation: FreeRotation, deficit: np.ndarray, horizon_s: float = 0.15) -> float:
    """The smallest distance [m] from the pad's edge (``offset`` from the tool point at the impact) to the
    turning face over ``horizon_s`` after the impact (positive: the pad is behind the face). The pad follows
    the leg less the velocity the impulse took from it (``deficit`` = v_tool − v_M+, world [m/s]: the arm
    leaves the impact with the face's velocity, the leg starts at the planned approach's); the face turns
    about the pivot edge (``pivot``) by θ(t) of eq. 15 from ω⁺, its plane at ``depth`` (x_M) from the pivot
    along its normal n(θ) = û cos θ − ẑ sin θ. Every tick at once: the leg evaluated on the array of tick
    times, one kinematics pass per tick (:func:`tool_poses`)."""
    R0 = arm.fk(leg.start_state.q).rotation
    local = R0.T @ np.asarray(offset, float)
    times, theta = gap_ticks(rotation, horizon_s)
    if times.size == 0:
        return float(np.inf)
    Q = leg.at_time(np.minimum(times, leg.duration))[0]
    P, R = tool_poses(arm, Q)
    p = P + R @ local - np.asarray(deficit, float) * times[:, None]
    n = np.cos(theta)[:, None] * np.asarray(push, float) - np.sin(theta)[:, None] * np.array([0.0, 0.0, 1.0])
    return float(np.min(-depth - np.sum((p - np.asarray(pivot, float)) * n, axis=1)))



class PostImpactLeg:
    """The accepted leg after a box impact (:func:`post_impact_leg`), from the impact state to rest. When the
    braking leg alone already keeps the pad behind the face, the separation leg that may still keep it
    farther is integrated on the first access of :attr:`trajectory` (only the candidates a plan uses need
    it). Calling it gives the trajectory: the via-point hands the planner the leg itself, built for the
    candidate the planner picks only (``ViaPoint.after_event``)."""

    def __init__(self, choose: Callable[[], Trajectory]) -> None:
        self._choose = choose

    @cached_property
    def trajectory(self) -> Trajectory:
        """The leg (the impulse's drop first)."""
        return self._choose()

    def __call__(self) -> Trajectory:
        """:attr:`trajectory`."""
        return self.trajectory


def post_impact_leg(arm: Arm, drop: Segment, after: JointState, a_brake: np.ndarray,
                    gap: Callable[[Trajectory], float], tol_m: float) -> PostImpactLeg | str:
    """The leg after a box impact, or why there is none. The candidates are the impulse's drop (``drop``,
    :func:`impulse_drop`, ending at ``after``) followed by the joint-wise braking at ``a_brake`` or by
    :func:`separation_leg`, each inside the position limits; the one with the larger ``gap`` (the pad's
    distance behind the turning face, :func:`separation_gap`) is taken, the braking leg on a tie. Refused
    when both leave the limits or the larger gap is below −``tol_m`` (the pad would stay on the face).
    The separation leg is integrated here only when the braking leg alone does not decide the refusal, and
    only up to the first tick outside the limits (the leg is then out of the choice); a drop that leaves the
    limits refuses both legs at once."""
    def within(leg: Segment | Trajectory) -> bool:
        return all(arm.within_limits(x) for x in leg.position_extrema())

    def separation() -> Trajectory | None:
        rest = separation_leg(arm, after, a_brake, position_check(arm))
        return None if rest is None else Trajectory.concat(drop, rest)

    if not within(drop):  # both legs start with it
        return LIMITS_REFUSAL
    braking = Trajectory.concat(drop, braking_trajectory(after, a_brake))
    braking_gap = gap(braking) if within(braking) else None
    if braking_gap is not None and braking_gap >= -tol_m:  # accepted: the choice can wait
        to_beat = braking_gap

        def choose() -> Trajectory:
            leg = separation()
            return leg if leg is not None and within(leg) and gap(leg) > to_beat else braking

        return PostImpactLeg(choose)
    leg = separation()
    leg_gap = gap(leg) if leg is not None and within(leg) else None
    if leg_gap is None and braking_gap is None:
        return LIMITS_REFUSAL
    best = max(g for g in (braking_gap, leg_gap) if g is not None)
    if best < -tol_m:
        return f"braking after the impact the pad would stay on the face ({1e3 * best:.1f} mm)"
    assert leg is not None  # best is its gap: the braking leg's is below -tol_m or absent
    return PostImpactLeg(lambda: leg)  # the separation leg: the braking leg leaves the limits or the face
