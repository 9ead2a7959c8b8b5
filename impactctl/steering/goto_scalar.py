"""Go-to times of a few (start, goal) pairs in plain floats: the planner's small-tree case.

:func:`impactctl.steering.batch.goto_batch` evaluates thousands of pairs with about forty in-place ufunc
calls per chunk; for one or a few pairs (a tree of one node -- every query's first extensions -- and the
exact time of the few nearest candidates) those calls cost ~80 us whatever the pair count, while the
arithmetic is ~25 float operations per DoF. :func:`goto_scalar` does the same operations, in the same
order, on Python floats (IEEE doubles, correctly rounded like numpy's ufuncs), so its results are those of
``goto_batch`` bit for bit (tested): eqs. (1)-(7) in the peak-velocity form of ``goto_batch``, the
infeasible-interval pre-filter, and the exact synchronisation of the few pairs it selects, the operations of
:func:`~impactctl.steering.profile1d.infeasible_core` and :func:`~impactctl.steering.profile1d.sync_core` in
their order (Kunz & Stilman 2014, sec. IV-C). :func:`goto_lists` takes the rows as float lists, for a caller
that asks many times from or to the same states (the release's free velocities, :mod:`impactctl.skills.release_flow`).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["SCALAR_MAX_PAIRS", "Constants", "Rows", "constants", "goto_lists", "goto_scalar"]

#: :func:`impactctl.steering.dimit.goto_time` takes this path up to this many pairs (a 7-DoF pair costs
#: ~10 us here, ~80 us + ~0.1 us per pair in the chunked kernel).
SCALAR_MAX_PAIRS = 4
#: Relative margin of the infeasible-interval pre-filter (the value of :mod:`impactctl.steering.batch`).
_FILTER_RTOL = 1e-9


#: The per-DoF constants of :func:`goto_lists` (:func:`constants`).
Constants = tuple[tuple[float, ...], ...]
#: A side of :func:`goto_lists`: one row of n floats, or N rows.
Rows = list[list[float]]

_cache: dict[bytes, Constants] = {}


def constants(vmax: np.ndarray, amax: np.ndarray, vlim: np.ndarray) -> Constants:
    """Per-DoF constants as float tuples, computed as :mod:`impactctl.steering.batch` computes them (kept per
    limits: the planner asks with the same limits every time)."""
    key = vmax.tobytes() + amax.tobytes() + vlim.tobytes()
    found = _cache.get(key)
    if found is None:
        if len(_cache) > 64:
            _cache.clear()
        found = _cache[key] = tuple(tuple(x.tolist()) for x in (  # (tuples: the cached values cannot be changed)
            vmax, amax, vlim, 2.0 * amax, vmax * vmax, 1.0 / (amax * vmax), 1.0 / amax,
            16.0 * (1.0 + _FILTER_RTOL) / (amax * amax)))
    return found


def goto_scalar(q0: np.ndarray, v0: np.ndarray, q1: np.ndarray, v1: np.ndarray, vmax: np.ndarray,
                amax: np.ndarray, vlim: np.ndarray, synchronised: bool) -> np.ndarray:
    """:func:`~impactctl.steering.batch.goto_batch` for a few pairs (same arguments, same results).

    Args:
        q0, v0, q1, v1: Positions [rad] and velocities [rad/s], finite, each (N, n) or (1, n) (broadcast).
        vmax, amax: Limits [rad/s], [rad/s^2], shape (n,), > 0.
        vlim: Velocity acceptance bound [rad/s], shape (n,): pairs with ``|v| > vlim`` get ``inf``; the
            others are clipped to ``[-vmax, vmax]``.
        synchronised: Exact synchronised time (infeasible intervals skipped) or the bound max_i T_i.

    Returns:
        (N,) array [s].
    """
    np.broadcast_shapes(*((a.shape[0],) for a in (q0, v0, q1, v1)))  # the sides' row counts must broadcast
    return np.array(goto_lists(q0.tolist(), v0.tolist(), q1.tolist(), v1.tolist(), constants(vmax, amax, vlim),
                               synchronised))


def goto_lists(q0: Rows, v0: Rows, q1: Rows, v1: Rows, limits: Constants, synchronised: bool) -> list[float]:
    """:func:`goto_scalar` on rows of floats (``q0.tolist()``...: each side one row or N rows, finite) and the
    limits' :func:`constants`, as a list: for a caller that asks many times from or to the same states (their
    rows made once) without the arrays' per-call conversions."""
    vm, am, lim, two_a, vm2, inv_av, inv_a, reach = limits
    sizes = [len(r) for r in (q0, v0, q1, v1)]
    N = 0 if 0 in sizes else max(sizes)  # the sides broadcast: one row, or N
    # Velocities beyond vlim make a pair infinite. goto_batch clips a one-state side always and a side of
    # N states when one of its chunk's values is beyond vlim (here the whole side: one chunk); a value in
    # (vmax, vlim] of a side without such a value stays as it is there, and so here.
    rows = [q0, v0, q1, v1]
    bad = [False] * N
    for side in (1, 3):
        over = [any([abs(u) > c for u, c in zip(r, lim, strict=True)]) for r in rows[side]]
        if len(over) == 1 or any(over):  # np.clip, value for value: min(max(u, -m), m)
            rows[side] = [[m if m < u else (-m if u < -m else u) for u, m in zip(r, vm, strict=True)]
                          for r in rows[side]]
        bad = [b or o for b, o in zip(bad, over * N if len(over) == 1 else over, strict=True)]
    out = [0.0] * N
    per_dof = list(zip(two_a, am, vm2, inv_a, inv_av, reach, strict=True))
    sqrt, copysign = math.sqrt, math.copysign
    for j in range(N):
        P0, V0, P1, V1 = (r[j] if len(r) > 1 else r[0] for r in rows)
        t, g = -math.inf, -math.inf
        for p0, u0, p1, u1, (ta, a, m2, ia, iav, rc) in zip(P0, V0, P1, V1, per_dof, strict=True):
            d = p1 - p0
            vsum = u0 + u1
            x = d - abs(u1 - u0) * vsum / ta  # eq. (1), (2): s = sgn(x)
            s = copysign(1.0, vsum if x == 0.0 else x)  # x = 0 (a pure ramp): s follows the motion
            s2 = (u0 * u0 + u1 * u1) * 0.5
            r = s2 + s * d * a  # eq. (3) in the peak velocity
            c = m2 if m2 < r else r  # min(r, vmax^2)
            ti = (2.0 * sqrt(0.0 if c < 0.0 else c) - s * vsum) * ia + (r - c) * iav  # eqs. (4)-(7)
            t = t if t >= ti else ti
            gi = s2 * rc
            g = g if g >= gi else gi
        t = t if t >= 0.0 else 0.0  # np.maximum(t, 0.0) of goto_batch, signed zeros included
        if synchronised and g >= t * t and not bad[j]:
            t = _synchronised(P0, V0, P1, V1, vm, am, two_a, t)
        out[j] = math.inf if bad[j] else t
    return out


