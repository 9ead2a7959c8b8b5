"""A DIMIT steer's profiles as a :class:`~impactctl.steering.trajectory.Segment`: quadratic pieces on the
union of every DoF's switch times, each piece's coefficients taken from the phase at its midpoint (exact
polynomial per piece). :func:`segment_from_profiles` is the vectorised builder, :func:`segment_lists` the same
cuts and formulas on float lists (a few DoF, the planner's steers: numpy's per-call overhead dominates there).
"""

from __future__ import annotations

import numpy as np

from impactctl.steering.profile1d import Profile1D, profile_state
from impactctl.steering.trajectory import Segment

__all__ = ["segment_from_profiles", "segment_lists", "segment_small"]


def segment_small(p0: np.ndarray, v0: np.ndarray, p1: np.ndarray, v1: np.ndarray, prof: Profile1D,
                  T: float) -> Segment:
    """:func:`segment_from_profiles` in plain floats (the same cuts and formulas)."""
    return segment_lists(p0.tolist(), v0.tolist(), p1.tolist(), v1.tolist(), prof.t1.tolist(), prof.t2.tolist(),
                          prof.a1.tolist(), prof.a3.tolist(), T)


def segment_lists(P0: list[float], V0: list[float], P1: list[float], V1: list[float], t1s: list[float],
                  t2s: list[float], a1s: list[float], a3s: list[float], T: float) -> Segment:
    """:func:`segment_from_profiles` on float lists, DoF by DoF (one flat list of coefficients, the piece
    starts and midpoints computed once for every DoF)."""
    raw = sorted({min(max(x, 0.0), T) for x in [0.0, T, *t1s, *t2s]})
    tol = 1e-13 * max(T, 1.0)
    cuts = [raw[0]] + [b for a, b in zip(raw[:-1], raw[1:], strict=True) if b - a > tol]
    cuts[-1] = T
    if len(cuts) < 2:
        cuts = [0.0, T]
    m, n = len(cuts) - 1, len(t1s)
    starts = cuts[:-1]
    mids = [0.5 * (cuts[k] + cuts[k + 1]) for k in range(m)]  # a piece's phase is taken at its midpoint
    flat = [0.0] * (4 * m * n)  # coefficients (m, n, 4), row-major
    for i in range(n):
        q0, u0, q1, u1, t1, t2, a1, a3 = P0[i], V0[i], P1[i], V1[i], t1s[i], t2s[i], a1s[i], a3s[i]
        vc = u0 + a1 * t1
        pc = q0 + u0 * t1 + 0.5 * a1 * t1 * t1
        h1, h3 = 0.5 * a1, 0.5 * a3
        for k in range(m):
            t, j = starts[k], 4 * (k * n + i)
            if mids[k] < t1:  # accelerate
                flat[j], flat[j + 1], flat[j + 2] = q0 + u0 * t + 0.5 * a1 * t * t, u0 + a1 * t, h1
            elif mids[k] >= t2:  # decelerate into (q1, u1), written backward from the end
                r = T - t
                flat[j], flat[j + 1], flat[j + 2] = q1 - u1 * r + 0.5 * a3 * r * r, u1 - a3 * r, h3
            else:  # coast
                flat[j], flat[j + 1] = pc + vc * (t - t1), vc
    return Segment.of_pieces(np.array(cuts), np.array(flat).reshape(m, n, 4), order=2)


def segment_from_profiles(p0: np.ndarray, v0: np.ndarray, p1: np.ndarray, v1: np.ndarray, prof: Profile1D,
                          T: float) -> Segment:
    """Quadratic pieces on the union of every DoF's switch times."""
    cuts = np.concatenate(([0.0, T], prof.t1, prof.t2))
    cuts = np.unique(np.clip(cuts, 0.0, T))
    keep = np.concatenate(([True], np.diff(cuts) > 1e-13 * max(T, 1.0)))
    cuts = cuts[keep]
    cuts[-1] = T
    if cuts.size < 2:
        cuts = np.array([0.0, T])
    starts = cuts[:-1, None]
    mids = 0.5 * (cuts[:-1] + cuts[1:])[:, None]
    # State at each piece start, with the phase taken at the piece's midpoint (exact polynomial per piece).
    q, v, a = profile_state(p0, v0, p1, v1, prof, starts, mids)
    coeffs = np.stack([q, v, 0.5 * a, np.zeros_like(q)], axis=-1)
    return Segment(cuts, coeffs, order=2)

