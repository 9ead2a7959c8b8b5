"""Force regulation of a squeezing grasp (paper sec. V: an admittance task per pad while the object is held).

Two pads hold a parcel between them by pressing on opposite faces. The tracking QP (eq. 23) is a joint
posture task; on its own it would press with whatever force its posture error makes: the planned
reference does not stop at the face (after the impact it keeps braking *into* the parcel, the squeeze
leg), so the measured force was the requested one plus a spring force of that penetration (28 N for
25 requested, 54 for 40). This module closes the loop on each pad's **measured** normal force F_m, per
tick, without touching the QP: it hands the tracker a feed-forward torque and a corrected reference.

For the pads a, b of one object, with inward normals n_a, n_b (object frame, turned with the measured
object) and the object's width W between them (the planned contact points):

* **Contact-consistent reference.** The references' squeeze depth is
  d = max(0, W - n_a·(p_b,ref - p_a,ref)) (both tool points at the reference configurations); each
  reference is moved back by d/2 along its normal, with the matching velocity and acceleration
  (ḋ, d̈ from J q̇_ref and J q̈_ref), so that after the impact the reference rests on the face as the real
  pad does. Only the *difference* of the two tools is used: where the pair holds the parcel (the common
  mode) stays position-controlled by the plan.
* **Admittance (integral) loop.** Each pad's reference moves along its normal by u, with
  u̇ = K_I (F_d - F̄_m) (F̄_m: F_m low-passed with ``filter_s``; the error clipped to [-F_d, F_d] so an
  impact spike of a few kN does not wind it up), |u| <= ``max_offset_m``. At steady state F̄_m = F_d.
* **Feed-forward.** τ_ff = J(q)ᵀ [(F_d + K_P (F_d - F̄_m)) n; 0], the requested force plus a
  proportional correction.

With the posture stiffness K ≈ Λ k_p (Λ: the tool's operational-space mass along n, ≈ 4-5 kg on the
Panda; k_p = 400 s⁻²) each pad is a ≈ 1.8 kN/m spring, two in series on the parcel: the integral loop's
time constant is 1 / (2 K_I · 0.9 kN/m) ≈ 45 ms with the default K_I.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from impactctl.robot.model import Arm

#: Measured pad forces are clipped to this many times the requested force before filtering: the impact's
#: spike (kN for a tick or two) says nothing about the squeeze and would wind the integral loop up.
SPIKE_FACTOR = 2.0

__all__ = ["PadState", "SqueezeGains", "SqueezeRegulator", "pad_share_pose"]


@dataclass(frozen=True)
class SqueezeGains:
    """Gains of the force loop: K_I [m/(N s)], K_P [-], force filter time constant [s], largest |u| [m]."""

    k_i: float = 0.012
    k_p: float = 0.3
    filter_s: float = 0.005
    max_offset_m: float = 0.01

    def __post_init__(self) -> None:
        for name in ("k_i", "k_p", "filter_s", "max_offset_m"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"SqueezeGains.{name} = {v} must be finite and >= 0")


@dataclass
class PadState:
    """One squeezing pad: its object, requested force F_d [N], inward normal (object frame), partner pad,
    the object's width between them [m], the admittance offset u [m] and the filtered force [N]."""

    arm: str
    obj: str
    force_n: float
    normal_obj: np.ndarray
    partner: str | None = None
    width_m: float | None = None
    offset_m: float = 0.0
    filtered_n: float | None = None
    normal_world: np.ndarray = field(default_factory=lambda: np.zeros(3))


def pad_share_pose(tool_T_object: np.ndarray) -> np.ndarray:
    """Where a squeezing pad's share of the object sits in the tracker's dynamics model: at the pad (the tool
    point), in the object's orientation. Two pads on opposite faces each carry half the weight as a force
    at their contact, with no moment (the two pads' moments about the CoM cancel); half the mass at the CoM
    would make each arm push a moment m g W / 4 into a flat contact that does not need it (it tilted the
    pads by 7 mrad)."""
    T = np.array(tool_T_object, dtype=float)
    T[:3, 3] = 0.0
    return T


def _pinv(J: np.ndarray) -> np.ndarray:
    """Damped least-squares pseudo-inverse of a 6 x n Jacobian (well-conditioned grasps: tiny damping)."""
    return J.T @ np.linalg.inv(J @ J.T + 1e-6 * np.eye(J.shape[0]))


