"""The execution reference: the plan on the 1 kHz tick grid, jerk-limited so the tracking QP can follow it.

A minimum-time double-integrator (DIMIT, bang-bang) plan steps its acceleration: from +a to −a within one
instant at every switch. The arm cannot (the tracking QP bounds the jerk, |q̈ − q̈_prev| ≤ j_max dt, as the
real Panda does), so a tracker that is handed the plan itself lags behind every switch — by
|Δa|² / (2 j_max) ≈ 1.2e-2 rad/s for a 13.5 rad/s² step of joint 1 — plus the sampling error of a step
that falls inside a tick (up to |Δa| dt). The execution reference removes both at the source:

1. **Tick-averaged acceleration.** a_k = (q̇(t_{k+1}) − q̇(t_k)) / dt: what the plan's acceleration does
   over tick k, so that integrating the per-tick commands reproduces the plan's velocities exactly.
2. **Jerk limit.** Every joint's a_k is smoothed by a centred moving average of W_j ticks,
   W_j dt ≥ 2 a_max,j / j_max,j (W_j odd; 5 ticks for the Panda): a plan within the acceleration budget
   |q̈| ≤ f a_max (:mod:`impactctl.budget`) steps by at most 2 f a_max, which becomes a ramp of at most
   f j_max centred on the step; the rest of the jerk limit is the tracker's headroom for feedback.
   A centred box filter keeps every velocity the plan reaches between switches and bounds |q̈|, |q̇| by
   the plan's own (it averages them). At a switch it shifts the velocity by at most |Δa| W dt / 8 and the
   position after it by |Δa| (W dt)² / 24: for a full 27 rad/s² reversal of joint 1, 1.7e-2 rad/s at
   the switch and 2.8e-5 rad after it.
3. **Anchoring.** At every via-point (a toss release passed between run-up and braking, an impact, a
   stop) and at the plan's end, two triangles of acceleration on each side (up to ``ANCHOR_SPAN_S``, half
   the way to the neighbouring via-points) cancel that velocity and position error at the via-point's
   tick and rejoin the filtered reference after it; a joint whose correction would leave a_max, v_max or
   j_max keeps the filter's small shift there.
   At a via-point where the arm hits something (an impact, the pads' contact) the filter is split
   instead: each side is filtered on its own and the plan's acceleration step is kept at the contact
   (the tick that holds the contact instant commands the approach's acceleration, as the plan sampled at
   the tick does), so the arm arrives with the planned speed; the contact disturbs it then anyway.
4. **Exact integration.** q̇_{k+1} = q̇_k + ā_k dt, q_{k+1} = q_k + q̇_k dt + ½ ā_k dt² from the plan's
   start state: the reference is one consistent constant-acceleration-per-tick motion, which is what
   the tracker commands.

Before t = 0 the acceleration is extended by the constant that keeps the velocity change of the
first ticks exact (the plan's first acceleration when it holds for W/2 ticks; the tracker starts with
it, see ``Tracker.reset``); after the plan's end the reference continues
with the plan's end velocity (zero: plans end at rest) until the ramp of the final stop is over, then
holds its end state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from impactctl.errors import TrackingError
from impactctl.plan_types import SequencePlan
from impactctl.types import JointLimits

__all__ = ["ANCHOR_SPAN_S", "CONTACT_EVENTS", "ExecutionReference", "execution_reference", "smoothing_window"]

#: Longest stretch on either side of a via-point over which its anchoring correction is spread [s].
ANCHOR_SPAN_S = 0.1
#: Via-point events at which the arm hits something: the plan's acceleration step there is kept (the
#: filter is split at them), so the arm arrives exactly as planned; the contact disturbs it anyway.
CONTACT_EVENTS = ("impact", "contact")
#: Shortest such stretch [ticks] (closer via-points keep the centred filter's small shift).
MIN_ANCHOR_TICKS = 8


@dataclass(frozen=True)
class ExecutionReference:
    """The stacked reference of all tracked arms on the tick grid t_k = k dt, k = 0 .. len(q) − 1.

    Attributes:
        dt: Tick [s].
        q, qd, qdd: (K, n) reference position [rad], velocity [rad/s] and per-tick acceleration [rad/s²];
            after the last row the reference holds ``q[-1]`` (with ``qd[-1]``, zero for a plan that ends at
            rest, as :meth:`SequencePlan.reference` holds its end state).
        window_ticks: (n,) moving-average window W_j of every joint [ticks].
    """

    dt: float
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    window_ticks: np.ndarray

    @property
    def duration_s(self) -> float:
        """Time of the last row [s] (the held state after it)."""
        return (self.q.shape[0] - 1) * self.dt

    def tick(self, t: float) -> int:
        """The row of time ``t`` [s] (the nearest tick)."""
        return int(round(t / self.dt))

    def fill(self, t: float, q_ref: np.ndarray, qd_ref: np.ndarray, qdd_ref: np.ndarray) -> None:
        """Write the reference at time ``t`` [s] into the stacked vectors (in place)."""
        k = self.tick(t)
        if k >= self.q.shape[0]:
            q_ref[:], qd_ref[:] = self.q[-1], self.qd[-1]
            qdd_ref[:] = 0.0
            return
        k = max(k, 0)
        q_ref[:], qd_ref[:], qdd_ref[:] = self.q[k], self.qd[k], self.qdd[k]


def smoothing_window(limits: JointLimits, dt: float) -> np.ndarray:
    """Odd moving-average windows W_j ≥ 2 a_max,j / (j_max,j dt) [ticks] (1 without jerk limits).

    A plan within its acceleration budget, |q̈| ≤ f a_max, spans at most 2 f a_max; the box filter changes
    its output per tick by at most that span / W_j, i.e. the jerk stays ≤ f j_max (f: the same share)."""
    if limits.j_max is None:
        return np.ones(limits.dof, dtype=int)
    w = np.ceil(2.0 * np.asarray(limits.a_max, float) / (np.asarray(limits.j_max, float) * dt) - 1e-9).astype(int)
    w = np.maximum(w, 1)
    return w + (w % 2 == 0)


def _edge(a: np.ndarray, h: int) -> float:
    """The constant that, padded beyond the start of ``a`` (first value a[0]), keeps the sum of a centred
    moving average of half-width ``h`` exact: the first h outputs receive c h (h + 1) / (2 w) from the
    padding, the dropped outputs beyond the edge would have taken Σ_{j<h} a_j (h − j) / w, so c is that
    weighted mean (c = a_0 when the first h ticks are alike)."""
    first = a[:h] if a.size >= h else np.concatenate((a, np.zeros(h - a.size)))
    return 2.0 * float(np.dot(first, h - np.arange(h))) / (h * (h + 1))


def _box(a: np.ndarray, w: int, tail: int, closed: bool = False) -> np.ndarray:
    """Centred moving average of width ``w`` (odd) of the 1-D ``a``, ``len(a) + tail`` entries; before
    ``a`` the constant of :func:`_edge`, after it zeros (the plan at rest) or, if ``closed`` (a piece that
    ends at a contact), the mirrored constant, which keeps the piece's own sum exact."""
    h = w // 2
    if h == 0 or a.size == 0:
        return np.concatenate((a, np.zeros(tail)))
    after = np.full(tail + h, _edge(a[::-1], h)) if closed else np.zeros(tail + h)
    padded = np.concatenate((np.full(h, _edge(a, h)), a, after))
    c = np.concatenate(([0.0], np.cumsum(padded)))
    idx = np.arange(h, h + a.size + tail)
    return (c[idx + h + 1] - c[idx - h]) / w


