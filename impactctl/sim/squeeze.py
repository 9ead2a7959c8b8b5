"""Force regulation of a squeezing grasp (paper sec. V: an admittance task per pad while the object is held).

Two pads hold a parcel between them by pressing on opposite faces. The tracking QP (eq. 23) is a joint
posture task; on its own it would press with whatever force its posture error makes: the planned
reference does not stop at the face (after the impact it keeps braking *into* the parcel, the squeeze
leg), so the measured force was the requested one plus a spring force of that penetration (28 N for
25 requested, 54 for 40). This module closes the loop on each pad's **measured** normal force F_m, per
tick, without touching the QP: it hands the tracker a feed-forward torque and a corrected reference.

For the pads a, b of one object, with inward normals n_a, n_b (object frame, turned with the measured
object):

* **Contact-consistent reference.** Stuck on the parcel, the two pads keep the relative pose C they had at
  the contact (the rigid parcel between them); the planned references do not: after the impact the squeeze
  leg keeps braking into the parcel (a joint-space stop: also a little sideways and turned), and the lift
  and any carry keep that offset. Each tick the two references X_a, X_b are replaced by the pair with the
  contact's relative pose, the error Δ = log(C⁻¹ X_a⁻¹ X_b) (small; the pads' own relative turn is ≈ π,
  where a geodesic midpoint is ill-defined) split half to each: X_a' = X_a exp(Ad_C ½Δ),
  X_b' = X_b exp(−½Δ), so that X_a'⁻¹ X_b' = C exactly (Δq = J⁺ ξ per arm, ξ the twist from X to X'); the
  references' relative twist and acceleration (from J q̇_ref, J q̈_ref, about the pads) are removed half
  from each. Only the pair's internal mode changes: where the pair holds the parcel (the common mode) stays
  position-controlled by the plan, and the squeeze depth is no longer a spring force.
* **Admittance (integral) loop on the squeeze.** Each pad's reference moves along its normal by u, with
  u̇ = K_I (F_d - F̄) (F̄_m: F_m low-passed with ``filter_s``; the error clipped to [-F_d, F_d] so an
  impact spike of a few kN does not wind it up), |u| <= ``max_offset_m``. For a pair, F̄ is the pair's
  *internal* force ½ (F̄_a + F̄_b) and both pads share one u; a lone pad regulates its own F̄_m. The
  difference F_a - F_b is what accelerates the parcel along the normals (m a, and its weight where the
  normals are not horizontal): it is the common mode, which the plan positions. A loop on each pad's own
  force would cancel it by moving both pads the same way — shifting the parcel off the plan (12 mm landing
  errors of a two-arm toss, whose run-up accelerates the parcel along the normals: ~1 mm with the shared
  loop). At steady state F̄ = F_d.
* **Feed-forward.** τ_ff = J(q)ᵀ [(F_d + K_P (F_d - F̄)) n; 0], the requested force plus a proportional
  correction of the same (internal) error.

With the posture stiffness K ≈ Λ k_p (Λ: the tool's operational-space mass along n, ≈ 4-5 kg on the
Panda; k_p = 400 s⁻²) each pad is a ≈ 1.8 kN/m spring, two in series on the parcel: the integral loop's
time constant is 1 / (2 K_I · 0.9 kN/m) ≈ 45 ms with the default K_I.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import partial

import numpy as np
import pinocchio as pin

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
    the admittance offset u [m], the filtered force [N] and (on the first pad of a pair) the pair's
    relative pose C at the contact, with C⁻¹ and Ad_C (fixed from then on)."""

    arm: str
    obj: str
    force_n: float
    normal_obj: np.ndarray
    partner: str | None = None
    offset_m: float = 0.0
    filtered_n: float | None = None
    normal_world: np.ndarray = field(default_factory=lambda: np.zeros(3))
    relative: pin.SE3 | None = None
    relative_inverse: pin.SE3 | None = None
    relative_action: np.ndarray | None = None


def pad_share_pose(tool_T_object: np.ndarray) -> np.ndarray:
    """Where a squeezing pad's share of the object sits in the tracker's dynamics model: at the pad (the tool
    point), in the object's orientation. Two pads on opposite faces each carry half the weight as a force
    at their contact, with no moment (the two pads' moments about the CoM cancel); half the mass at the CoM
    would make each arm push a moment m g W / 4 into a flat contact that does not need it (it tilted the
    pads by 7 mrad)."""
    T = np.array(tool_T_object, dtype=float)
    T[:3, 3] = 0.0
    return T


