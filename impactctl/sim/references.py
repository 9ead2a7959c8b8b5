"""The tick loop's bookkeeping in blocks: the references it tracks and the tracking errors it keeps.

:class:`References` evaluates every arm's reference ``REFERENCE_BLOCK`` ticks at a time (one vectorised
polynomial evaluation per piece instead of one per arm and tick: 37 → 3 µs per tick on
``tasks/box_grab_toss.yaml``); :class:`ErrorLog` keeps, per tick and arm, the largest tracking error over the
arm's joints (a step's maximum is exactly the per-joint one; a long run keeps 1/7 of the numbers).
"""

from __future__ import annotations

import numpy as np

from impactctl.plan_types import SequencePlan
from impactctl.steering.trajectory import Trajectory

#: Ticks evaluated (references) or buffered (errors) at once: 3 x 256 x n floats.
REFERENCE_BLOCK = 256

__all__ = ["REFERENCE_BLOCK", "ErrorLog", "References"]


class References:
    """Every arm's reference at tick k (t = k dt), evaluated ``REFERENCE_BLOCK`` ticks at a time.

    Same values as :meth:`SequencePlan.reference` (time clamped to [0, duration], first piece whose end is
    at or after t, zero acceleration once the plan is over), bit for bit the values a per-tick evaluation
    gives: a block evaluates each (stacked) piece once, vectorised over its ticks, instead of one
    polynomial evaluation per arm and tick.
    """

    def __init__(self, plan: SequencePlan, slices: dict[str, slice], dt: float, n: int) -> None:
        self.plan, self.slices, self.dt = plan, slices, dt
        self.names = list(plan.arm_names)
        self.ends = {a: np.array([p.t1_s for p in plan.pieces[a]]) for a in self.names}
        self.local: dict[str, list[slice]] = {}
        for a in self.names:
            rows = []
            for piece in plan.pieces[a]:
                i = piece.robots.index(a)
                start = sum(plan.dof[r] for r in piece.robots[:i])
                rows.append(slice(start, start + plan.dof[a]))
            self.local[a] = rows
        self.k0 = self.k1 = 0
        self.q, self.qd, self.qdd = (np.zeros((REFERENCE_BLOCK, n)) for _ in range(3))

    def at(self, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q_ref, qd_ref, qdd_ref) at tick ``k`` [rad, rad/s, rad/s²]: read-only rows of the current block."""
        if not self.k0 <= k < self.k1:
            self._evaluate(k)
        j = k - self.k0
        return self.q[j], self.qd[j], self.qdd[j]

    def fill(self, t: float, q_ref: np.ndarray, qd_ref: np.ndarray, qdd_ref: np.ndarray) -> None:
        """Write the reference at time ``t`` [s] (its nearest tick) into the stacked vectors, in place (the
        interface of :class:`impactctl.sim.reference.ExecutionReference`)."""
        q_ref[:], qd_ref[:], qdd_ref[:] = self.at(int(round(t / self.dt)))

    def _evaluate(self, k0: int) -> None:
        plan = self.plan
        t = np.arange(k0, k0 + REFERENCE_BLOCK) * self.dt
        after_end = t >= plan.duration_s  # holding the end state: zero acceleration
        t = np.minimum(np.maximum(t, 0.0), plan.duration_s)
        for a in self.names:
            pieces, s = plan.pieces[a], self.slices[a]
            idx = np.minimum(np.searchsorted(self.ends[a], t, side="left"), len(pieces) - 1)
            for i in np.unique(idx):
                rows = idx == i
                tr = pieces[i].trajectory
                local = np.minimum(np.maximum(t[rows] - pieces[i].t0_s, 0.0), float(tr.duration))
                if isinstance(tr, Trajectory):
                    q, qd, qdd = tr.at_time(local)
                else:  # any other reference with a scalar at_time(t) -> (q, qd, qdd)
                    q, qd, qdd = (np.array(v) for v in zip(*(tr.at_time(float(x)) for x in local), strict=True))
                loc = self.local[a][i]
                self.q[rows, s], self.qd[rows, s], self.qdd[rows, s] = q[:, loc], qd[:, loc], qdd[:, loc]
            self.qdd[after_end, s] = 0.0
        self.k0, self.k1 = k0, k0 + REFERENCE_BLOCK


class ErrorLog:
    """Per tick and arm, the largest |e_q| [rad] and |e_q̇| [rad/s] over the arm's joints.

    Each tick's errors are written into a block of ``REFERENCE_BLOCK`` rows, reduced per arm when the
    block is full: a long run keeps one number per arm and tick instead of one per joint (a 40-pair task
    file simulates ~140 s: 2 MB instead of 15 MB), and a step's maximum is exactly the same.
    """

    def __init__(self, cap: int, n: int, slices: list[slice]) -> None:
        self.slices = slices
        self.q = np.zeros((cap, len(slices)))
        self.qd = np.zeros((cap, len(slices)))
        self._bq = np.zeros((REFERENCE_BLOCK, n))
        self._bqd = np.zeros((REFERENCE_BLOCK, n))
        self._k0 = 0  # first tick of the current block
        self.ticks = 0

    def record(self, k: int, q: np.ndarray, q_ref: np.ndarray, qd: np.ndarray, qd_ref: np.ndarray) -> np.ndarray:
        """Store tick ``k``'s errors (ticks in order from 0); returns e_q [rad] of this tick (a view)."""
        j = k - self._k0
        if j == REFERENCE_BLOCK:
            self._reduce()
            j = 0
        e_q = np.subtract(q, q_ref, out=self._bq[j])
        np.subtract(qd, qd_ref, out=self._bqd[j])
        self.ticks = k + 1
        return e_q

    def _reduce(self) -> None:
        m = self.ticks - self._k0
        for col, s in enumerate(self.slices):
            self.q[self._k0:self.ticks, col] = np.abs(self._bq[:m, s]).max(axis=1)
            self.qd[self._k0:self.ticks, col] = np.abs(self._bqd[:m, s]).max(axis=1)
        self._k0 = self.ticks

    def finish(self) -> tuple[np.ndarray, np.ndarray]:
        """(|e_q|, |e_q̇|) per tick (rows) and arm (columns), for the ticks recorded."""
        self._reduce()
        return self.q[:self.ticks], self.qd[:self.ticks]