def _box_split(a: np.ndarray, w: int, tail: int, cuts: list[int]) -> np.ndarray:
    """:func:`_box` of ``a`` filtered piece by piece between the ticks ``cuts`` (the acceleration step at
    a cut is kept: the filter does not look across it)."""
    bounds = [0] + [k for k in cuts if 0 < k < a.size] + [a.size]
    pieces = [_box(a[lo:hi], w, 0, closed=True) for lo, hi in zip(bounds[:-2], bounds[1:-1], strict=True)]
    return np.concatenate(pieces + [_box(a[bounds[-2]:], w, tail)])


def _piece_at(tr: Any, local: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q, qd, qdd) of a piece's trajectory at the local times ``local`` (rows): one vectorised call when
    the trajectory takes arrays (:class:`~impactctl.steering.trajectory.Trajectory`), else one per time."""
    try:
        q, qd, qdd = (np.asarray(x, dtype=float) for x in tr.at_time(local))
        if q.shape[0] == local.size and q.ndim == 2:
            return q, qd, qdd
    except (TypeError, ValueError):
        pass
    rows = [tuple(np.asarray(x, dtype=float) for x in tr.at_time(float(t))) for t in local]
    return tuple(np.array([r[i] for r in rows]) for i in range(3))  # type: ignore[return-value]


def _sample(plan: SequencePlan, arm: str, rows: int, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``arm``'s plan position, velocity, acceleration at t_k = k dt, k < ``rows`` (the piece of t_k is the
    first one ending at or after it, as :meth:`SequencePlan.reference`; after the end, its end state)."""
    dof = plan.dof[arm]
    Q, V, A = np.empty((rows, dof)), np.zeros((rows, dof)), np.zeros((rows, dof))
    t = np.arange(rows) * dt
    inside = t <= plan.duration_s
    pieces = plan.pieces[arm]
    ends = np.array([p.t1_s for p in pieces])
    which = np.minimum(np.searchsorted(ends, t, side="left"), len(pieces) - 1)
    for i, piece in enumerate(pieces):
        idx = np.flatnonzero(inside & (which == i))
        if idx.size == 0:
            continue
        j = piece.robots.index(arm)
        lo = sum(plan.dof[r] for r in piece.robots[:j])
        local = np.clip(t[idx] - piece.t0_s, 0.0, float(piece.trajectory.duration))
        q, qd, qdd = _piece_at(piece.trajectory, local)
        Q[idx], V[idx], A[idx] = q[:, lo:lo + dof], qd[:, lo:lo + dof], qdd[:, lo:lo + dof]
    bad = ~(np.isfinite(Q[inside]).all(axis=1) & np.isfinite(V[inside]).all(axis=1)
            & np.isfinite(A[inside]).all(axis=1))
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise TrackingError(f"tick {k}: the reference of {arm} at t = {k * dt:.3f} s is not finite", tick=k,
                            constraint="input", hint="the planned trajectory became NaN/inf")
    q_end, v_end, _ = plan.reference(arm, plan.duration_s)  # after the end: its end state (a plan ends at
    Q[~inside], V[~inside], A[~inside] = q_end, v_end, 0.0  # rest; a hand-made one may not)
    return Q, V, A