class SqueezeRegulator:
    """The per-tick force loop of every squeezing pad (module doc). The runner calls :meth:`start` at a
    ``contact`` event, :meth:`stop` when the pad lets go, and :meth:`apply` every tick before the QP."""

    def __init__(self, arms: Mapping[str, Arm], slices: Mapping[str, slice], dt: float,
                 gains: SqueezeGains | None = None) -> None:
        self.arms, self.slices, self.dt = dict(arms), dict(slices), float(dt)
        self.gains = gains or SqueezeGains()
        self.pads: dict[str, PadState] = {}

    @property
    def active(self) -> bool:
        return bool(self.pads)

    def start(self, arm: str, obj: str, force_n: float, normal_obj: np.ndarray, partner: str | None = None,
              width_m: float | None = None) -> None:
        """Pad ``arm`` presses ``obj`` with ``force_n`` [N] along ``normal_obj`` (unit, object frame); with a
        partner pad and the width [m] between the two, their references' squeeze depth is removed."""
        if not (np.isfinite(force_n) and force_n > 0):
            raise ValueError(f"squeeze force {force_n} N of {arm} must be finite and > 0")
        self.pads[arm] = PadState(arm, obj, float(force_n), np.asarray(normal_obj, float).reshape(3), partner,
                                  None if width_m is None else float(width_m))

    def stop(self, arm: str) -> bool:
        """Pad ``arm`` lets go; True if it was squeezing."""
        return self.pads.pop(arm, None) is not None

    def holds(self, arm: str) -> bool:
        """``arm`` is squeezing an object (it carries its share of it in the tracker's model)."""
        return arm in self.pads

    def objects(self) -> dict[str, str]:
        """Squeezing arm -> the object it presses."""
        return {a: p.obj for a, p in self.pads.items()}

    def apply(self, q: np.ndarray, q_ref: np.ndarray, qd_ref: np.ndarray, qdd_ref: np.ndarray,
              forces_n: Mapping[str, float], object_rotations: Mapping[str, np.ndarray]) -> np.ndarray:
        """One tick: update the loops from the measured pad forces [N] and the objects' world rotations,
        correct the stacked references in place and return the stacked feed-forward torque [N m]."""
        g, dt = self.gains, self.dt
        tau_ff = np.zeros(q.size)
        refs: dict[str, tuple[np.ndarray, np.ndarray]] = {}  # arm -> (tool point at q_ref, J at q_ref)
        qd_plan, qdd_plan = qd_ref.copy(), qdd_ref.copy()  # the depth uses the planned references
        for a, pad in self.pads.items():
            pad.normal_world = object_rotations[pad.obj] @ pad.normal_obj
            s = self.slices[a]
            refs[a] = (self.arms[a].fk(q_ref[s]).translation, self.arms[a].jacobian(q_ref[s]))
        for a, pad in self.pads.items():
            s, n = self.slices[a], pad.normal_world
            measured = min(float(forces_n.get(a, 0.0)), SPIKE_FACTOR * pad.force_n)  # an impact is no squeeze
            alpha = dt / (g.filter_s + dt) if g.filter_s > 0 else 1.0
            last = measured if pad.filtered_n is None else pad.filtered_n
            pad.filtered_n = last + alpha * (measured - last)
            err = float(np.clip(pad.force_n - pad.filtered_n, -pad.force_n, pad.force_n))
            pad.offset_m = float(np.clip(pad.offset_m + g.k_i * err * dt, -g.max_offset_m, g.max_offset_m))
            depth, depth_d, depth_dd = self._depth(pad, refs, qd_plan, qdd_plan)
            p_ref, J_ref = refs[a]
            Jp = _pinv(J_ref)
            shift = np.concatenate([n, np.zeros(3)])
            q_ref[s] += Jp @ (shift * (pad.offset_m - 0.5 * depth))
            qd_ref[s] += Jp @ (shift * (-0.5 * depth_d))
            qdd_ref[s] += Jp @ (shift * (-0.5 * depth_dd))
            command = pad.force_n + g.k_p * err
            tau_ff[s] = self.arms[a].jacobian(q[s])[:3].T @ (command * n)
        return tau_ff

    def _depth(self, pad: PadState, refs: Mapping[str, tuple[np.ndarray, np.ndarray]], qd_ref: np.ndarray,
               qdd_ref: np.ndarray) -> tuple[float, float, float]:
        """The references' squeeze depth d [m] of a pad pair and its first two time derivatives (0 without a
        partner, or while the references are still apart)."""
        b = pad.partner
        if b is None or pad.width_m is None or b not in refs:
            return 0.0, 0.0, 0.0
        (p_a, J_a), (p_b, J_b) = refs[pad.arm], refs[b]
        n = pad.normal_world
        depth = pad.width_m - float(n @ (p_b - p_a))
        if depth <= 0.0:
            return 0.0, 0.0, 0.0
        sa, sb = self.slices[pad.arm], self.slices[b]
        v_rel = J_b[:3] @ qd_ref[sb] - J_a[:3] @ qd_ref[sa]
        a_rel = J_b[:3] @ qdd_ref[sb] - J_a[:3] @ qdd_ref[sa]
        return depth, -float(n @ v_rel), -float(n @ a_rel)
