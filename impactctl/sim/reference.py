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

import numpy as np

from impactctl.plan_types import SequencePlan
from impactctl.sim.plan_rows import PlanRows
from impactctl.sim.smoothing import ANCHOR_SPAN_S, CONTACT_EVENTS, SmoothedReference
from impactctl.types import JointLimits

__all__ = ["ANCHOR_SPAN_S", "CONTACT_EVENTS", "REFERENCE_BLOCK", "ExecutionReference", "execution_reference",
           "smoothing_window"]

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
        self._smooth = (SmoothedReference(self.plan, self._rows, self.limits, self.window_ticks, self.dt)
                        if self.jerk_limited else None)
        self.k0 = self.k1 = 0
        self.q, self.qd, self.qdd = (np.zeros((0, self.n)) for _ in range(3))
        self._block = np.zeros((0, 3 * self.n))
        self._last: tuple[np.ndarray, np.ndarray] | None = None
        self._held: np.ndarray | None = None  # [q; q̇; 0] of the held end state (fill_stacked after the end)

    @property
    def duration_s(self) -> float:
        """Time of the last row [s] (the held state after it)."""
        return (self.ticks - 1) * self.dt

    def tick(self, t: float) -> int:
        """The row of time ``t`` [s] (the nearest tick)."""
        return int(round(t / self.dt))

    def _next(self) -> None:
        b0, b1 = self.k1, min(self.k1 + REFERENCE_BLOCK, self.ticks)
        parts = self._smooth.block(b0, b1) if self._smooth is not None else self._rows.rows(b0, b1)
        self.k0, self.k1 = b0, b1
        # rows [q; q̇; q̈] (fill_stacked: one copy a tick); q, q̇, q̈ are views of it (the block is held once),
        # read-only like it: at() hands out its rows, which no caller may write into
        n = self.n
        self._block = np.hstack(parts)
        self._block.setflags(write=False)
        self.q, self.qd, self.qdd = self._block[:, :n], self._block[:, n:2 * n], self._block[:, 2 * n:]
        if b1 == self.ticks:
            self._last = (self.q[-1], self.qd[-1])
            self._held = np.concatenate((self._last[0], self._last[1], np.zeros(n)))

    def at(self, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, q̇, q̈) at tick ``k`` [rad, rad/s, rad/s²]: read-only rows of the current block (writing into one
        raises ValueError; ticks are meant to be read in order; going back restarts the evaluation from the
        start)."""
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

    def fill_stacked(self, t: float, out: np.ndarray) -> None:
        """:meth:`fill` into one vector ``out`` = [q_ref; q̇_ref; q̈_ref] (3 n entries; the runner's tick buffer):
        within the current block one row copy, the same values."""
        k = int(round(t / self.dt))  # (self.tick(t), inline: the 1 kHz path)
        if self.k0 <= k < self.k1:
            out[:] = self._block[k - self.k0]
            return
        if k >= self.ticks and self._held is not None:  # the held end state (at's), one row copy
            out[:] = self._held
            return
        k = max(k, 0)
        n = self.n
        out[:n], out[n:2 * n], out[2 * n:] = self.at(k)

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
