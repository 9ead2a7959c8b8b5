"""A release's free posture and joint velocities, chosen for the cycle: the arm arrives and leaves the way it goes.

A one-arm throw fixes the parcel's CoM at the release (position ``p_o`` and linear velocity ``v_o``, eq. 9:
the flight and the landing depend on nothing else); the arm's seven joints give them through three equations
each,

    p_o = p_tool(q) + R_tool(q) r,      v_o = (J_v(q) − [r_w]_× J_ω(q)) q̇ = J_o(q) q̇,      r_w = p_o − p_tool,

so four directions of ``q̇`` — the null space ``N`` of ``J_o`` — move the wrist and the elbow without moving
the CoM, and a four-dimensional self-motion of ``q`` keeps it where it is. Eq. 12's objective for the
default throw (the landing's sensitivity) sees neither, so the release NLP leaves them where its start put
them: at a release the arm may turn a joint against the way it came from and the way it goes on (joint 2 at
up to 1.7 rad/s away from the next pick's pre-grasp, docs/benchmarks.md, session 6), which costs run-up and
way back that the throw does not need. With ``objective: cycle`` (:mod:`toss_cycle`) the best-scored
candidates get the posture and velocity among those that minimise the estimated cycle,

    min_(w, z)  T(start → (q(w), q̇(w, z))) + min_g T((q(w), q̇(w, z)) → g),
    q(w) = q₀ + N w brought back onto p_o (Gauss–Newton),  q̇(w, z) = J_o⁺ v_o + (I − J_o⁺ J_o) N z,

``T`` the minimum-time leg at the planning limits (:func:`toss_cycle.flowing_estimate`), within the release
NLP's own bounds (:mod:`toss_nlp`: the position margins, ``|q̇| ≤ QD_FRACTION q̇_max``, the braking room inside
the position limits at ``ROOM_FRACTION`` of the accelerations, the tool's linear and angular speed limits).
The landing (position, velocity, time) is the candidate's own (checked to ``LANDING_TOL_M``); the parcel's
orientation and spin at the release change, so its orientation at landing is integrated again (eq. 10) and
the skill's checks (the rest, the clearance of the arm, the parcel and its flight) run on the new state; a
refused one keeps the candidate as it was. Nelder–Mead from the candidate (the cost is a maximum over
joints, not smooth), deterministic. Not for a landing orientation (``target.rpy``): there the orientation and
the spin are part of eq. 12's objective.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import cache
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin
from scipy.optimize import minimize

from impactctl.pinv import pinv
from impactctl.skills.ballistics import landing
from impactctl.skills.toss_nlp import Q_MARGIN, QD_FRACTION, ROOM_FRACTION
from impactctl.skills.toss_release import ReleaseCandidate, object_release_state, with_landing_rotation
from impactctl.spatial import skew
from impactctl.types import JointState

if TYPE_CHECKING:
    from impactctl.robot.model import Arm

#: Sides of Nelder–Mead's first simplex along each free direction: posture [rad], velocity [rad/s].
SIMPLEX_RAD = 0.2
SIMPLEX_RAD_S = 0.3
#: Cost evaluations per candidate (Nelder–Mead's ``maxfev``).
MAX_EVALUATIONS = 1500
#: Gauss–Newton steps bringing a moved posture back onto the CoM's release position, and their tolerance [m].
PROJECTION_STEPS = 8
PROJECTION_TOL_M = 1e-9
#: A moved release must land this close [m] to where the candidate lands.
LANDING_TOL_M = 1e-6
#: Bound violations up to this (rad, rad/s, m/s) count as within (the NLP's own tolerance).
BOUND_TOL = 1e-6
#: A retuned candidate is kept when its estimate is at least this much [s] shorter.
MIN_GAIN_S = 1e-3


@dataclass(frozen=True)
class FreeRelease:
    """What choosing a one-arm release's free posture and joint velocities needs (module doc).

    Attributes:
        arm: The throwing arm.
        tool_T_object: The grasp (4x4).
        inertia: The parcel's principal inertia [kg m²] (its orientation at landing, eq. 10).
        accept: The toss skill's check of a release candidate (None: accepted, else why it is refused).
    """

    arm: Arm
    tool_T_object: np.ndarray
    inertia: np.ndarray
    accept: Callable[[ReleaseCandidate], str | None]


def com_jacobian(arm: Arm, q: np.ndarray, tool_T_object: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(the CoM's position [m], its linear-velocity Jacobian ``J_o`` (3 × nq), module doc) at ``q``."""
    p_o, J_o, _ = _com_kinematics(arm, q, tool_T_object)
    return p_o, J_o


