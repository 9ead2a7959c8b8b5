"""Steps 1–4 of the execution reference (:mod:`impactctl.sim.reference`, whose module doc states them),
produced block by block in time order.

A window of the filtered accelerations runs ``2 ANCHOR_SPAN_S`` ahead of the block being produced; the
via-points' corrections (step 3) are applied in that window before the block is integrated (step 4). The
moving average and both integrations continue their running sums from block to block, the very additions
a whole-timeline computation makes, so the blocks are bit for bit the reference built at once.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from impactctl.plan_types import SequencePlan
from impactctl.sim.plan_rows import PlanRows
from impactctl.types import JointLimits

__all__ = ["ANCHOR_SPAN_S", "CONTACT_EVENTS", "MIN_ANCHOR_TICKS", "SmoothedReference"]

#: Longest stretch on either side of a via-point over which its anchoring correction is spread [s].
ANCHOR_SPAN_S = 0.1
#: Via-point events at which the arm hits something: the plan's acceleration step there is kept (the
#: filter is split at them), so the arm arrives exactly as planned; the contact disturbs it anyway.
CONTACT_EVENTS = ("impact", "contact")
#: Shortest such stretch [ticks] (closer via-points keep the centred filter's small shift).
MIN_ANCHOR_TICKS = 8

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


class SmoothedReference:
    """The jerk-limited execution reference (:mod:`impactctl.sim.reference`, steps 1–4), block by block: a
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
        return self._differences(V)[:, cols]

    def _differences(self, V: np.ndarray) -> np.ndarray:
        """Step 1 on the plan's velocities at consecutive ticks (rows): (q̇(t_{k+1}) − q̇(t_k)) / dt."""
        return np.diff(V, axis=0) / self.dt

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
        # one evaluation of the plan for both: its velocities at r0 .. r1 (step 1) and its states at g0 .. g1 − 1
        # (r0 <= g0; the states may reach past r1 after the plan's end); each tick's values are the same
        # whatever the range evaluated (PlanRows)
        top = max(r1 + 1, g1)
        Qr, Vr, _ = self.rows_of.rows(r0, top)
        a = self._differences(Vr[:r1 + 1 - r0]) if r1 > r0 else np.zeros((0, self.rows_of.n))
        new = np.empty((g1 - g0, self.rows_of.n))
        for f in self.filters:
            new[:, f.cols] = f.rows(g0, g1, a[:, f.cols], r0)
        V, Q, self.y = _run(self.y, new, self.start, self.dt)
        Qp, Vp = Qr[g0 - r0:g1 - r0], Vr[g0 - r0:g1 - r0]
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