#: The damping λ I of the pseudo-inverse (J Jᵀ + λ I)⁻¹, built once. (The per-tick products below use
#: ``ndarray.dot``: the same BLAS call as ``@`` on these 2-D x 1-D / 2-D x 2-D operands, bit for bit, at
#: about two thirds of the matmul ufunc's call overhead.)
_DAMPING = 1e-6 * np.eye(6)
_ZERO3 = np.zeros(3)
_ZERO6 = np.zeros(6)
_SHIFT0 = (_ZERO6, _ZERO6, _ZERO6)


def _inverse_function() -> Callable[[np.ndarray], np.ndarray]:
    """``np.linalg.inv``'s LAPACK kernel called directly (bit for bit its result at a third of the cost: no
    error-state context per call; J Jᵀ + λ I is positive definite, never singular), or ``np.linalg.inv``
    where a NumPy build has no such kernel."""
    try:
        from numpy.linalg import _umath_linalg
    except ImportError:  # pragma: no cover - every NumPy 1.x/2.x has it
        return np.linalg.inv
    kernel = getattr(_umath_linalg, "inv", None)
    return np.linalg.inv if kernel is None else partial(kernel, signature="d->d")


_INV = _inverse_function()


def _pinv(J: np.ndarray) -> np.ndarray:
    """Damped least-squares pseudo-inverse Jᵀ (J Jᵀ + λ I)⁻¹ of a 6 x n Jacobian (well-conditioned grasps:
    tiny damping λ = 1e-6)."""
    return J.T.dot(_INV(J.dot(J.T) + _DAMPING))


