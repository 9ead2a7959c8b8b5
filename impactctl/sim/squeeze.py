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

import numpy as np
import pinocchio as pin

from impactctl.planning.torque import pad_share_pose  # re-exported: the planner and the tracker place it alike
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


#: The damping λ I of the pseudo-inverse (J Jᵀ + λ I)⁻¹, built once. (The per-tick products below use
#: ``ndarray.dot``: the same BLAS call as ``@`` on these 2-D x 1-D / 2-D x 2-D operands, bit for bit, at
#: about two thirds of the matmul ufunc's call overhead.)
_DAMPING = 1e-6 * np.eye(6)
_ZERO3 = np.zeros(3)
_ZERO6 = np.zeros(6)
_SHIFT0 = (_ZERO6, _ZERO6, _ZERO6)
#: ±½ as 0-d arrays: the same float64 products as the Python floats', without converting a scalar per call.
_HALF, _NEG_HALF = np.array(0.5), np.array(-0.5)


def _inverse_function() -> Callable[[np.ndarray], np.ndarray]:
    """``np.linalg.inv``'s LAPACK kernel called directly (bit for bit its result at a third of the cost: no
    error-state context per call; J Jᵀ + λ I is positive definite, never singular; its float64 loop is the
    one a float64 operand selects, without naming the signature per call), or ``np.linalg.inv`` where a
    NumPy build has no such kernel."""
    try:
        from numpy.linalg import _umath_linalg
    except ImportError:  # pragma: no cover - every NumPy 1.x/2.x has it
        return np.linalg.inv
    kernel = getattr(_umath_linalg, "inv", None)
    return np.linalg.inv if kernel is None else kernel


_INV = _inverse_function()
#: ``np.dot`` with its output array (positional): the same BLAS call as ``R.dot(v)``, into a part of a twist.
_DOT = np.dot
#: Pinocchio's functions of the per-tick kinematics, bound once.
_FRAME_JACOBIAN, _LOG6, _LWA = pin.computeFrameJacobian, pin.log6, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def _pinv(J: np.ndarray) -> np.ndarray:
    """Damped least-squares pseudo-inverse Jᵀ (J Jᵀ + λ I)⁻¹ of a 6 x n Jacobian (well-conditioned grasps:
    tiny damping λ = 1e-6)."""
    JT = J.T
    return JT.dot(_INV(J.dot(JT) + _DAMPING))


