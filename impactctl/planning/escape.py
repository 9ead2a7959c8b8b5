"""The escape leg after a one-arm release: the tool face slides out of the flying parcel's way, then brakes.

Plain braking (:mod:`impactctl.planning.braking`) stops every joint on its own. When the parcel flies on
towards the tool — a rising throw with the parcel hanging under the face, whose upward motion the tool
brakes faster than gravity brakes the parcel, or a parcel dropped off a face pointing up — the face runs
into it. The escape leg avoids that:

* **Slide** (re-solved every ``DT_S``, piecewise constant q̈): relative to the free-falling parcel, the held
  point h (where the parcel's CoM was held, ḧ = J_h q̈ + J̇_h q̇) must back off along the face's outward
  normal n and slide sideways along a lateral direction e ⊥ n (``separation`` = (s_n, s_e)):

      (ḧ − g)·n <= −s,    (ḧ − g)·e >= s,

  and otherwise brake: q̈ is the per-joint braking q̈_b = −a sgn(q̇) when it meets both rows, else the rows'
  least-norm solution plus as much of q̈_b's null-space part as the braking accelerations and the velocity
  limits let through.
  n and e are fixed at the release. The slide ends when the face is ``lateral_m`` sideways of the
  parcel (its footprint and the hand) or after ``SLIDE_MAX_S``.
* **Brake**: :func:`impactctl.planning.braking.braking_trajectory` from the slide's end state.

:func:`escape_directions` gives the lateral directions tried (where plain braking already slides, then up,
sideways and down); :func:`escape_leg` builds one leg. Whether a leg clears the parcel, the world and the
position limits is checked by the caller (``impactctl.skills.toss_clearance``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from impactctl.planning.braking import braking_trajectory
from impactctl.steering.trajectory import Segment, Trajectory
from impactctl.types import JointState

if TYPE_CHECKING:
    from impactctl.robot.model import Arm

__all__ = ["DT_S", "SLIDE_MAX_S", "braking_relative", "escape_directions", "escape_leg"]

DT_S = 0.01  # [s] the slide's resolved acceleration is re-solved this often (piecewise constant q̈)
SLIDE_MAX_S = 0.25  # [s] longest slide
_G = np.array([0.0, 0.0, -9.81])


def escape_directions(normal: np.ndarray, braking_relative: np.ndarray) -> tuple[np.ndarray, ...]:
    """Unit lateral directions (⊥ ``normal``) the face may slide in, most promising first: where it already
    moves relative to the parcel when it just brakes (``braking_relative`` = ḧ − g under plain braking),
    up (the parcel falls past the face), the two horizontal sideways directions, down."""
    n = _unit(normal)
    out: list[np.ndarray] = []

    def add(v: np.ndarray) -> None:
        v = np.asarray(v, float) - (np.asarray(v, float) @ n) * n
        if np.linalg.norm(v) > 1e-6 and all(float(_unit(v) @ d) < 0.95 for d in out):
            out.append(_unit(v))

    add(braking_relative)
    add(np.array([0.0, 0.0, 1.0]))
    side = np.cross(n, [0.0, 0.0, 1.0])
    if np.linalg.norm(side) < 1e-6:  # a vertical face normal: sideways is any horizontal direction
        side = np.array([1.0, 0.0, 0.0])
    add(side)
    add(-side)
    add(np.array([0.0, 0.0, -1.0]))
    return tuple(out)


def braking_relative(arm: Arm, state: JointState, tool_T_object: np.ndarray, a_brake: np.ndarray) -> np.ndarray:
    """ḧ − g at the release under plain per-joint braking [m/s²] (see :func:`escape_directions`)."""
    q, qd = np.asarray(state.q, float), np.asarray(state.qd, float)
    _, _, J, drift, _ = _held_kinematics(arm.model, arm.model.createData(), arm.tool_frame_id, q, qd,
                                         np.asarray(tool_T_object, float)[:3, 3])
    return J @ (-np.clip(qd / DT_S, -a_brake, a_brake)) + drift - _G


def escape_leg(arm: Arm, state: JointState, tool_T_object: np.ndarray, a_brake: np.ndarray,
               lateral: np.ndarray, separation: tuple[float, float], lateral_m: float) -> Trajectory | None:
    """The slide (see the module doc) along ``lateral``, backing off and sliding at least at ``separation``
    = (s_n, s_e) [m/s²], until the face is ``lateral_m`` [m] sideways of the parcel, then braking at
    ``a_brake`` [rad/s²]; None when the joints cannot even start it (its first step meets less than half
    of either separation). Position limits are not enforced here (the caller checks the leg)."""
    model, data, fid = arm.model, arm.model.createData(), arm.tool_frame_id
    q, qd = np.array(state.q, float), np.array(state.qd, float)
    v_room = 0.98 * arm.limits.v_max
    r_local = np.asarray(tool_T_object, float)[:3, 3]
    s_min = np.asarray(separation, float)
    p0, v0, J, drift, R = _held_kinematics(model, data, fid, q, qd, r_local)  # at the release
    n = _unit(R @ r_local)
    e = np.asarray(lateral, float)
    rows = np.stack([n, -_unit(e - (e @ n) * n)])  # rows @ (ḧ - g) <= -s_min
    coeffs: list[np.ndarray] = []
    t = 0.0
    while True:
        lo = np.maximum(-a_brake, (-v_room - qd) / DT_S)
        hi = np.minimum(a_brake, (v_room - qd) / DT_S)
        A, c = rows @ J, s_min + rows @ (drift - _G)
        qdd = _slide_acceleration(A, c, np.clip(-qd / DT_S, lo, hi), lo, hi)
        if not coeffs and np.any(A @ qdd + c > 0.5 * s_min):
            return None
        coeffs.append(np.stack([q, qd, 0.5 * qdd, np.zeros_like(q)], axis=-1))
        q = q + qd * DT_S + 0.5 * qdd * DT_S**2
        qd = qd + qdd * DT_S
        t += DT_S
        p, _, J, drift, _ = _held_kinematics(model, data, fid, q, qd, r_local)
        gap = p - (p0 + v0 * t + 0.5 * _G * t**2)
        if np.linalg.norm(gap - (gap @ n) * n) >= lateral_m or t >= SLIDE_MAX_S - 1e-9:
            break
    slide = Segment(DT_S * np.arange(len(coeffs) + 1), np.array(coeffs))
    return Trajectory.concat(slide, braking_trajectory(JointState(q, qd), a_brake))


def _slide_acceleration(A: np.ndarray, c: np.ndarray, braking: np.ndarray, lo: np.ndarray,
                        hi: np.ndarray) -> np.ndarray:
    """q̈ within [lo, hi] with A q̈ + c <= 0 (backing off, sliding), else as close to ``braking`` as the
    box lets: the rows' least-norm solution A⁺(−c) plus as much of the braking's null-space part as
    fits; rows the box cannot meet at all are met as far as a uniform scaling of A⁺(−c) allows."""
    if np.all(A @ braking + c <= 0.0):
        return braking
    pinv = A.T @ np.linalg.inv(A @ A.T + 1e-9 * np.eye(A.shape[0]))
    task = pinv @ -c
    null = braking - pinv @ (A @ braking)
    base = _fit(np.zeros_like(task), task, lo, hi) * task
    return base + _fit(base, null, lo, hi) * null


def _fit(x: np.ndarray, dx: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    """The largest a in [0, 1] with lo <= x + a dx <= hi (x inside the box)."""
    a = 1.0
    up, down = dx > 1e-12, dx < -1e-12
    if up.any():
        a = min(a, float(np.min((hi[up] - x[up]) / dx[up])))
    if down.any():
        a = min(a, float(np.min((lo[down] - x[down]) / dx[down])))
    return max(a, 0.0)


def _held_kinematics(model: pin.Model, data: pin.Data, fid: int, q: np.ndarray, qd: np.ndarray,
                     r_local: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Position h, velocity ḣ, Jacobian J_h (3, n) and drift J̇_h q̇ of the held point h = p_tool + R r
    (ḧ = J_h q̈ + J̇_h q̇), and the tool's rotation R, at (q, q̇)."""
    pin.computeJointJacobians(model, data, q)
    pin.forwardKinematics(model, data, q, qd, np.zeros_like(q))
    M = pin.updateFramePlacement(model, data, fid)
    J6 = pin.getFrameJacobian(model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    R = np.asarray(M.rotation)
    r = R @ r_local
    J = J6[:3] - _cross(r, J6[3:])  # v_h = v + w x r = v - r x w, per column
    acc = pin.getFrameClassicalAcceleration(model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    vel = pin.getFrameVelocity(model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    w = np.asarray(vel.angular)
    w_r = _cross(w, r)
    drift = np.asarray(acc.linear) + _cross(np.asarray(acc.angular), r) + _cross(w, w_r)
    return np.asarray(M.translation) + r, np.asarray(vel.linear) + w_r, J, drift, R


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b for a 3-vector a and b of 3 rows (a 3-vector, or one 3-vector per column): the products and
    differences of :func:`numpy.cross` (the same values bit for bit) without its axis bookkeeping."""
    return np.stack([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _unit(v: np.ndarray) -> np.ndarray:
    v = np.asarray(v, float)
    return v / max(float(np.linalg.norm(v)), 1e-12)
