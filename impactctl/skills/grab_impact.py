"""What a grab's impacts do: the momentum bound on the impact speed (one arm early), the arms' joint-velocity
jump and how long the tracker takes to absorb it.

The bound: if one arm arrives first by up to Δt (the arrival tolerance) it pushes the parcel alone; with
its effective mass along the normal m_eff = 1 / (nᵀ J_v M⁻¹ J_vᵀ n) and the restitution e the parcel leaves
at v_o = (1+e) m_eff v / (m_eff + m), and it must move less than the slip tolerance before the other pad
arrives: v_o Δt <= δ.

Both pads hit their faces at the same instant with speed v along the inward normals n; the parcel is
squeezed between them and does not move, so each pad's normal velocity jumps from v to −e v (Newton's
restitution e). The impulse on the arm is P = Λ_n (1 + e) v with Λ_n = 1 / (nᵀ J_v M⁻¹ J_vᵀ n) the tool's
effective mass along n, and the joints' velocities jump by

    Δq̇ = M⁻¹ J_vᵀ n P                                                  (impulse–momentum, rigid contact)

The posture task of eq. 23 (q̈ = −k_p e − k_d ė around the reference) then sees a velocity-step error
ė(0) = Δq̇, e(0) = 0, whose response e(t) rises and decays (critically damped at k_d = 2 √k_p:
e(t) = Δq̇ t exp(−√k_p t)). :func:`settle_time` is the time after which that response stays below a
fraction of the step's tracking tolerance: the grab judges its hold from then on.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np

from impactctl.robot.model import Arm
from impactctl.types import JointState

__all__ = ["ARRIVAL_TOLERANCE_S", "SETTLE_FRACTION", "SLIP_TOLERANCE_M", "effective_mass", "impact_prediction",
           "joint_velocity_jump", "object_velocity", "settle_time", "velocity_cap"]

#: Worst arrival-time mismatch the bound is designed for [s]: two ticks of the 1 kHz controller.
ARRIVAL_TOLERANCE_S = 2e-3
#: Largest displacement of the parcel before the second pad touches it [m].
SLIP_TOLERANCE_M = 1e-3

#: The hold starts once the predicted impact transient stays below this fraction of the tolerance (the
#: model leaves out the QP's limits and the closed chain through the parcel, which slow the decay).
SETTLE_FRACTION = 0.1


def effective_mass(arm: Arm, q: np.ndarray, n: np.ndarray) -> float:
    """Effective mass [kg] of the arm's tool point along the unit direction ``n`` (operational-space inertia)."""
    Jv = arm.jacobian(q)[:3]
    Minv = np.linalg.inv(arm.mass_matrix(q))
    lam_inv = float(n @ Jv @ Minv @ Jv.T @ n)
    return 1.0 / lam_inv if lam_inv > 0 else np.inf


def velocity_cap(m_eff: float, mass: float, restitution: float, dt: float = ARRIVAL_TOLERANCE_S,
                 slip: float = SLIP_TOLERANCE_M) -> float:
    """Largest impact speed [m/s] with v_o dt <= slip, v_o = (1+e) m_eff v / (m_eff + m)."""
    ratio = (1.0 + restitution) * (1.0 if np.isinf(m_eff) else m_eff / (m_eff + mass))
    return slip / (ratio * dt)


def object_velocity(m_eff: float, mass: float, restitution: float, v: float) -> float:
    """Parcel speed [m/s] after one arm of effective mass m_eff hits it alone at speed v (Newton's restitution)."""
    return (1.0 + restitution) * (1.0 if np.isinf(m_eff) else m_eff / (m_eff + mass)) * v


def joint_velocity_jump(arm: Arm, q: np.ndarray, n: np.ndarray, speed: float, restitution: float) -> np.ndarray:
    """Δq̇ [rad/s] of ``arm`` at ``q`` when its tool, moving at ``speed`` [m/s] along the unit normal ``n``,
    is stopped (and bounced with ``restitution``) by a rigid face (module doc)."""
    Jv = arm.jacobian(q)[:3]
    Minv = np.linalg.inv(arm.mass_matrix(q))
    w = Minv @ Jv.T @ np.asarray(n, float)
    lam_inv = float(np.asarray(n, float) @ Jv @ w)
    return w * ((1.0 + restitution) * speed / lam_inv)


@functools.lru_cache(maxsize=16)
def _unit_response(kp: float, kd: float, dt: float, steps: int) -> np.ndarray:
    """|e_k| for k = 1 .. ``steps`` of e'' + k_d e' + k_p e = 0 from e(0) = 0, e'(0) = 1, sampled every ``dt``
    with the exact transition matrix over ``dt`` (a matrix exponential, once per controller's gains). The
    response is linear in e'(0): a step ``jump`` has |e_k| = jump · |u_k|."""
    from scipy.linalg import expm

    (a, b), (c, d) = expm(np.array([[0.0, 1.0], [-kp, -kd]]) * dt).tolist()
    out = np.empty(steps)
    e, ed = 0.0, 1.0
    for k in range(steps):  # the 2x2 transition on Python floats (a numpy product per step costs ten times more)
        e, ed = a * e + b * ed, c * e + d * ed
        out[k] = e
    out = np.abs(out)
    out.flags.writeable = False
    return out


def settle_time(jump: float, kp: float, kd: float, tolerance: float, fraction: float = SETTLE_FRACTION,
                dt: float = 1e-3, horizon_s: float = 3.0) -> float:
    """Time [s] after which the posture task's response to a velocity step ``jump`` [rad/s] stays within
    ``fraction · tolerance`` [rad] (e'' + k_d e' + k_p e = 0, e(0) = 0, e'(0) = jump; sampled every ``dt``
    with the exact transition matrix); ``horizon_s`` if it never does within it. The unit step's response is
    computed once per controller's gains and scaled by ``jump`` (a candidate's settle time costs microseconds)."""
    u = _unit_response(float(kp), float(kd), float(dt), int(horizon_s / dt))
    above = np.flatnonzero(u * abs(float(jump)) > fraction * tolerance)
    if above.size == 0:
        return 0.0
    return float(min((int(above[-1]) + 1) * dt + dt, horizon_s))


def impact_prediction(arms: tuple[Arm, Arm], contact: JointState, normals: tuple[np.ndarray, np.ndarray],
                      speed: float, restitution: float, kp: float, kd: float, tolerance: float) -> dict[str, Any]:
    """The impact transient predicted for the two arms' stacked contact state ``contact`` (a via-point
    candidate's prediction): the largest joint-velocity jump Δq̇ = M⁻¹ J_vᵀ n P of the two arms [rad/s] and, in
    the step's data, the time the posture task takes to absorb it (:func:`settle_time` for ``tolerance`` [rad],
    from which the hold is judged)."""
    jump = max(float(np.abs(joint_velocity_jump(A, q, n, speed, restitution)).max())
               for A, q, n in zip(arms, np.split(contact.q, 2), normals, strict=True))
    return {"impact_joint_velocity_jump_rad_s": jump,
            "data": {"impact_settle_s": settle_time(jump, kp, kd, tolerance)}}