def _relative_twist(Va: np.ndarray, Vb: np.ndarray, r: list[float]) -> np.ndarray:
    """Pad b's twist relative to pad a, both [v; w] in world axes at their pads, r = p_b − p_a [m]:
    [v_b − v_a − w_a × r; w_b − w_a] (the cross product of 3-vectors in floats: np.cross costs ~15 µs)."""
    d = Vb - Va
    wx, wy, wz = Va[3:].tolist()
    rx, ry, rz = r
    d[0] -= wy * rz - wz * ry
    d[1] -= wz * rx - wx * rz
    d[2] -= wx * ry - wy * rx
    return d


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

    def start(self, arm: str, obj: str, force_n: float, normal_obj: np.ndarray, partner: str | None = None) -> None:
        """Pad ``arm`` presses ``obj`` with ``force_n`` [N] along ``normal_obj`` (unit, object frame); with a
        partner pad, the pair's references keep their relative pose of the next tick (the contact's)."""
        if not (np.isfinite(force_n) and force_n > 0):
            raise ValueError(f"squeeze force {force_n} N of {arm} must be finite and > 0")
        self.pads[arm] = PadState(arm, obj, float(force_n), np.asarray(normal_obj, float).reshape(3), partner)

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
              forces_n: Mapping[str, float], object_rotations: Mapping[str, np.ndarray],
              jacobians: Mapping[str, np.ndarray] | None = None) -> np.ndarray:
        """One tick: update the loops from the measured pad forces [N] and the objects' world rotations,
        correct the stacked references in place and return the stacked feed-forward torque [N m].

        ``jacobians``: each squeezing arm's tool Jacobian (6 x 7, world-aligned, Arm.jacobian's) at the
        measured state ``q``, when the caller has it already (the runner: its monitors' arm view, one
        kinematics pass per arm and tick); computed here otherwise. Each reference's kinematics (its
        Jacobian, and the pad's pose for a pair) is computed once, before any correction."""
        g, dt = self.gains, self.dt
        tau_ff = np.zeros(q.size)
        planned = {a: self._kinematics(a, q_ref[self.slices[a]]) for a in self.pads}
        shift: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}  # arm -> (ξ, ξ̇, ξ̈), world axes
        for a, pad in self.pads.items():
            b = pad.partner
            if b is not None and b in self.pads and a < b:
                shift.update(self._pair(pad, self.pads[b], planned, qd_ref, qdd_ref))
        alpha = dt / (g.filter_s + dt) if g.filter_s > 0 else 1.0
        for a, pad in self.pads.items():
            measured = min(float(forces_n.get(a, 0.0)), SPIKE_FACTOR * pad.force_n)  # an impact is no squeeze
            last = measured if pad.filtered_n is None else pad.filtered_n
            pad.filtered_n = last + alpha * (measured - last)
        for a, pad in self.pads.items():
            s = self.slices[a]
            pad.normal_world = n = object_rotations[pad.obj].dot(pad.normal_obj)
            err = min(max(pad.force_n - self.squeezing_force(a), -pad.force_n), pad.force_n)
            pad.offset_m = min(max(pad.offset_m + g.k_i * err * dt, -g.max_offset_m), g.max_offset_m)
            xi, xi_d, xi_dd = shift.get(a, _SHIFT0)
            Jp = _pinv(planned[a][0])
            push = np.zeros(6)  # [u n; 0]: the admittance offset along the normal
            np.multiply(pad.offset_m, n, out=push[:3])
            q_ref[s] += Jp.dot(xi + push)
            qd_ref[s] += Jp.dot(xi_d)
            qdd_ref[s] += Jp.dot(xi_dd)
            command = pad.force_n + g.k_p * err
            J = jacobians.get(a) if jacobians is not None else None
            if J is None:
                J = self.arms[a].jacobian(q[s])
            tau_ff[s] = J[:3].T.dot(command * n)
        return tau_ff

    def _kinematics(self, arm: str, q_arm: np.ndarray) -> tuple[np.ndarray, pin.SE3]:
        """Tool Jacobian (world-aligned) and tool pose of ``arm`` at ``q_arm`` from one kinematics pass: the
        frame Jacobian's forward kinematics leaves the pose in ``oMf``, bit for bit Arm.fk's (``q_arm``: a
        reference the runner has checked finite)."""
        A = self.arms[arm]
        J = pin.computeFrameJacobian(A.model, A.data, q_arm, A.tool_frame_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        return J, A.data.oMf[A.tool_frame_id].copy()

    def squeezing_force(self, arm: str) -> float:
        """The filtered force [N] the loop of pad ``arm`` regulates: the pair's internal force ½ (F̄_a + F̄_b)
        when its partner squeezes too, else its own (module doc)."""
        pad = self.pads[arm]
        own = pad.force_n if pad.filtered_n is None else pad.filtered_n
        other = self.pads.get(pad.partner) if pad.partner is not None else None
        if other is None or other.filtered_n is None:
            return own
        return 0.5 * (own + other.filtered_n)

    def _pair(self, pa: PadState, pb: PadState, planned: Mapping[str, tuple[np.ndarray, pin.SE3]],
              qd_ref: np.ndarray, qdd_ref: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """The two pads' reference corrections (ξ, ξ̇, ξ̈) that restore the relative pose of the contact
        (module doc), in world axes at each pad, from the references' kinematics ``planned`` (arm ->
        (Jacobian, tool pose)); the first call stores that relative pose."""
        (Ja, Xa), (Jb, Xb) = planned[pa.arm], planned[pb.arm]
        sa, sb = self.slices[pa.arm], self.slices[pb.arm]
        if pa.relative is None:
            pa.relative = Xa.inverse() * Xb
            pa.relative_inverse, pa.relative_action = pa.relative.inverse(), pa.relative.toActionMatrix()
        assert pa.relative_inverse is not None and pa.relative_action is not None
        half = 0.5 * pin.log6(pa.relative_inverse * (Xa.inverse() * Xb)).vector  # ½Δ: small (not the ~π turn)
        # Xa' = Xa exp(Ad_C ½Δ), Xb' = Xb exp(−½Δ)  =>  Xa'⁻¹ Xb' = C exactly
        local_a, local_b = pa.relative_action.dot(half), -half
        Ra, Rb = Xa.rotation, Xb.rotation
        xi_a = np.concatenate((Ra.dot(local_a[:3]), Ra.dot(local_a[3:])))
        xi_b = np.concatenate((Rb.dot(local_b[:3]), Rb.dot(local_b[3:])))
        r = (Xb.translation - Xa.translation).tolist()
        rel_d = _relative_twist(Ja.dot(qd_ref[sa]), Jb.dot(qd_ref[sb]), r)
        rel_dd = _relative_twist(Ja.dot(qdd_ref[sa]), Jb.dot(qdd_ref[sb]), r)
        return {pa.arm: (xi_a, 0.5 * rel_d, 0.5 * rel_dd), pb.arm: (xi_b, -0.5 * rel_d, -0.5 * rel_dd)}
