"""The plan on the tick grid: every tracked arm's planned (q, q̇, q̈) at ticks t_k = k dt, a range at a time.

One vectorised polynomial evaluation per piece and range instead of one per arm and tick; the values are
bit for bit those of a per-tick evaluation (the piece of t_k is the first one ending at or after it, as
:meth:`impactctl.plan_types.SequencePlan.reference`). Two conventions for the ends of the plan:

* ``hold="end_state"`` (what the execution reference is built from): t_k ≤ duration is evaluated on its
  piece (the last piece's final acceleration included), later ticks hold the plan's end state
  (``SequencePlan.reference`` at the end: the end position and velocity, zero acceleration);
* ``hold="clamp"`` (the plan itself as the tracker's reference): t_k is clamped to [0, duration] and the
  acceleration is zero from the end on.
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np

from impactctl.errors import TrackingError
from impactctl.plan_types import SequencePlan
from impactctl.steering.trajectory import Trajectory

__all__ = ["Hold", "PlanRows"]

Hold = Literal["end_state", "clamp"]


def _piece_at(tr: Any, local: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q, qd, qdd) of a piece's trajectory at the local times ``local`` (rows): one vectorised call when
    the trajectory takes arrays (:class:`~impactctl.steering.trajectory.Trajectory`), else one per time."""
    if isinstance(tr, Trajectory):
        q, qd, qdd = tr.at_time(local)
        return np.asarray(q, float), np.asarray(qd, float), np.asarray(qdd, float)
    rows = [tuple(np.asarray(x, dtype=float) for x in tr.at_time(float(t))) for t in local]
    if not rows:
        return np.zeros((0, 0)), np.zeros((0, 0)), np.zeros((0, 0))
    return np.array([r[0] for r in rows]), np.array([r[1] for r in rows]), np.array([r[2] for r in rows])


#: Bounds under which a cubic's value, slope and curvature are finite whatever the time in its piece: every
#: coefficient |c| <= COEFF_BOUND and every breakpoint and piece start |t| <= DURATION_BOUND [s] (a local time
#: τ <= 2 DURATION_BOUND) give |q| <= 4 COEFF_BOUND (2 DURATION_BOUND)³ ≈ 3e119 < 1.8e308, the largest float,
#: every partial sum of Horner's rule included.
COEFF_BOUND = 1e100
DURATION_BOUND = 1e6


def _bounded_polynomials(plan: SequencePlan, arms: list[str]) -> bool:
    """Whether every piece of ``arms`` is a :class:`~impactctl.steering.trajectory.Trajectory` whose segments'
    breakpoints and coefficients are finite and within :data:`COEFF_BOUND` / :data:`DURATION_BOUND`, starting
    at a finite time: then every sample of the plan is finite."""
    for a in arms:
        for piece in plan.pieces[a]:
            tr = piece.trajectory
            if not isinstance(tr, Trajectory) or not abs(float(piece.t0_s)) <= DURATION_BOUND:
                return False
            for seg in tr.segments:
                b, c = np.asarray(seg.breaks, float), np.asarray(seg.coeffs, float)
                if not (np.abs(b) <= DURATION_BOUND).all() or not (np.abs(c) <= COEFF_BOUND).all():
                    return False  # (a NaN fails both comparisons)
    return True


