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
from collections import deque
from dataclasses import dataclass

import numpy as np

from impactctl.plan_types import SequencePlan
from impactctl.sim.plan_rows import PlanRows
from impactctl.types import JointLimits

__all__ = ["ANCHOR_SPAN_S", "CONTACT_EVENTS", "REFERENCE_BLOCK", "ExecutionReference", "execution_reference",
           "smoothing_window"]

#: Longest stretch on either side of a via-point over which its anchoring correction is spread [s].
ANCHOR_SPAN_S = 0.1
#: Via-point events at which the arm hits something: the plan's acceleration step there is kept (the
#: filter is split at them), so the arm arrives exactly as planned; the contact disturbs it anyway.
CONTACT_EVENTS = ("impact", "contact")
#: Shortest such stretch [ticks] (closer via-points keep the centred filter's small shift).
MIN_ANCHOR_TICKS = 8
#: Ticks of the reference computed at once (3 x 1024 x n floats; a long run's memory does not grow with it).
REFERENCE_BLOCK = 1024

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



#: An integration's state at a row: (running Σa, running Σ of the position increments, q̇, q).
_State = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def _run(state: _State, a: np.ndarray, start: tuple[np.ndarray, np.ndarray], dt: float
         ) -> tuple[np.ndarray, np.ndarray, _State]:
    """:func:`_integrate` of the whole timeline continued over the next rows ``a``: from ``state`` = (running
    Σa, running Σ of the position increments, q̇, q at this row), the states at this row and the ``len(a)``
    next ones, and the state after them. The running sums continue the very additions a whole-timeline
    integration makes, so a block-by-block reference is bit for bit the one built at once."""
    s_a, s_q, v, q = state
    v0, q0 = start
    m = a.shape[0]
    V, Q = np.empty((m + 1, v.size)), np.empty((m + 1, v.size))
    V[0], Q[0] = v, q
    if m:
        S = np.cumsum(np.vstack((s_a, a)), axis=0)
        V[1:] = v0 + S[1:] * dt
        T = np.cumsum(np.vstack((s_q, V[:-1] * dt + 0.5 * a * dt**2)), axis=0)
        Q[1:] = q0 + T[1:]
        s_a, s_q = S[-1], T[-1]
    return V, Q, (s_a, s_q, V[-1], Q[-1])


class _Filter:
    """Step 2 for the joints ``cols`` of one arm that share the window ``w``: the centred moving average
    of their tick-averaged accelerations, piece by piece between the arm's contact ticks (a piece that ends
    at a contact is closed by its mirrored edge constant, the last one by the plan at rest), streamed: each
    call gives the next rows, continuing the running sum of the average."""

    def __init__(self, cols: np.ndarray, w: int, pieces: list[tuple[int, int, bool]], edges: list[np.ndarray],
                 length: int) -> None:
        self.cols, self.w, self.h = cols, w, w // 2
        self.pieces, self.edges, self.length = pieces, edges, length  # edges: (2, len(cols)) per piece
        self.p, self.i0, self.carry = 0, 0, np.zeros(cols.size)

    def rows(self, g0: int, g1: int, a: np.ndarray, a0: int) -> np.ndarray:
        """Filtered rows g0 .. g1 − 1 (following the previous call's); ``a``: tick-averaged accelerations of
        these columns from row ``a0`` on, covering [g0 − h, g1 + h) within the plan."""
        out = np.zeros((g1 - g0, self.cols.size))
        h, g = self.h, g0
        while g < g1 and self.p < len(self.pieces):
            lo, hi, closed = self.pieces[self.p]
            stop = hi if closed else self.length
            if g >= stop:
                self.p, self.i0, self.carry = self.p + 1, 0, np.zeros(self.cols.size)
                continue
            ge = min(g1, stop)
            if h == 0:
                inner = min(ge, hi)
                if inner > g:
                    out[g - g0:inner - g0] = a[g - a0:inner - a0]
            else:
                m, i_a, i_b = hi - lo, g - lo, ge - lo
                P = np.empty((i_b - i_a + 2 * h, self.cols.size))  # the padded piece, indices i_a .. i_b + 2h
                j = np.arange(i_a, i_b + 2 * h)
                head, body = j < h, (j >= h) & (j < h + m)
                P[head] = self.edges[self.p][0]
                P[~head & ~body] = self.edges[self.p][1] if closed else 0.0
                if body.any():
                    src = lo + j[body] - h
                    P[body] = a[src - a0]
                c = np.cumsum(np.vstack((self.carry, P)), axis=0)
                out[g - g0:ge - g0] = (c[2 * h + 1:2 * h + 1 + i_b - i_a] - c[:i_b - i_a]) / self.w
                self.carry = c[i_b - i_a]
            g = ge
        return out