def _relative_twist(Va: np.ndarray, Vb: np.ndarray, r: list[float]) -> np.ndarray:
    """Pad b's twist relative to pad a, both [v; w] in world axes at their pads, r = p_b − p_a [m]:
    [v_b − v_a − w_a × r; w_b − w_a] (the cross product of 3-vectors in floats: np.cross costs ~15 µs)."""
    d = Vb - Va
    _, _, _, wx, wy, wz = Va.tolist()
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
        g = self.gains
        self._alpha = self.dt / (g.filter_s + self.dt) if g.filter_s > 0 else 1.0  # the force filter's step
        self._kin_args = {a: (A.model, A.data, A.tool_frame_id) for a, A in self.arms.items()}
        self._shared_data = len({id(A.data) for A in self.arms.values()}) < len(self.arms)  # (_kinematics)
        # per pad: [u n; 0] and the view of its first three entries (entries 3-5 stay 0)
        self._push: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self._view_cache: tuple[np.ndarray, np.ndarray, np.ndarray,
                                dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]] | None = None
        self._pair_cache: list[tuple[PadState, PadState]] | None = None
        self._objects: dict[str, str] = {}

    @property
    def active(self) -> bool:
        return bool(self.pads)

    def start(self, arm: str, obj: str, force_n: float, normal_obj: np.ndarray, partner: str | None = None) -> None:
        """Pad ``arm`` presses ``obj`` with ``force_n`` [N] along ``normal_obj`` (unit, object frame); with a
        partner pad, the pair's references keep their relative pose of the next tick (the contact's)."""
        if not (np.isfinite(force_n) and force_n > 0):
            raise ValueError(f"squeeze force {force_n} N of {arm} must be finite and > 0")
        self.pads[arm] = PadState(arm, obj, float(force_n), np.asarray(normal_obj, float).reshape(3), partner)
        push = np.zeros(6)
        self._push[arm] = (push, push[:3])
        self._changed()

    def stop(self, arm: str) -> bool:
        """Pad ``arm`` lets go; True if it was squeezing."""
        squeezing = self.pads.pop(arm, None) is not None
        if squeezing:
            self._changed()
        return squeezing

    def _changed(self) -> None:
        """The set of pads changed: the pairs and the arm -> object map are rebuilt."""
        self._pair_cache = None
        self._objects = {a: p.obj for a, p in self.pads.items()}

    def holds(self, arm: str) -> bool:
        """``arm`` is squeezing an object (it carries its share of it in the tracker's model)."""
        return arm in self.pads

    def objects(self) -> dict[str, str]:
        """Squeezing arm -> the object it presses (the regulator's own map, rebuilt when a pad starts or
        stops: read it, do not change it)."""
        return self._objects

    def apply(self, q: np.ndarray, q_ref: np.ndarray, qd_ref: np.ndarray, qdd_ref: np.ndarray,
              forces_n: Mapping[str, float], object_rotations: Mapping[str, np.ndarray],
              jacobians: Mapping[str, np.ndarray] | None = None) -> np.ndarray:
        """One tick: update the loops from the measured pad forces [N] and the objects' world rotations,
        correct the stacked references in place and return the stacked feed-forward torque [N m].

        ``jacobians``: each squeezing arm's tool Jacobian (6 x 7, world-aligned, Arm.jacobian's) at the
        measured state ``q``, when the caller has it already (the runner: its monitors' arm view, one
        kinematics pass per arm and tick); computed here otherwise. Each reference's kinematics (its
        Jacobian, and the pad's pose for a pair) is computed once, before any correction.

        (The per-tick cost is NumPy's and Pinocchio's call overhead on 3- to 7-vectors: the arms' parts of
        the stacked references are views made once per run (:meth:`_views`), the in-place additions write
        through them; every product and sum is the one of the formulas above, in the same order.)"""
        g, dt, pads = self.gains, self.dt, self.pads
        views = self._views(q_ref, qd_ref, qdd_ref)
        tau_ff = np.zeros(q.size)
        planned = {a: self._kinematics(a, views[a][0]) for a in pads}
        shift: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}  # arm -> (ξ, ξ̇, ξ̈), world axes
        for pa, pb in self._pairs():
            self._pair(pa, pb, planned, views, shift)
        alpha = self._alpha
        spike = SPIKE_FACTOR
        get_force = forces_n.get
        filtered: dict[str, float] = {}  # arm -> F̄ of this tick
        for a, pad in pads.items():
            measured = min(float(get_force(a, 0.0)), spike * pad.force_n)  # an impact is no squeeze
            last = pad.filtered_n
            if last is None:
                last = measured
            pad.filtered_n = filtered[a] = last + alpha * (measured - last)
        k_i, k_p, cap = g.k_i, g.k_p, g.max_offset_m
        for a, pad in pads.items():
            s = self.slices[a]
            pad.normal_world = n = object_rotations[pad.obj].dot(pad.normal_obj)
            f_d, own, b = pad.force_n, filtered[a], pad.partner
            squeezing = own if b is None or b not in filtered else 0.5 * (own + filtered[b])  # squeezing_force(a)
            err = min(max(f_d - squeezing, -f_d), f_d)
            pad.offset_m = min(max(pad.offset_m + k_i * err * dt, -cap), cap)
            xi, xi_d, xi_dd = shift.get(a, _SHIFT0)
            Jp = _pinv(planned[a][0])
            push, push_v = self._push[a]  # [u n; 0]: the admittance offset along the normal
            np.multiply(pad.offset_m, n, out=push_v)
            qv, qdv, qddv = views[a]
            qv += Jp.dot(xi + push)
            qdv += Jp.dot(xi_d)
            qddv += Jp.dot(xi_dd)
            command = f_d + k_p * err
            J = jacobians.get(a) if jacobians is not None else None
            if J is None:
                J = self.arms[a].jacobian(q[s])
            tau_ff[s] = (command * n).dot(J[:3])  # J_vᵀ (F n): the same gemv as J[:3].T.dot
        return tau_ff

    def _views(self, q_ref: np.ndarray, qd_ref: np.ndarray,
               qdd_ref: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """Arm -> its parts of the stacked (q_ref, q̇_ref, q̈_ref), views made once for the runner's buffers (the
        same arrays every tick) and again only when other arrays are passed."""
        cached = self._view_cache
        if cached is None or cached[0] is not q_ref or cached[1] is not qd_ref or cached[2] is not qdd_ref:
            cached = self._view_cache = (q_ref, qd_ref, qdd_ref, {a: (q_ref[s], qd_ref[s], qdd_ref[s])
                                                                  for a, s in self.slices.items()})
        return cached[3]

    def _pairs(self) -> list[tuple[PadState, PadState]]:
        """The squeezing pairs (a, b), a < b, both pads squeezing, in the pads' order; rebuilt on a change."""
        pairs = self._pair_cache
        if pairs is None:
            pads = self.pads
            pairs = self._pair_cache = [(pad, pads[b]) for a, pad in pads.items()
                                        if (b := pad.partner) is not None and b in pads and a < b]
        return pairs

    def _kinematics(self, arm: str, q_arm: np.ndarray) -> tuple[np.ndarray, pin.SE3]:
        """Tool Jacobian (world-aligned) and tool pose of ``arm`` at ``q_arm`` from one kinematics pass: the
        frame Jacobian's forward kinematics leaves the pose in ``oMf``, bit for bit Arm.fk's (``q_arm``: a
        reference the runner has checked finite). The pose is the arm's ``oMf`` entry itself where every arm
        has its own Pinocchio data (read within the tick, before any other pass on that arm), else a copy."""
        model, data, frame = self._kin_args[arm]
        J = _FRAME_JACOBIAN(model, data, q_arm, frame, _LWA)
        pose = data.oMf[frame]
        return J, pose.copy() if self._shared_data else pose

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
              views: Mapping[str, tuple[np.ndarray, np.ndarray, np.ndarray]],
              shift: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]) -> None:
        """The two pads' reference corrections (ξ, ξ̇, ξ̈) that restore the relative pose of the contact
        (module doc), in world axes at each pad, from the references' kinematics ``planned`` (arm ->
        (Jacobian, tool pose)) and the arms' reference views (:meth:`_views`), into ``shift``; the first call
        stores that relative pose."""
        (Ja, Xa), (Jb, Xb) = planned[pa.arm], planned[pb.arm]
        _, qd_a, qdd_a = views[pa.arm]
        _, qd_b, qdd_b = views[pb.arm]
        if pa.relative is None:
            pa.relative = Xa.inverse() * Xb
            pa.relative_inverse, pa.relative_action = pa.relative.inverse(), pa.relative.toActionMatrix()
        assert pa.relative_inverse is not None and pa.relative_action is not None
        half = _HALF * _LOG6(pa.relative_inverse * (Xa.inverse() * Xb)).vector  # ½Δ: small (not the ~π turn)
        # Xa' = Xa exp(Ad_C ½Δ), Xb' = Xb exp(−½Δ)  =>  Xa'⁻¹ Xb' = C exactly
        local_a, local_b = pa.relative_action.dot(half), -half
        Ra, Rb = Xa.rotation, Xb.rotation
        xi_a, xi_b = np.empty(6), np.empty(6)  # [R v; R w] of each pad's local twist, written in place
        _DOT(Ra, local_a[:3], xi_a[:3])
        _DOT(Ra, local_a[3:], xi_a[3:])
        _DOT(Rb, local_b[:3], xi_b[:3])
        _DOT(Rb, local_b[3:], xi_b[3:])
        r = (Xb.translation - Xa.translation).tolist()
        rel_d = _relative_twist(Ja.dot(qd_a), Jb.dot(qd_b), r)
        rel_dd = _relative_twist(Ja.dot(qdd_a), Jb.dot(qdd_b), r)
        shift[pa.arm] = (xi_a, _HALF * rel_d, _HALF * rel_dd)
        shift[pb.arm] = (xi_b, _NEG_HALF * rel_d, _NEG_HALF * rel_dd)