def _com_kinematics(arm: Arm, q: np.ndarray, tool_T_object: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(``p_o``, ``J_o``, the tool's Jacobian ``J`` (6 × nq) of :meth:`Arm.jacobian`) at ``q``: one kinematics
    pass (the frame Jacobian's pass leaves the tool's pose in ``arm.data``, the bits of :meth:`Arm.fk`)."""
    q = arm.check_q(q)
    J = pin.computeFrameJacobian(arm.model, arm.data, q, arm.tool_frame_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    T_tool = arm.data.oMf[arm.tool_frame_id].homogeneous  # se3_to_matrix's entries (a C-ordered copy)
    p_o = (T_tool @ tool_T_object)[:3, 3]
    return p_o, J[:3] - skew(p_o - T_tool[:3, 3]) @ J[3:], J


def free_directions(arm: Arm, q: np.ndarray, tool_T_object: np.ndarray) -> np.ndarray:
    """An orthonormal basis (nq × (nq − 3)) of the joint motions that leave the CoM where it is at ``q`` (the
    null space of ``J_o``, module doc): the free velocities, and to first order the self-motions."""
    _, J_o = com_jacobian(arm, q, tool_T_object)
    _, _, vt = np.linalg.svd(J_o)
    return np.asarray(vt[3:].T, dtype=float)


def violation(arm: Arm, q: np.ndarray, qd: np.ndarray) -> float:
    """How far the release state (``q``, ``qd``) lies outside the release NLP's bounds (0 within;
    :mod:`toss_nlp`)."""
    return _Bounds.of(arm).violation(q, qd, arm.jacobian(q))


@dataclass(frozen=True)
class _Bounds:
    """The release NLP's bounds of an arm as :func:`violation` measures them, its constants computed once."""

    arm: Arm
    qd_max: np.ndarray  # QD_FRACTION v_max
    two_a: np.ndarray  # 2 ROOM_FRACTION a_max: the braking room's deceleration, doubled
    q_hi: np.ndarray  # q_max − Q_MARGIN
    q_lo: np.ndarray  # q_min + Q_MARGIN

    @staticmethod
    def of(arm: Arm) -> _Bounds:
        lim = arm.limits
        return _Bounds(arm, QD_FRACTION * lim.v_max, 2.0 * ROOM_FRACTION * lim.a_max, lim.q_max - Q_MARGIN,
                       lim.q_min + Q_MARGIN)

    def violation(self, q: np.ndarray, qd: np.ndarray, J: np.ndarray) -> float:
        """:func:`violation` of (``q``, ``qd``) given the tool's Jacobian ``J`` at ``q``."""
        room = qd * np.abs(qd) / self.two_a
        twist = J @ qd
        v, w = twist[:3], twist[3:]  # np.linalg.norm's operations: sqrt(x.dot(x))
        parts = [np.abs(qd) - self.qd_max, q + room - self.q_hi, self.q_lo - (q - room),
                 np.array([math.sqrt(v.dot(v)) - self.arm.ee_v_max, math.sqrt(w.dot(w)) - self.arm.ee_w_max])]
        return float(sum((np.maximum(p - BOUND_TOL, 0.0) ** 2).sum() for p in parts))


@dataclass(frozen=True)
class _SelfMotion:
    """The release states that keep a candidate's CoM position and velocity: ``x = (w, z)`` moves the posture
    by ``w`` along the free directions ``N`` of the candidate (then back onto the CoM's position by Gauss–Newton
    steps) and the velocity by ``z`` along ``N`` projected into the null space at the new posture."""

    arm: Arm
    tool_T_object: np.ndarray
    q0: np.ndarray
    p_o: np.ndarray
    v_o: np.ndarray
    N: np.ndarray

    def state(self, x: np.ndarray) -> JointState | None:
        """The release state of ``x``, or None when the posture does not come back onto the CoM's position."""
        found = self.state_and_jacobian(x)
        return None if found is None else found[0]

    def state_and_jacobian(self, x: np.ndarray) -> tuple[JointState, np.ndarray] | None:
        """:meth:`state`, with the tool's Jacobian at its posture (6 × nq)."""
        k = self.N.shape[1]
        q = self.q0 + self.N @ x[:k]
        for _ in range(PROJECTION_STEPS):
            p, J_o, J = _com_kinematics(self.arm, q, self.tool_T_object)
            err = p - self.p_o
            if math.sqrt(err.dot(err)) <= PROJECTION_TOL_M:  # np.linalg.norm's operations
                break
            q = q - pinv(J_o) @ err
        else:
            return None
        J_pinv = pinv(J_o)
        qd = J_pinv @ self.v_o + (_eye(q.size) - J_pinv @ J_o) @ (self.N @ x[k:])
        return JointState(q, qd), J


@cache
def _eye(n: int) -> np.ndarray:
    """The identity (n × n), made once (read-only)."""
    eye = np.eye(n)
    eye.setflags(write=False)
    return eye


def flowing_release(cand: ReleaseCandidate, free: FreeRelease,
                    cost: Callable[[JointState], float]) -> ReleaseCandidate:
    """``cand`` with the posture and velocity among those that keep its CoM's release state (module doc)
    that minimise ``cost``, checked by ``free.accept``; ``cand`` itself when nothing shorter is found, or the
    new state is refused."""
    q0, qd0 = cand.state.q, cand.state.qd
    base = cost(cand.state)
    if not np.isfinite(base):
        return cand
    p_o, J_o = com_jacobian(free.arm, q0, free.tool_T_object)
    N = free_directions(free.arm, q0, free.tool_T_object)
    motion = _SelfMotion(free.arm, free.tool_T_object, q0, p_o, J_o @ qd0, N)

    bounds, lim = _Bounds.of(free.arm), free.arm.limits

    def objective(x: np.ndarray) -> float:
        found = motion.state_and_jacobian(x)
        if found is None:
            return base + 2.0
        s, J = found
        bad = bounds.violation(s.q, s.qd, J) + float(np.sum(np.maximum(
            np.maximum(lim.q_min - s.q, s.q - lim.q_max), 0.0) ** 2))
        if bad > 0.0:
            return base + 1.0 + 1e3 * bad
        return cost(s)

    k = N.shape[1]
    x0 = np.concatenate([np.zeros(k), N.T @ qd0])
    simplex = np.vstack([x0, x0 + np.diag(np.r_[np.full(k, SIMPLEX_RAD), np.full(k, SIMPLEX_RAD_S)])])
    res = minimize(objective, x0, method="Nelder-Mead",
                   options={"initial_simplex": simplex, "maxfev": MAX_EVALUATIONS, "xatol": 1e-3, "fatol": 1e-4})
    s = motion.state(res.x)
    if s is None or not res.fun < base - MIN_GAIN_S or violation(free.arm, s.q, s.qd) > 0.0:
        return cand
    T_obj, twist, positions, twists = object_release_state([free.arm], [s.q], [s.qd], free.tool_T_object)
    land = landing(T_obj[:3, 3], twist[:3], float(cand.landing.position[2]))
    if float(np.linalg.norm(land.position - cand.landing.position)) > LANDING_TOL_M:
        return cand
    new = with_landing_rotation(replace(cand, state=s, object_pose=T_obj, object_twist=twist, tool_twists=twists,
                                        tool_positions=positions, landing=land, landing_rotation=None), free.inertia)
    return cand if free.accept(new) is not None else new


__all__ = ["FreeRelease", "MAX_EVALUATIONS", "com_jacobian", "flowing_release", "free_directions", "violation"]
