"""The 1 kHz joint-posture tracking QP of paper sec. VII-A (eq. 23), solved with OSQP.

The decision variable is the stacked joint acceleration q̈ of all tracked arms (n = 7 per arm; the arms
are independent, so the stacked QP is block diagonal — one solver call per tick instead of one per arm):

    min_q̈  ½‖q̈ − q̈_d‖²     with  q̈_d = q̈_ref − K_s (q − q_ref) − K_d (q̇ − q̇_ref)     # Eq. 23.
    s.t.   lo ≤ q̈ ≤ hi                    (position, velocity, acceleration, jerk boxes, intersected)
           −τ_max ≤ M(q) q̈ + h(q, q̇) + τ_ff ≤ τ_max                                   (torque)

and the commanded torque is τ = M q̈* + h + τ_ff. :func:`build_tracker` does the one-time OSQP setup (fixed
sparsity pattern A = [I; blockdiag(M_i)]); :meth:`Tracker.step` updates q, l, u and the M entries of A and
solves warm. Nothing here needs PyBullet, so the QP is tested on its own (``tests/sim/test_tracker.py``).

The per-joint box bounds (all in [rad/s²]) are, with dt the tick and q₁ = q + q̇ dt the drift position:
  * acceleration: |q̈| ≤ a_max;
  * velocity (one step ahead, with room to ramp q̈ back to 0 at the jerk limit):
    q̈ dt + q̈²/(2 j_max) ≤ v_max − q̇ (for q̈ > 0; mirrored), which implies q̇ + q̈ dt ≤ v_max;
  * position (one step ahead): q_min ≤ q + q̇ dt + ½ q̈ dt² ≤ q_max, and the braking-distance margin
    q̇ + q̈ dt ≤ −a_brake τ + sqrt((a_brake τ)² + 2 a_brake (q_max − q₁)) (mirrored at q_min): the joint can
    stop within the distance left at a_brake after τ = (a_max + a_brake) / j_max, the time the jerk limit
    needs to turn q̈ from +a_max to −a_brake (τ = 0 without a jerk limit); a_brake = ``braking_fraction`` · a_max,
    so the arm can always still stop inside the limits; ``braking_fraction`` is the plans' share of the
    acceleration limits (:mod:`impactctl.budget`): with less, the QP would brake before the plan does;
  * jerk: |q̈ − q̈_prev| ≤ j_max dt (q̈_prev: the previous tick's solution).
Acceleration and jerk bound the *command* and are hard. The position and velocity bounds depend on the
measured state; when the state is already beyond what the command limits can recover (a velocity jump at
an impact, a state past the braking curve) they are clamped into the acceleration ∩ jerk box, i.e. they ask
for the hardest braking the command limits allow instead of making the QP infeasible. What still cannot be
met (the torque rows; in degenerate cases position against velocity) raises
:class:`~impactctl.errors.TrackingError` naming the tick and the constraint.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple, NoReturn

import numpy as np
import numpy.typing as npt
import pinocchio as pin
import scipy.sparse as sp

from impactctl.budget import ACCELERATION_SHARE
from impactctl.errors import TrackingError
from impactctl.sim.stacked_model import stack_models
from impactctl.types import JointLimits

if TYPE_CHECKING:
    from impactctl.robot.cell import Cell

_OK = ("solved", "solved inaccurate")
#: Pinocchio's RNEA, bound once (the calm tick's inverse dynamics, one call on the joint model of the arms).
_RNEA = pin.rnea


@dataclass(frozen=True)
class TrackedArm:
    """One arm of the tracking QP: its Pinocchio model, limits and tool frame (payload placement)."""

    name: str
    model: pin.Model
    limits: JointLimits
    tool_frame_id: int | None = None


class TrackerOutput(NamedTuple):
    """Result of one tracking tick (stacked over the tracker's arms). Immutable; a named tuple rather than a
    frozen dataclass because one is made every tick (0.85 µs against a frozen dataclass's 2 µs).

    Attributes:
        qdd: Commanded joint acceleration q̈* [rad/s²] (the QP solution).
        tau: Joint torques to apply, M q̈* + h + τ_ff [N m].
        qdd_desired: The unconstrained target q̈_d of eq. 23 [rad/s²].
        iterations: OSQP iterations (0 when the QP was skipped, see ``Tracker.skip_unconstrained``).
        status: OSQP status string ("solved", "solved inaccurate"), or "unconstrained".
    """

    qdd: np.ndarray
    tau: np.ndarray
    qdd_desired: np.ndarray
    iterations: int
    status: str


@dataclass(frozen=True)
class Payload:
    """A rigid payload carried at the tool: mass [kg], principal inertia [kg m²] and tool_T_object (4x4)."""

    mass: float
    inertia: np.ndarray
    tool_T_object: np.ndarray


@dataclass(frozen=True, slots=True)
class _SignedConstants:
    """The signed-coordinate constants of the state bounds as floats, for the joints near a limit
    (:meth:`Tracker._signed_state_bound`): per signed entry the limit, 2 a_brake, (a_brake τ)², a_brake τ,
    v_max and j_max (None: no jerk limit), then dt, 1/dt, 2/dt², dt² [s, 1/s, 1/s², s²]."""

    lim_up: list[float]
    two_ab: list[float]
    c2: list[float]
    ab_tau: list[float]
    v: list[float]
    j: list[float] | None
    dt: float
    inv_dt: float
    two_over_dt2: float
    dt2: float


@dataclass(frozen=True, slots=True)
class _TickViews:
    """Views of one stacked tick input [q; q̇; q_ref; q̇_ref; q̈_ref] (``source``): q, q̇, [q; q̇], q̈_ref; the
    gain-weighted error work vector ``err`` with its halves."""

    source: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    state: np.ndarray
    qdd_ref: np.ndarray
    err: np.ndarray
    err_q: np.ndarray
    err_qd: np.ndarray


class _ArmDynamics:
    """One arm's part of the tracker's joint model (its payload inertia is added to the arm's last body there)."""

    def __init__(self, arm: TrackedArm, model: pin.Model, joint_offset: int) -> None:
        self.name = arm.name
        self.model = model  # the joint model of every tracked arm (shared)
        self.n = int(arm.model.nv)
        last_joint = arm.model.njoints - 1
        self.tool_placement = pin.SE3.Identity()
        if arm.tool_frame_id is not None:
            frame = arm.model.frames[arm.tool_frame_id]
            last_joint = int(frame.parentJoint)
            self.tool_placement = frame.placement.copy()
        self.last_joint = joint_offset + last_joint  # (in the joint model)
        self.nominal = model.inertias[self.last_joint].copy()
        self.payload: Payload | None = None


class Tracker:
    """The tracking QP of eq. 23. Build it with :func:`build_tracker`; call :meth:`step` every tick.

    Attributes:
        arm_names: Tracked arms, in stacking order.
        limits: Stacked joint limits used as constraints.
        kp, kd: Stiffness K_s [1/s²] and damping K_d [1/s] (stacked diagonals).
        dt: Control period [s].
        braking_fraction: a_brake / a_max of the position constraint's braking margin.
        skip_unconstrained: If True, a tick whose q̈_d already satisfies every constraint returns q̈_d
            without calling OSQP (it is then the exact QP optimum); default False (OSQP every tick).
        qdd_prev: The previous tick's solution (jerk constraint), or None.
    """

    def __init__(self, arms: Sequence[TrackedArm], kp: np.ndarray, kd: np.ndarray, dt: float,
                 braking_fraction: float, skip_unconstrained: bool, settings: dict) -> None:
        stacked = stack_models([a.name for a in arms], [a.model for a in arms])
        self._model = stacked.model  # the arms' joint model: one dynamics call per tick (stacked_model)
        self._data = self._model.createData()
        self._arms = [_ArmDynamics(a, self._model, off) for a, off in zip(arms, stacked.joint_offsets, strict=True)]
        self.arm_names = tuple(a.name for a in arms)
        self.limits = JointLimits.stack(*[
            JointLimits(a.limits.q_min, a.limits.q_max, a.limits.v_max, a.limits.a_max, a.limits.j_max,
                        a.limits.tau_max, tuple(f"{a.name}/{nm}" for nm in a.limits.names) if a.limits.names
                        else tuple(f"{a.name}/joint{i + 1}" for i in range(a.limits.dof)))
            for a in arms])
        self.n = self.limits.dof
        self._slices = {}
        i = 0
        for a in self._arms:
            self._slices[a.name] = slice(i, i + a.n)
            i += a.n
        self.kp, self.kd, self.dt = kp, kd, dt
        self._gains = np.concatenate((kp, kd))  # [K_s; K_d] against [q − q_ref; q̇ − q̇_ref] (eq. 23)
        self.braking_fraction = braking_fraction
        self.skip_unconstrained = skip_unconstrained
        lim = self.limits
        self.a_max = np.asarray(lim.a_max, dtype=float)
        self.tau_max = None if lim.tau_max is None else np.asarray(lim.tau_max, dtype=float)
        self.jerk_step = None if lim.j_max is None else np.asarray(lim.j_max, dtype=float) * dt
        self.qdd_prev: np.ndarray | None = None
        # Signed-coordinate constants: entries [:n] bound q̈ from above, [n:] bound −q̈ from above.
        self._lim_up2 = np.concatenate((lim.q_max, -lim.q_min))
        self._v2 = np.concatenate((lim.v_max, lim.v_max))
        self._a2 = np.concatenate((self.a_max, self.a_max))
        self._two_ab2 = 2.0 * braking_fraction * self._a2
        # jerk-aware braking: turning q̈ from +a_max to −a_brake takes τ = (a_max + a_brake) / j_max, during
        # which the joint keeps moving; the braking curve is v ≤ −a_b τ + √((a_b τ)² + 2 a_b d)
        ab = braking_fraction * self.a_max
        tau = np.zeros_like(ab) if lim.j_max is None else (self.a_max + ab) / np.asarray(lim.j_max, dtype=float)
        self._ab_tau2 = np.concatenate((ab * tau, ab * tau))
        self._two_over_dt2 = 2.0 / dt**2
        self._j2 = None if lim.j_max is None else np.concatenate((lim.j_max, lim.j_max)).astype(float)
        self._inv_dt = 1.0 / dt
        self._c2 = self._ab_tau2 * self._ab_tau2
        self._dt2 = dt**2
        self._neg_a_max = -self.a_max
        self._buf = np.zeros((4, 2 * self.n))  # _vector_bounds' work vectors
        self._tick_views: _TickViews | None = None  # (of the last stacked input, _views)
        self._consts = _SignedConstants(
            self._lim_up2.tolist(), self._two_ab2.tolist(), self._c2.tolist(), self._ab_tau2.tolist(),
            self._v2.tolist(), None if self._j2 is None else self._j2.tolist(), float(dt), float(self._inv_dt),
            float(self._two_over_dt2), float(self._dt2))
        self._calm = self._calm_box()  # (and its stacked form over [q; q̇], the _calm setter)
        self._M = np.zeros((self.n, self.n))
        self._il = np.tril_indices(self.n, -1)
        self._h = np.zeros(self.n)
        self._setup(settings)

    # ------------------------------------------------------------------ setup (once)
    def _setup(self, settings: dict) -> None:
        import osqp

        n = self.n
        P = sp.identity(n, format="csc")
        # A = [I; blockdiag(M_i)]: build the CSC arrays by hand so that zeros inside each M_i block stay
        # in the pattern (OSQP's Ax update needs the same nonzeros in the same order).
        torque = self.tau_max is not None
        indptr, indices = [0], []
        m_slots, m_src = [], []
        for a in self._arms:
            s = self._slices[a.name]
            for j in range(s.start, s.stop):
                indices.append(j)
                if torque:
                    for i in range(s.start, s.stop):
                        m_slots.append(len(indices))
                        m_src.append(i * n + j)  # row-major index of M[i, j]
                        indices.append(n + i)
                indptr.append(len(indices))
        m_rows = 2 * n if torque else n
        self._Ax = np.ones(len(indices))
        self._m_slots = np.array(m_slots, dtype=int)
        self._m_src = np.array(m_src, dtype=int)
        A = sp.csc_matrix((self._Ax.copy(), np.array(indices), np.array(indptr)), shape=(m_rows, n))
        self._l = np.full(m_rows, -1e6)
        self._u = np.full(m_rows, 1e6)
        self.solver = osqp.OSQP()
        self.solver.setup(P, np.zeros(n), A, self._l, self._u, **settings)
        # The wrapper's update/solve add ≈ 100 µs of bookkeeping per call (derivative caches, a namespace
        # copy of `info`), more than the solve itself: talk to its extension solver when it is there.
        raw = getattr(self.solver, "_solver", None)
        needed = ("update_data_vec", "update_data_mat", "solve", "info", "solution")
        self._raw = raw if all(hasattr(raw, m) for m in needed) else None

    # ------------------------------------------------------------------ payload
    def _arm(self, arm: str) -> _ArmDynamics:
        for a in self._arms:
            if a.name == arm:
                return a
        raise TrackingError(f"the tracker has no arm {arm!r}", hint=f"arms: {list(self.arm_names)}",
                            constraint="arm")

    def set_payload(self, arm: str, mass: float, inertia: npt.ArrayLike, tool_T_object: npt.ArrayLike) -> None:
        """Carry a rigid object at ``arm``'s tool: its inertia is added to the last body of the model copy.

        Args:
            arm: Arm name.
            mass: Object mass carried by this arm [kg].
            inertia: Principal moments about the object's CoM [kg m²], in the object frame.
            tool_T_object: Object (CoM) frame in the tool frame (4x4 homogeneous matrix).
        """
        a = self._arm(arm)
        T = np.asarray(tool_T_object, dtype=float)
        inertia = np.asarray(inertia, dtype=float).reshape(3)
        if T.shape != (4, 4) or not np.isfinite(T).all() or not np.isfinite(inertia).all():
            raise TrackingError(f"{arm}: payload pose/inertia is not a finite 4x4 / 3-vector", constraint="payload")
        if not (np.isfinite(mass) and mass > 0) or np.any(inertia < 0):
            raise TrackingError(f"{arm}: payload mass {mass} must be > 0 and inertia >= 0", constraint="payload")
        joint_T_object = a.tool_placement * pin.SE3(T[:3, :3], T[:3, 3])
        body = joint_T_object.act(pin.Inertia(float(mass), np.zeros(3), np.diag(inertia)))
        a.model.inertias[a.last_joint] = a.nominal + body
        a.payload = Payload(float(mass), inertia, T.copy())

    def clear_payload(self, arm: str) -> None:
        """Back to ``arm``'s own dynamics (object released)."""
        a = self._arm(arm)
        a.model.inertias[a.last_joint] = a.nominal.copy()
        a.payload = None

    def payload(self, arm: str) -> Payload | None:
        return self._arm(arm).payload

    def arm_slice(self, arm: str) -> slice:
        """Where ``arm``'s joints sit in the stacked vectors."""
        self._arm(arm)
        return self._slices[arm]

    def reset(self, qdd_prev: npt.ArrayLike | None = None) -> None:
        """Forget the previous acceleration (jerk constraint) or set it [rad/s²]."""
        self.qdd_prev = None if qdd_prev is None else np.array(qdd_prev, dtype=float)

    # ------------------------------------------------------------------ bounds
    def box_bounds(self, q: npt.ArrayLike, qd: npt.ArrayLike) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Per-group (lower, upper) bounds on q̈ [rad/s²] at state (q, qd), before clamping (diagnosis)."""
        q = np.asarray(q, dtype=float)
        qd = np.asarray(qd, dtype=float)
        dt, a, lim = self.dt, self.a_max, self.limits
        ab = self.braking_fraction * a
        q1 = q + qd * dt
        d_hi = lim.q_max - q1
        d_lo = q1 - lim.q_min
        c = self._ab_tau2[:self.n]
        p_hi = np.minimum(2.0 * d_hi / dt**2, (np.sqrt(c * c + 2.0 * ab * np.maximum(d_hi, 0.0)) - c - qd) / dt)
        p_lo = np.maximum(-2.0 * d_lo / dt**2, (c - np.sqrt(c * c + 2.0 * ab * np.maximum(d_lo, 0.0)) - qd) / dt)
        v_hi, v_lo = (lim.v_max - qd) / dt, (-lim.v_max - qd) / dt
        if lim.j_max is not None:
            j = lim.j_max
            v_hi = np.minimum(v_hi, j * (np.sqrt(dt**2 + 2.0 * np.maximum(lim.v_max - qd, 0.0) / j) - dt))
            v_lo = np.maximum(v_lo, -j * (np.sqrt(dt**2 + 2.0 * np.maximum(lim.v_max + qd, 0.0) / j) - dt))
        out = {"position": (p_lo, p_hi), "velocity": (v_lo, v_hi),
               "acceleration": (-a, a.copy())}
        if self.jerk_step is not None and self.qdd_prev is not None:
            out["jerk"] = (self.qdd_prev - self.jerk_step, self.qdd_prev + self.jerk_step)
        return out

    @property
    def _calm(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(centre, half width, speed) of the calm states (:meth:`_calm_box`)."""
        return self._calm_parts

    @_calm.setter
    def _calm(self, box: tuple[np.ndarray, np.ndarray, np.ndarray]) -> None:
        centre, half, v_c = box
        self._calm_parts = box
        # one test over the stacked [q; q̇]: |q − centre| <= half and |q̇ − 0| <= v_c (the same comparisons)
        self._calm_centre2 = np.concatenate((centre, np.zeros_like(v_c)))
        self._calm_half2 = np.concatenate((half, v_c))

    def _calm_box(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(centre [rad], half width [rad], speed [rad/s]) of the states whose position and velocity bounds
        are all ≥ a_max, i.e. inactive: |q̇| ≤ v_c = v_max − H with H = a_max dt + a_max²/(2 j_max) (the
        velocity bound reaches a_max at head room H), and q at least D + v_c dt inside its limits with
        D = ((v_c + a_max dt + c)² − c²) / (2 a_brake), c = a_brake τ (the braking curve allows q̇ + a_max dt
        at distance D). 1 % margins on H and D cover the rounding of the bounds' formulas many times over."""
        lim, dt = self.limits, self.dt
        a = self.a_max
        ab = self.braking_fraction * a
        c = self._ab_tau2[:self.n]
        head = a * dt + (0.0 if lim.j_max is None else a * a / (2.0 * np.asarray(lim.j_max, dtype=float)))
        v_c = np.maximum(np.asarray(lim.v_max, dtype=float) - 1.01 * head, 0.0)
        reach = 1.01 * ((v_c + a * dt + c) ** 2 - c * c) / (2.0 * ab) + v_c * dt + 1e-9
        centre = 0.5 * (np.asarray(lim.q_max, float) + np.asarray(lim.q_min, float))
        half = np.maximum(0.5 * (np.asarray(lim.q_max, float) - np.asarray(lim.q_min, float)) - reach, -1.0)
        return centre, half, v_c

    def _combined_bounds(self, q: np.ndarray, qd: np.ndarray,
                         state: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, bool]:
        """Intersection of :meth:`box_bounds`, the state bounds clamped into the acceleration ∩ jerk box
        (lo, hi), and whether the box is empty somewhere (lo > hi + 1e-9 on some joint: an infeasible QP; never
        in a calm state, whose result is that box itself: q̈_prev lies in ±a_max).

        The 1 kHz hot path. A joint away from its position and velocity limits (:meth:`_calm_box`, one test
        over all joints) has inactive state bounds: its entries are the acceleration ∩ jerk box itself (the
        very values the clamping would select, joint by joint), never empty. Only the other joints — one or
        two on the ticks that have any — get the formulas of the module doc, in floats
        (:meth:`_signed_state_bound`, bit for bit :meth:`_vector_bounds`' vector arithmetic, at a fraction of
        its 30 NumPy calls), and only they are tested for an empty box (in floats: the vectors' test, joint by
        joint)."""
        state = np.concatenate((q, qd)) if state is None else state  # [q; q̇] (the tick's stacked input)
        inside = (np.abs(state - self._calm_centre2) <= self._calm_half2).tolist()
        if self.jerk_step is not None and self.qdd_prev is not None:
            lo = np.maximum(self._neg_a_max, self.qdd_prev - self.jerk_step)
            hi = np.minimum(self.a_max, self.qdd_prev + self.jerk_step)
        else:
            lo, hi = self._neg_a_max.copy(), self.a_max.copy()
        if all(inside):
            return lo, hi, False
        n, bound, empty = self.n, self._signed_state_bound, False
        for j in range(n):
            if inside[j] and inside[n + j]:
                continue
            x, v = q.item(j), qd.item(j)
            up = bound(j, x, v)  # bounds q̈ from above
            down = bound(n + j, -x, -v)  # bounds −q̈ from above
            h_lo, h_hi = lo.item(j), hi.item(j)
            hi[j] = hi_j = min(max(up, h_lo), h_hi)
            lo[j] = lo_j = max(min(-down, h_hi), h_lo)
            empty = empty or lo_j > hi_j + 1e-9
        return lo, hi, empty

    def _signed_state_bound(self, i: int, u: float, vel: float) -> float:
        """The state bound (position with its braking margin, velocity with its jerk room) of signed entry
        ``i`` ([:n]: q̈ from above at u = q, vel = q̇; [n:]: −q̈ from above at u = −q, vel = −q̇) [rad/s²]:
        :meth:`_vector_bounds`' operations on one entry, in the same order (IEEE floats: the same bits)."""
        c = self._consts
        d = c.lim_up[i] - (u + vel * c.dt)  # distance to the limit after drifting one tick
        w = d if d > 0.0 else 0.0
        w = ((math.sqrt(c.c2[i] + c.two_ab[i] * w) - c.ab_tau[i]) - vel) * c.inv_dt  # v_stop
        d = c.two_over_dt2 * d
        d = d if d < w else w  # position bound
        h = c.v[i] - vel  # head room to v_max
        w = h * c.inv_dt
        if c.j is not None:  # jerk-aware: x dt + x²/(2 j) <= headroom, room to ramp q̈ back to 0
            h = h if h > 0.0 else 0.0
            h = c.j[i] * (math.sqrt(c.dt2 + (2.0 * h) / c.j[i]) - c.dt)
            w = w if w < h else h
        return d if d < w else w

    def _vector_bounds(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi): the full formulas of the module doc on every joint at once, on preallocated signed
        vectors ([:n] bound q̈ from above, [n:] bound −q̈ from above), clamped into the acceleration ∩ jerk
        box — the reference :meth:`_combined_bounds` is tested against, bit for bit."""
        n, b = self.n, self._buf
        u, vel, d, w = b[0], b[1], b[2], b[3]
        np.negative(q, out=u[n:])
        u[:n] = q
        np.negative(qd, out=vel[n:])
        vel[:n] = qd
        np.multiply(vel, self.dt, out=d)
        np.add(u, d, out=d)
        np.subtract(self._lim_up2, d, out=d)  # distance to the limit after drifting one tick
        np.maximum(d, 0.0, out=w)
        np.multiply(self._two_ab2, w, out=w)
        np.add(self._c2, w, out=w)
        np.sqrt(w, out=w)
        np.subtract(w, self._ab_tau2, out=w)  # v_stop
        np.subtract(w, vel, out=w)
        np.multiply(w, self._inv_dt, out=w)
        np.multiply(self._two_over_dt2, d, out=d)
        np.minimum(d, w, out=d)  # position bound
        np.subtract(self._v2, vel, out=u)  # head room to v_max (u is free again)
        np.multiply(u, self._inv_dt, out=w)
        if self._j2 is not None:  # jerk-aware: x dt + x²/(2 j) <= headroom, room to ramp q̈ back to 0
            np.maximum(u, 0.0, out=u)
            np.multiply(2.0, u, out=u)
            np.divide(u, self._j2, out=u)
            np.add(self._dt2, u, out=u)
            np.sqrt(u, out=u)
            np.subtract(u, self.dt, out=u)
            np.multiply(self._j2, u, out=u)
            np.minimum(w, u, out=w)
        np.minimum(d, w, out=d)  # state bounds, signed
        if self.jerk_step is not None and self.qdd_prev is not None:
            h_hi = np.minimum(self.a_max, self.qdd_prev + self.jerk_step)
            h_lo = np.maximum(self._neg_a_max, self.qdd_prev - self.jerk_step)
        else:
            h_hi, h_lo = self.a_max, self._neg_a_max
        hi = np.minimum(np.maximum(d[:n], h_lo), h_hi)
        lo = np.maximum(np.minimum(np.negative(d[n:]), h_hi), h_lo)
        return lo, hi

    # ------------------------------------------------------------------ one tick
    def step(self, tick: int, q: npt.ArrayLike, qd: npt.ArrayLike, q_ref: npt.ArrayLike, qd_ref: npt.ArrayLike,
             qdd_ref: npt.ArrayLike, tau_ff: npt.ArrayLike | None = None) -> TrackerOutput:
        """Solve eq. 23 at the measured state and return the torques to apply (stacked vectors).

        Args:
            tick: Tick index (for error messages).
            q, qd: Measured joint position [rad] and velocity [rad/s].
            q_ref, qd_ref, qdd_ref: Reference at this tick [rad, rad/s, rad/s²].
            tau_ff: Extra feed-forward torque [N m] added to the command (e.g. a squeeze force Jᵀ F);
                it counts against the torque limit.

        Raises:
            TrackingError: Non-finite input or solution, or an infeasible QP (names the constraint).
        """
        n = self.n
        stacked = np.concatenate((q, qd, q_ref, qd_ref, qdd_ref)).astype(float, copy=False)
        if stacked.shape != (5 * n,):
            raise TrackingError(f"tick {tick}: expected 5 vectors of {n} entries, got {stacked.size} values",
                                tick=tick, constraint="input")
        return self.step_stacked(tick, stacked, tau_ff)

    def step_stacked(self, tick: int, stacked: np.ndarray, tau_ff: npt.ArrayLike | None = None,
                     error: np.ndarray | None = None) -> TrackerOutput:
        """:meth:`step` on the stacked input [q; q̇; q_ref; q̇_ref; q̈_ref] (one float vector of 5 n entries,
        only read here: the runner's tick buffer, whose parts the runner writes in place each tick).

        ``error``: [q − q_ref; q̇ − q̇_ref] (2 n entries, read only) when the caller has already computed it
        from ``stacked`` (the runner's tracking-error log row): the same subtraction, not done twice.
        """
        n = self.n
        ff_in = None
        if tau_ff is not None:
            ff_in = np.asarray(tau_ff, dtype=float).reshape(-1)
            if ff_in.shape != (n,):
                raise TrackingError(f"tick {tick}: tau_ff has {ff_in.size} entries, expected {n}", tick=tick,
                                    constraint="input")
        # (a dot is the cheap finiteness test; a NaN/inf, or an overflow of finite values, is looked at in full)
        if not math.isfinite(stacked.dot(stacked) + (0.0 if ff_in is None else ff_in.dot(ff_in))):
            whole = stacked if ff_in is None else np.concatenate((stacked, ff_in))
            bad = np.flatnonzero(~np.isfinite(whole))
            if bad.size:
                i = int(bad[0])
                what = ("q", "qd", "q_ref", "qd_ref", "qdd_ref", "tau_ff")[i // n]
                raise TrackingError(f"tick {tick}: {what}[{i % n}] = {whole[i]} is not finite", tick=tick,
                                    constraint="input", hint="the simulation state or the reference became NaN/inf")
        views = self._views(stacked)
        q, qd = views.q, views.qd
        ff = ff_in if ff_in is not None else 0.0

        # [K_s (q − q_ref); K_d (q̇ − q̇_ref)] into the work vector whose halves views.err_q / err_qd are
        np.multiply(stacked[:2 * n] - stacked[2 * n:4 * n] if error is None else error, self._gains, out=views.err)
        # Eq. 23 (posture task): q̈_d = q̈_ref − K_s (q − q_ref) − K_d (q̇ − q̇_ref)
        qdd_d = views.qdd_ref - views.err_q - views.err_qd
        lo, hi, empty = self._combined_bounds(q, qd, views.state)
        if empty:
            self._raise_box_conflict(tick, self.box_bounds(q, qd), lo, hi)

        tau_max = self.tau_max
        # (all(x.tolist()) is bool ndarray.all() at a third of its call overhead on these 14-vectors)
        if self.skip_unconstrained and all(((qdd_d >= lo) & (qdd_d <= hi)).tolist()):
            tau = self._inverse_dynamics(views, qdd_d)
            if tau_ff is not None:
                tau += ff
            if tau_max is None or all((np.abs(tau) <= tau_max).tolist()):
                self.qdd_prev = qdd_d
                return TrackerOutput(qdd_d, tau, qdd_d, 0, "unconstrained")

        M, h = self._M, self._h
        M[:] = pin.crba(self._model, self._data, q)  # block diagonal: the arms' chains are independent
        h[:] = pin.nonLinearEffects(self._model, self._data, q, qd)
        M[self._il] = M.T[self._il]  # CRBA fills the upper triangle only.

        self._l[:n], self._u[:n] = lo, hi
        if tau_max is not None:
            hf = h + ff
            self._l[n:] = -tau_max - hf
            self._u[n:] = tau_max - hf
            self._Ax[self._m_slots] = M.ravel()[self._m_src]
        x, status, iters = self._solve(-qdd_d)
        if status not in _OK or x is None or not np.isfinite(x).all():
            self._raise_infeasible(tick, status)
        x = np.minimum(np.maximum(x, lo), hi)  # ADMM tolerance: never exceed the box by its residual.
        self.qdd_prev = x
        return TrackerOutput(x, M @ x + h + ff, qdd_d, iters, status)

    def _inverse_dynamics(self, views: _TickViews, qdd: np.ndarray) -> np.ndarray:
        """M(q) q̈ + h(q, q̇) of every arm at the tick's state (RNEA on the arms' joint model: one pass instead
        of CRBA, the bias and a product; a fresh vector)."""
        return _RNEA(self._model, self._data, views.q, views.qd, qdd)

    def _views(self, stacked: np.ndarray) -> _TickViews:
        """The views of ``stacked`` a tick reads (:class:`_TickViews`), made once per buffer: the runner hands
        the same tick buffer every tick (writing it in place), so they are made once per run."""
        views = self._tick_views
        if views is None or views.source is not stacked:
            n = self.n
            err = np.empty(2 * n)
            views = self._tick_views = _TickViews(stacked, stacked[:n], stacked[n:2 * n], stacked[:2 * n],
                                                  stacked[4 * n:5 * n], err, err[:n], err[n:])
        return views

    def _solve(self, lin: np.ndarray) -> tuple[np.ndarray | None, str, int]:
        """Warm update + solve; returns (x, status, iterations)."""
        raw = self._raw
        torque = self.tau_max is not None
        if raw is not None:
            raw.update_data_vec(q=lin, l=self._l, u=self._u)
            if torque:
                raw.update_data_mat(P_x=None, P_i=None, A_x=self._Ax, A_i=None)
            raw.solve()
            info = raw.info
            return np.array(raw.solution.x), str(info.status), int(info.iter)
        kwargs = dict(q=lin, l=self._l, u=self._u)
        if torque:
            kwargs["Ax"] = self._Ax
        self.solver.update(**kwargs)
        res = self.solver.solve(raise_error=False)
        return (None if res.x is None else np.array(res.x)), str(res.info.status), int(res.info.iter)

    # ------------------------------------------------------------------ diagnosis
    def _raise_box_conflict(self, tick: int, groups: dict[str, tuple[np.ndarray, np.ndarray]], lo: np.ndarray,
                            hi: np.ndarray) -> NoReturn:
        j = int(np.argmax(lo - hi))
        g_lo = max(groups, key=lambda g: groups[g][0][j])
        g_hi = min(groups, key=lambda g: groups[g][1][j])
        name = self.limits.names[j]
        raise TrackingError(
            f"tick {tick}: tracking QP infeasible at {name}: the {g_lo} bound needs q̈ >= {lo[j]:.4g} but the "
            f"{g_hi} bound needs q̈ <= {hi[j]:.4g} rad/s²",
            tick=tick, constraint=g_lo if g_lo == g_hi else f"{g_lo}/{g_hi}",
            hint="the reference or the measured state violates the limits; check the planned trajectory")

    def _raise_infeasible(self, tick: int, status: str) -> NoReturn:
        # The box part was checked feasible, so only the torque rows can be in conflict with it: relax
        # them (re-solve without them) to tell "torque" from a solver failure.
        constraint, culprit = "solver", ""
        if self.tau_max is not None:
            l_t, u_t = self._l[self.n:].copy(), self._u[self.n:].copy()
            self._l[self.n:], self._u[self.n:] = -1e6, 1e6
            x, relaxed, _ = self._solve(np.zeros(self.n))  # feasibility only
            self._l[self.n:], self._u[self.n:] = l_t, u_t
            if relaxed in _OK:
                constraint = "torque"
                M = self._M
                viol = np.maximum(l_t - M @ x, M @ x - u_t) if x is not None else np.zeros(self.n)
                culprit = f" (most violated: {self.limits.names[int(np.argmax(viol))]})"
        self.qdd_prev = None
        raise TrackingError(f"tick {tick}: tracking QP failed (OSQP status '{status}'){culprit}",
                            tick=tick, constraint=constraint,
                            hint="the torque limits cannot hold the arms in this state" if constraint == "torque"
                            else "OSQP did not converge; check the inputs")


def build_tracker(arms: Sequence[TrackedArm] | TrackedArm, *, kp: float | Sequence[float] | np.ndarray = 400.0,
                  kd: float | Sequence[float] | np.ndarray = 40.0, dt: float = 1e-3,
                  braking_fraction: float = ACCELERATION_SHARE, skip_unconstrained: bool = False,
                  eps: float = 1e-6) -> Tracker:
    """Set up the tracking QP once (OSQP ``setup``, ≈ 1 ms).

    Args:
        arms: The tracked arms (stacked in this order); models are copied, payloads change only the copies.
        kp: Stiffness K_s [1/s²], scalar or per stacked joint.
        kd: Damping K_d [1/s], scalar or per stacked joint.
        dt: Control period [s].
        braking_fraction: a_brake / a_max in (0, 1] for the position constraint's braking margin: the
            plans' own share of the acceleration limits (``planner.acceleration_fraction``, the runner
            passes it; :mod:`impactctl.budget`), so a plan braking at it towards a limit is followed.
        skip_unconstrained: Skip OSQP when q̈_d is feasible (exact, faster). Default False.
        eps: OSQP absolute and relative tolerance.
    """
    if isinstance(arms, TrackedArm):
        arms = [arms]
    arms = list(arms)
    if not arms:
        raise TrackingError("build_tracker needs at least one arm", constraint="arm")
    for a in arms:
        if a.limits.dof != int(a.model.nv):
            raise TrackingError(f"{a.name}: limits have {a.limits.dof} joints, the model {a.model.nv}",
                                constraint="limits")
    n = sum(int(a.model.nv) for a in arms)
    try:
        kp_v = np.broadcast_to(np.asarray(kp, dtype=float), (n,)).copy()
        kd_v = np.broadcast_to(np.asarray(kd, dtype=float), (n,)).copy()
    except ValueError as exc:
        raise TrackingError(f"gains kp, kd must be scalars or have {n} entries", constraint="gains") from exc
    if not (np.isfinite(kp_v).all() and np.isfinite(kd_v).all() and (kp_v >= 0).all() and (kd_v >= 0).all()):
        raise TrackingError(f"gains kp={kp}, kd={kd} must be finite and >= 0", constraint="gains")
    if not (np.isfinite(dt) and dt > 0):
        raise TrackingError(f"dt = {dt} must be > 0", constraint="dt")
    if not (0 < braking_fraction <= 1):
        raise TrackingError(f"braking_fraction = {braking_fraction} must be in (0, 1]", constraint="gains")
    settings = dict(verbose=False, warm_starting=True, polishing=False, eps_abs=eps, eps_rel=eps,
                    max_iter=4000, check_termination=5)
    return Tracker(arms, kp_v, kd_v, float(dt), float(braking_fraction), bool(skip_unconstrained), settings)


def tracked_arms(cell: Cell, arm_names: Sequence[str] | None = None) -> list[TrackedArm]:
    """The :class:`TrackedArm` list of a :class:`impactctl.robot.Cell` (default: all its arms)."""
    names = list(cell.arms) if arm_names is None else list(arm_names)
    return [TrackedArm(nm, cell.arms[nm].model, cell.arms[nm].limits, cell.arms[nm].tool_frame_id) for nm in names]