class PlanRows:
    """The stacked plan of ``arms`` (in this order) at any range of ticks (module doc)."""

    def __init__(self, plan: SequencePlan, arms: list[str], dt: float, hold: Hold) -> None:
        self.plan, self.arms, self.dt, self.hold = plan, list(arms), dt, hold
        self.n = sum(plan.dof[a] for a in self.arms)
        self.slices: dict[str, slice] = {}
        i = 0
        for a in self.arms:
            self.slices[a] = slice(i, i + plan.dof[a])
            i += plan.dof[a]
        self._ends = {a: np.array([p.t1_s for p in plan.pieces[a]]) for a in self.arms}
        for a, ends in self._ends.items():  # rows() finds each piece's ticks by bisection: the ends must rise
            if not (np.diff(ends) >= 0.0).all():
                raise TrackingError(f"the plan's pieces of {a} are not in time order (ends {ends.tolist()} s)",
                                    tick=0, constraint="input",
                                    hint="a SequencePlan lists each arm's pieces in the order they run")
        self._local: dict[str, list[slice]] = {}  # where the arm sits in each piece's stacked trajectory
        for a in self.arms:
            cols = []
            for piece in plan.pieces[a]:
                j = piece.robots.index(a)
                lo = sum(plan.dof[r] for r in piece.robots[:j])
                cols.append(slice(lo, lo + plan.dof[a]))
            self._local[a] = cols
        self._end = {a: plan.reference(a, plan.duration_s)[:2] for a in self.arms} if hold == "end_state" else {}

    def rows(self, k0: int, k1: int, arms: list[str] | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, q̇, q̈) at ticks k0 .. k1 − 1 (k0 ≥ 0), (k1 − k0, n) each [rad, rad/s, rad/s²]; ``arms``: only
        these arms' columns are filled (the others stay zero)."""
        m = max(k1 - k0, 0)
        Q, V, A = np.zeros((m, self.n)), np.zeros((m, self.n)), np.zeros((m, self.n))
        t = np.arange(k0, k0 + m) * self.dt
        duration = self.plan.duration_s
        if self.hold == "clamp":
            after = t >= duration
            t = np.minimum(np.maximum(t, 0.0), duration)
            inside = np.ones(m, dtype=bool)
        else:
            inside = t <= duration
        # the ticks rise and so do the piece ends: the ticks inside the plan are a first stretch of rows, and
        # each piece's ticks a stretch of those (its first and last row by bisection, not a mask of all rows)
        inner = int(np.count_nonzero(inside))
        # a leg of several arms is one trajectory of their stacked joints: evaluated once for all of them
        evaluated: dict[tuple[int, float, int, int], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        for a in self.arms if arms is None else arms:
            s, pieces = self.slices[a], self.plan.pieces[a]
            which = np.minimum(np.searchsorted(self._ends[a], t[:inner], side="left"), len(pieces) - 1)
            firsts = np.searchsorted(which, np.arange(len(pieces) + 1), side="left").tolist()
            for i in range(len(pieces)):
                r0, r1 = firsts[i], firsts[i + 1]
                if r1 == r0:
                    continue
                tr, t0 = pieces[i].trajectory, pieces[i].t0_s
                key = (id(tr), t0, r0, r1)
                if key not in evaluated:
                    evaluated[key] = _piece_at(tr, np.minimum(np.maximum(t[r0:r1] - t0, 0.0), float(tr.duration)))
                q, qd, qdd = evaluated[key]
                loc = self._local[a][i]
                Q[r0:r1, s], V[r0:r1, s], A[r0:r1, s] = q[:, loc], qd[:, loc], qdd[:, loc]
            if self.hold == "clamp":
                A[after, s] = 0.0
            elif not inside.all():
                q_end, v_end = self._end[a]
                Q[~inside, s], V[~inside, s] = q_end, v_end
        return Q, V, A

    def check_finite(self, block: int = 4096) -> None:
        """Raise :class:`TrackingError` (``constraint="input"``, ``tick``) at the first tick of the plan, arm
        by arm, whose sampled state is not finite (checked ``block`` ticks at a time).

        A plan whose pieces are all polynomial trajectories with bounded coefficients and durations
        (:func:`_bounded_polynomials`) has a finite state at every time, so it passes without being sampled;
        any other plan is sampled tick by tick."""
        if _bounded_polynomials(self.plan, self.arms):
            return
        rows = int(np.floor(self.plan.duration_s / self.dt + 1e-9)) + 1  # the ticks at or before the end
        for a in self.arms:
            s = self.slices[a]
            for k0 in range(0, rows, block):
                k1 = min(k0 + block, rows)
                Q, V, A = self.rows(k0, k1, [a])
                bad = ~(np.isfinite(Q[:, s]).all(axis=1) & np.isfinite(V[:, s]).all(axis=1)
                        & np.isfinite(A[:, s]).all(axis=1)) & (np.arange(k0, k1) * self.dt <= self.plan.duration_s)
                if bad.any():
                    k = k0 + int(np.flatnonzero(bad)[0])
                    raise TrackingError(f"tick {k}: the reference of {a} at t = {k * self.dt:.3f} s is not finite",
                                        tick=k, constraint="input", hint="the planned trajectory became NaN/inf")