def _synchronised(P0: list[float], V0: list[float], P1: list[float], V1: list[float], vm: tuple[float, ...],
                  am: tuple[float, ...], two_a: tuple[float, ...], t: float) -> float:
    """The smallest duration >= ``t`` outside every DoF's infeasible interval: what
    :func:`~impactctl.steering.profile1d.infeasible_core` and :func:`~impactctl.steering.profile1d.sync_core`
    give for one pair (the lower bound ``t`` on every DoF), their operations in their order on floats."""
    lo: list[float] = []
    hi: list[float] = []
    for i in range(len(vm)):
        v0, v1, a, v = V0[i], V1[i], am[i], vm[i]
        s = math.copysign(1.0, v0 + v1)
        u0, u1, e = s * v0, s * v1, s * (P1[i] - P0[i])
        usum = u0 + u1
        s2 = 0.5 * (v0 * v0 + v1 * v1)
        if u0 >= 0.0 and u1 >= 0.0 and e >= usum * abs(u1 - u0) / two_a[i] and e < s2 / a:
            w2 = s2 - a * e  # square of the lowest velocity of the profile with pmin(T) = e
            w = math.sqrt(w2 if w2 >= 0.0 else 0.0)
            lo.append((usum - 2.0 * w) / a)
            w2v = w2 - v * v
            hi.append((usum + 2.0 * (w if w <= v else v)) / a + (w2v if w2v >= 0.0 else 0.0) / (a * v))
    for _ in range(len(vm)):  # sync_core: past the blocked intervals, the farthest first, until none blocks
        blocked = [h for a, h in zip(lo, hi, strict=True) if a < t < h]
        if not blocked:
            break
        t = max(blocked)
    return t