def _integrate(v0: np.ndarray, q0: np.ndarray, a: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Velocities and positions at ticks 0 .. len(a) of constant accelerations ``a`` per tick (exact)."""
    v = np.empty((a.shape[0] + 1, a.shape[1]))
    q = np.empty_like(v)
    v[0], q[0] = v0, q0
    v[1:] = v0 + np.cumsum(a, axis=0) * dt
    q[1:] = q0 + np.cumsum(v[:-1] * dt + 0.5 * a * dt**2, axis=0)
    return v, q


def _bumps(length: int) -> np.ndarray:
    """(2, length) triangles of unit height over the first and the second half of ``length`` ticks."""
    half = length // 2
    out = np.zeros((2, length))
    for i, (lo, hi) in enumerate(((0, half), (half, length))):
        m = hi - lo
        x = (np.arange(m) + 0.5) / m
        out[i, lo:hi] = 1.0 - np.abs(2.0 * x - 1.0)
    return out


def _correction(errors: np.ndarray, bumps: np.ndarray, until: int, dt: float) -> np.ndarray | None:
    """Bump amplitudes (2, n) that cancel the velocity and position ``errors`` (2, n) at ``until`` ticks
    after the start of the bumps (they end at or before it); None when degenerate."""
    ticks = np.arange(bumps.shape[1])
    effect = np.array([bumps.sum(axis=1) * dt, (bumps * (until - ticks - 0.5)).sum(axis=1) * dt**2])  # (v; q)
    if abs(np.linalg.det(effect)) < 1e-18:
        return None
    return np.linalg.solve(effect, -errors)


def _anchor(a_s: np.ndarray, y_state: tuple[np.ndarray, np.ndarray], plan_state: tuple[np.ndarray, np.ndarray],
            k: int, left: int, right: int, cols: slice, limits: JointLimits, dt: float, end: bool = False) -> None:
    """Make the reference pass the plan's state at tick ``k`` exactly (joints ``cols``): a correction of
    two triangles on each side (``left``, ``right`` ticks; Σ = −(velocity error), Σ·lever = −(position
    error)) added to ``a_s`` in place, unless it would leave the acceleration or jerk limits (that joint
    then keeps the centred filter's small shift there). ``end``: ``k`` is the plan's end, held after it."""
    v_y, q_y = y_state
    v_p, q_p = plan_state
    v, q = _integrate(v_y[0], q_y[0], a_s, dt)
    seg = a_s[k - left:k + right, cols].copy()
    b_l, b_r = _bumps(left), _bumps(right)
    al = _correction(np.array([v[k, cols] - v_p[k, cols], q[k, cols] - q_p[k, cols]]), b_l, left, dt)
    # after the right side: the filtered reference again, without its position offset at k
    off = q_y[k, cols] - q_p[k, cols]
    e = k + right
    if al is None:
        return
    seg[:left] += (al.T @ b_l).T
    v2, q2 = _integrate(v[k - left, cols], q[k - left, cols], seg, dt)
    if end:  # the end state: the plan's own, held
        target = (v_p[e, cols], q_p[e, cols])
    else:
        target = (v_y[e, cols], q_y[e, cols] - off)
    ar = _correction(np.array([v2[-1] - target[0], q2[-1] - target[1]]), b_r, right, dt)
    if ar is None:
        return
    seg[left:] += (ar.T @ b_r).T
    a_max = np.asarray(limits.a_max, float)[cols]
    prev = a_s[k - left - 1, cols] if k - left >= 1 else seg[0]
    nxt = a_s[k + right, cols] if k + right < a_s.shape[0] else seg[-1]
    steps = np.abs(np.diff(np.vstack((prev, seg, nxt)), axis=0)).max(axis=0)
    v_seg, _ = _integrate(v[k - left, cols], q[k - left, cols], seg, dt)
    ok = (np.abs(seg) <= a_max).all(axis=0)  # per joint: a joint whose correction would not fit keeps
    ok &= (np.abs(v_seg) <= np.maximum(np.asarray(limits.v_max, float)[cols],  # the centred filter's
                                       np.abs(v[k - left:k + right + 1, cols]).max(axis=0))).all(axis=0)
    if limits.j_max is not None:             # small shift at this via-point
        ok &= steps <= np.asarray(limits.j_max, float)[cols] * dt + 1e-9
    block = a_s[k - left:k + right, cols]
    block[:, ok] = seg[:, ok]
    a_s[k - left:k + right, cols] = block


def _via_ticks(plan: SequencePlan, arms: list[str], end: int, dt: float) -> list[tuple[int, str]]:
    """(tick, arm) of every via-point of the tracked arms and of their end state (tick ``end``), by time."""
    out = {(int(round(v.time_s / dt)), v.robot) for st in plan.steps for v in st.via_points if v.robot in arms}
    out = {(k, a) for k, a in out if k < end - MIN_ANCHOR_TICKS}  # the end's anchor covers those at the end
    return sorted(out | {(end, arm) for arm in arms})


def _contact_ticks(plan: SequencePlan, arms: list[str], dt: float) -> set[tuple[int, str]]:
    """(tick, arm) of the via-points where a tracked arm hits something (``CONTACT_EVENTS``): the tick
    whose interval holds the contact instant."""
    return {(max(int(math.ceil(v.time_s / dt - 1e-9)) - 1, 0), v.robot) for st in plan.steps
            for v in st.via_points if v.robot in arms and v.event in CONTACT_EVENTS}


def execution_reference(plan: SequencePlan, arms: list[str], limits: JointLimits, dt: float) -> ExecutionReference:
    """The execution reference of ``arms`` (stacked in this order; ``limits`` stacked alike).

    Args:
        plan: The planned sequence.
        arms: The tracked arms, in stacking order.
        limits: Their stacked joint limits (``j_max`` None: no smoothing, the tick-averaged plan).
        dt: Tick [s].

    Raises:
        TrackingError: The plan is not finite at some tick (``constraint="input"``, ``tick`` set).
    """
    t_end = plan.duration_s
    rows = int(math.floor(t_end / dt + 1e-9)) + 2  # through the first tick after the end
    sampled = [_sample(plan, arm, rows, dt) for arm in arms]
    q_plan, v_plan = np.hstack([s[0] for s in sampled]), np.hstack([s[1] for s in sampled])
    a = np.diff(v_plan, axis=0) / dt  # step 1: tick-averaged acceleration, rows - 1 ticks
    n = a.shape[1]
    w = smoothing_window(limits, dt)
    span = int(round(ANCHOR_SPAN_S / dt))
    tail = int(w.max()) // 2 + 1 + span  # room for the final state's anchor
    slices, i = {}, 0
    for arm in arms:
        slices[arm] = slice(i, i + plan.dof[arm])
        i += plan.dof[arm]
    contacts = _contact_ticks(plan, arms, dt)
    a_s = np.empty((a.shape[0] + tail, n))
    for arm in arms:
        cuts = sorted(k for k, who in contacts if who == arm)
        for j in range(slices[arm].start, slices[arm].stop):
            a_s[:, j] = _box_split(a[:, j], int(w[j]), tail, cuts)
    y_state = _integrate(v_plan[0], q_plan[0], a_s, dt)
    pad = a_s.shape[0] + 1 - rows
    plan_state = (np.vstack((v_plan, np.tile(v_plan[-1], (pad, 1)))),
                  np.vstack((q_plan, np.tile(q_plan[-1], (pad, 1)))))
    vias = sorted(set(_via_ticks(plan, arms, rows - 1, dt)))
    for k, arm in vias:
        same = [kk for kk, aa in vias if aa == arm]
        pos = same.index(k)
        before = k - same[pos - 1] if pos > 0 else k
        after = same[pos + 1] - k if pos + 1 < len(same) else a_s.shape[0] - k
        left, right = min(span, before // 2), min(span, after // 2)
        if (k, arm) not in contacts and min(left, right) >= MIN_ANCHOR_TICKS and k + right <= a_s.shape[0]:
            _anchor(a_s, y_state, plan_state, k, left, right, slices[arm], limits, dt, end=k == rows - 1)
    v, q = _integrate(v_plan[0], q_plan[0], a_s, dt)
    qdd = np.vstack((a_s, np.zeros((1, n))))
    a_plan = np.hstack([s[2] for s in sampled])
    for k, arm in contacts:  # the tick of a contact commands the approach's acceleration up to the contact
        qdd[k, slices[arm]] = a_plan[k, slices[arm]]
    return ExecutionReference(dt, q, v, qdd, w)