@dataclass(frozen=True)
class _Anchor:
    """Step 3 at tick ``tick`` of ``arm``: ``left``/``right`` ticks of correction; ``end``: the plan's end."""

    tick: int
    arm: str
    left: int
    right: int
    end: bool


class _Smoothed:
    """The jerk-limited execution reference (module doc, steps 1-4), produced block by block in order: a
    window of the filtered accelerations ``2 ANCHOR_SPAN_S`` ahead of the block, where the via-points'
    corrections are applied before the block is integrated."""

    def __init__(self, plan: SequencePlan, rows_of: PlanRows, limits: JointLimits, w: np.ndarray,
                 dt: float) -> None:
        self.rows_of, self.limits, self.dt = rows_of, limits, dt
        arms, self.slices = rows_of.arms, rows_of.slices
        n = rows_of.n
        self.rows = int(math.floor(plan.duration_s / dt + 1e-9)) + 2  # through the first tick after the end
        self.na = self.rows - 1  # tick-averaged accelerations
        self.span = int(round(ANCHOR_SPAN_S / dt))
        self.halo = int(w.max()) // 2
        self.length = self.na + self.halo + 1 + self.span  # rows of accelerations (room for the end's anchor)
        q0, v0, _ = rows_of.rows(0, 1)
        self.start = (v0[0], q0[0])
        self.out: _State = (np.zeros(n), np.zeros(n), v0[0], q0[0])  # integration states: the output's and
        self.y: _State = self.out                                     # the unanchored filtered reference's
        contacts = _contact_ticks(plan, arms, dt)
        self.contacts = sorted(contacts)
        self.filters = []
        for arm in arms:
            cuts = sorted(k for k, who in contacts if who == arm)
            bounds = [0] + [k for k in cuts if 0 < k < self.na] + [self.na]
            pieces = [(lo, hi, i < len(bounds) - 2) for i, (lo, hi) in enumerate(zip(bounds[:-1], bounds[1:],
                                                                                    strict=True))]
            cols_all = np.arange(self.slices[arm].start, self.slices[arm].stop)
            for width in sorted(set(int(x) for x in w[cols_all])):
                cols = cols_all[w[cols_all] == width]
                self.filters.append(_Filter(cols, width, pieces, [self._edges(lo, hi, cols, width // 2)
                                                                  for lo, hi, _ in pieces], self.length))
        vias = sorted(set(_via_ticks(plan, arms, self.rows - 1, dt)))
        self.anchors: dict[str, deque[_Anchor]] = {arm: deque() for arm in arms}
        for k, arm in vias:
            same = [kk for kk, aa in vias if aa == arm]
            pos = same.index(k)
            before = k - same[pos - 1] if pos > 0 else k
            after = same[pos + 1] - k if pos + 1 < len(same) else self.length - k
            left, right = min(self.span, before // 2), min(self.span, after // 2)
            if (k, arm) not in contacts and min(left, right) >= MIN_ANCHOR_TICKS and k + right <= self.length:
                self.anchors[arm].append(_Anchor(k, arm, left, right, k == self.rows - 1))
        self.w0 = self.w1 = 0  # the window: rows w0 .. w1 − 1 of the accelerations and states below
        self.a_s = np.zeros((0, n))                                   # filtered (and anchored) accelerations
        self.vy, self.qy, self.vp, self.qp = (np.zeros((0, n)) for _ in range(4))  # unanchored; the plan's

    def _accelerations(self, r0: int, r1: int, cols: np.ndarray | slice) -> np.ndarray:
        """Step 1 at ticks r0 .. r1 − 1 (within the plan): (q̇(t_{k+1}) − q̇(t_k)) / dt."""
        _, V, _ = self.rows_of.rows(r0, r1 + 1)
        return (np.diff(V, axis=0) / self.dt)[:, cols]

    def _edges(self, lo: int, hi: int, cols: np.ndarray, h: int) -> np.ndarray:
        """(2, len(cols)): the constants padded before the piece [lo, hi) and after it (:func:`_edge`)."""
        if h == 0 or hi <= lo:
            return np.zeros((2, cols.size))
        head = self._accelerations(lo, min(lo + h, hi), cols)
        tail = self._accelerations(max(hi - h, lo), hi, cols)[::-1]
        return np.array([[_edge(np.ascontiguousarray(x[:, i]), h) for i in range(cols.size)] for x in (head, tail)])

    def _extend(self, need: int) -> None:
        """Filter rows w1 .. need − 1 into the window (with their unanchored and planned states)."""
        g0, g1 = self.w1, min(need, self.length)
        if g1 <= g0:
            return
        r0, r1 = max(g0 - self.halo, 0), min(g1 + self.halo, self.na)
        a = self._accelerations(r0, r1, slice(None)) if r1 > r0 else np.zeros((0, self.rows_of.n))
        new = np.empty((g1 - g0, self.rows_of.n))
        for f in self.filters:
            new[:, f.cols] = f.rows(g0, g1, a[:, f.cols], r0)
        V, Q, self.y = _run(self.y, new, self.start, self.dt)
        Qp, Vp, _ = self.rows_of.rows(g0, g1)
        self.a_s = np.vstack((self.a_s, new))
        self.vy, self.qy = np.vstack((self.vy, V[:-1])), np.vstack((self.qy, Q[:-1]))
        self.vp, self.qp = np.vstack((self.vp, Vp)), np.vstack((self.qp, Qp))
        self.w1 = g1

    def block(self, b0: int, b1: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, q̇, q̈) at rows b0 .. b1 − 1 (b0: the previous block's end; rows up to ``length`` inclusive)."""
        self._extend(b1 + 2 * self.span + 2)
        for queue in self.anchors.values():
            while queue and queue[0].tick - queue[0].left < b1:
                self._anchor(queue.popleft(), b0)
        inner = min(b1, self.length) - b0
        V, Q, state = _run(self.out, self.a_s[b0 - self.w0:b0 - self.w0 + inner], self.start, self.dt)
        self.out = state
        qdd = np.zeros((b1 - b0, self.rows_of.n))
        qdd[:inner] = self.a_s[b0 - self.w0:b0 - self.w0 + inner]
        for k, arm in self.contacts:  # the tick of a contact commands the approach's acceleration
            if b0 <= k < b1:
                qdd[k - b0, self.slices[arm]] = self.rows_of.rows(k, k + 1)[2][0, self.slices[arm]]
        keep = max(b1 - 1 - self.w0, 0)  # the row before the next block stays (a correction's jerk check)
        self.a_s, self.vy, self.qy, self.vp, self.qp = (x[keep:] for x in (self.a_s, self.vy, self.qy, self.vp,
                                                                          self.qp))
        self.w0 += keep
        return Q[:b1 - b0], V[:b1 - b0], qdd

    def _anchor(self, an: _Anchor, b0: int) -> None:
        """Step 3 at ``an``: two triangles on each side (Σ = −(velocity error), Σ·lever = −(position error))
        make the reference pass the plan's state at the tick exactly, unless a joint's correction would
        leave the acceleration, velocity or jerk limits (that joint keeps the filter's small shift there)."""
        k, left, right, dt, w0 = an.tick, an.left, an.right, self.dt, self.w0
        cols, lim = self.slices[an.arm], self.limits
        V, Q, _ = _run(self.out, self.a_s[b0 - w0:k + right - w0], self.start, dt)  # rows b0 .. k + right
        v, q = V[:, cols], Q[:, cols]
        seg = self.a_s[k - left - w0:k + right - w0, cols].copy()
        b_l, b_r = _bumps(left), _bumps(right)
        al = _correction(np.array([v[k - b0] - self.vp[k - w0, cols], q[k - b0] - self.qp[k - w0, cols]]), b_l,
                         left, dt)
        off = self.qy[k - w0, cols] - self.qp[k - w0, cols]  # after the right side: the filtered reference
        e = k + right                                         # again, without its position offset at k
        if al is None:
            return
        seg[:left] += (al.T @ b_l).T
        v2, q2 = _integrate(v[k - left - b0], q[k - left - b0], seg, dt)
        if an.end:  # the end state: the plan's own, held
            target = (self.vp[e - w0, cols], self.qp[e - w0, cols])
        else:
            target = (self.vy[e - w0, cols], self.qy[e - w0, cols] - off)
        ar = _correction(np.array([v2[-1] - target[0], q2[-1] - target[1]]), b_r, right, dt)
        if ar is None:
            return
        seg[left:] += (ar.T @ b_r).T
        a_max = np.asarray(lim.a_max, float)[cols]
        prev = self.a_s[k - left - 1 - w0, cols] if k - left >= 1 else seg[0]
        nxt = self.a_s[k + right - w0, cols] if k + right < self.length else seg[-1]
        steps = np.abs(np.diff(np.vstack((prev, seg, nxt)), axis=0)).max(axis=0)
        v_seg, _ = _integrate(v[k - left - b0], q[k - left - b0], seg, dt)
        ok = (np.abs(seg) <= a_max).all(axis=0)  # per joint: a joint whose correction would not fit keeps
        ok &= (np.abs(v_seg) <= np.maximum(np.asarray(lim.v_max, float)[cols],  # the filter's small shift
                                           np.abs(v[k - left - b0:k + right + 1 - b0]).max(axis=0))).all(axis=0)
        if lim.j_max is not None:
            ok &= steps <= np.asarray(lim.j_max, float)[cols] * dt + 1e-9
        block = self.a_s[k - left - w0:k + right - w0, cols]
        block[:, ok] = seg[:, ok]
        self.a_s[k - left - w0:k + right - w0, cols] = block


class ExecutionReference:
    """The stacked reference of all tracked arms on the tick grid t_k = k dt, evaluated ``REFERENCE_BLOCK``
    ticks at a time as the run reaches them (memory flat in the plan's length).

    ``jerk_limited`` (the runner's default): the execution reference of the module doc. Without it, the plan
    itself on the ticks (time clamped to [0, duration], zero acceleration from the end on), for
    comparisons (``benchmarks/tracking.py --plan-reference``). After the last row (:attr:`ticks`) the
    reference holds its last position and velocity (zero for a plan that ends at rest) with zero
    acceleration, as :meth:`SequencePlan.reference` holds the end state.

    Attributes:
        dt: Tick [s].
        ticks: Number of rows before the held state.
        window_ticks: (n,) moving-average window W_j of every joint [ticks] (1: no smoothing).
    """

    def __init__(self, plan: SequencePlan, arms: list[str], limits: JointLimits, dt: float,
                 jerk_limited: bool = True) -> None:
        self.plan, self.arms, self.limits, self.dt, self.jerk_limited = plan, list(arms), limits, dt, jerk_limited
        self._rows = PlanRows(plan, self.arms, dt, "end_state" if jerk_limited else "clamp")
        self._rows.check_finite()
        self.n = self._rows.n
        self.window_ticks = smoothing_window(limits, dt) if jerk_limited else np.ones(self.n, dtype=int)
        rows = int(math.floor(plan.duration_s / dt + 1e-9)) + 2
        self.ticks = (rows - 1 + int(self.window_ticks.max()) // 2 + 1 + int(round(ANCHOR_SPAN_S / dt)) + 1
                      if jerk_limited else rows)
        self._restart()

    def _restart(self) -> None:
        self._smooth = (_Smoothed(self.plan, self._rows, self.limits, self.window_ticks, self.dt)
                        if self.jerk_limited else None)
        self.k0 = self.k1 = 0
        self.q, self.qd, self.qdd = (np.zeros((0, self.n)) for _ in range(3))
        self._last: tuple[np.ndarray, np.ndarray] | None = None

    @property
    def duration_s(self) -> float:
        """Time of the last row [s] (the held state after it)."""
        return (self.ticks - 1) * self.dt

    def tick(self, t: float) -> int:
        """The row of time ``t`` [s] (the nearest tick)."""
        return int(round(t / self.dt))

    def _next(self) -> None:
        b0, b1 = self.k1, min(self.k1 + REFERENCE_BLOCK, self.ticks)
        if self._smooth is not None:
            self.q, self.qd, self.qdd = self._smooth.block(b0, b1)
        else:
            self.q, self.qd, self.qdd = self._rows.rows(b0, b1)
        self.k0, self.k1 = b0, b1
        if b1 == self.ticks:
            self._last = (self.q[-1].copy(), self.qd[-1].copy())

    def at(self, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, q̇, q̈) at tick ``k`` [rad, rad/s, rad/s²]: read-only rows of the current block (ticks are
        meant to be read in order; going back restarts the evaluation from the start)."""
        k = max(k, 0)
        if k < self.k0:
            self._restart()
        if k >= self.ticks:
            while self._last is None:
                self._next()
            return self._last[0], self._last[1], np.zeros(self.n)
        while k >= self.k1:
            self._next()
        j = k - self.k0
        return self.q[j], self.qd[j], self.qdd[j]

    def fill(self, t: float, q_ref: np.ndarray, qd_ref: np.ndarray, qdd_ref: np.ndarray) -> None:
        """Write the reference at time ``t`` [s] (its nearest tick) into the stacked vectors (in place)."""
        q_ref[:], qd_ref[:], qdd_ref[:] = self.at(self.tick(t))

    def table(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, q̇, q̈) at every row, (ticks, n) each: the whole reference at once (tests, plots; its memory
        grows with the plan)."""
        fresh = ExecutionReference.__new__(ExecutionReference)
        fresh.__dict__.update({k: v for k, v in self.__dict__.items()})
        fresh._restart()
        parts = []
        while fresh.k1 < fresh.ticks:
            fresh._next()
            parts.append((fresh.q, fresh.qd, fresh.qdd))
        return tuple(np.vstack([p[i] for p in parts]) for i in range(3))  # type: ignore[return-value]


def execution_reference(plan: SequencePlan, arms: list[str], limits: JointLimits, dt: float,
                        jerk_limited: bool = True) -> ExecutionReference:
    """The execution reference of ``arms`` (stacked in this order; ``limits`` stacked alike).

    Args:
        plan: The planned sequence.
        arms: The tracked arms, in stacking order.
        limits: Their stacked joint limits (``j_max`` None: no smoothing, the tick-averaged plan).
        dt: Tick [s].
        jerk_limited: False: the plan itself on the ticks (:class:`ExecutionReference`).

    Raises:
        TrackingError: The plan is not finite at some tick (``constraint="input"``, ``tick`` set).
    """
    return ExecutionReference(plan, arms, limits, dt, jerk_limited)
