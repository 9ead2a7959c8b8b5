"""Go-to times of a few (start, goal) pairs in plain floats: the planner's small-tree case.

:func:`impactctl.steering.batch.goto_batch` evaluates thousands of pairs with about forty in-place ufunc
calls per chunk; for one or a few pairs (a tree of one node -- every query's first extensions -- and the
exact time of the few nearest candidates) those calls cost ~80 us whatever the pair count, while the
arithmetic is ~25 float operations per DoF. :func:`goto_scalar` does the same operations, in the same
order, on Python floats (IEEE doubles, correctly rounded like numpy's ufuncs), so its results are those of
``goto_batch`` bit for bit (tested): eqs. (1)-(7) in the peak-velocity form of ``goto_batch``, the
infeasible-interval pre-filter, and the exact synchronisation of the few columns it selects by the same
:func:`~impactctl.steering.profile1d.infeasible_core` and :func:`~impactctl.steering.profile1d.sync_core`.
"""

from __future__ import annotations

import math

import numpy as np

from impactctl.steering.profile1d import infeasible_core, sync_core

__all__ = ["SCALAR_MAX_PAIRS", "goto_scalar"]

#: :func:`impactctl.steering.dimit.goto_time` takes this path up to this many pairs (a 7-DoF pair costs
#: ~10 us here, ~80 us + ~0.1 us per pair in the chunked kernel).
SCALAR_MAX_PAIRS = 4
#: Relative margin of the infeasible-interval pre-filter (the value of :mod:`impactctl.steering.batch`).
_FILTER_RTOL = 1e-9


_cache: dict[bytes, tuple[list[float], ...]] = {}


def _constants(vmax: np.ndarray, amax: np.ndarray, vlim: np.ndarray) -> tuple[list[float], ...]:
    """Per-DoF constants as float lists, computed as :mod:`impactctl.steering.batch` computes them (kept per
    limits: the planner asks with the same limits every time)."""
    key = vmax.tobytes() + amax.tobytes() + vlim.tobytes()
    found = _cache.get(key)
    if found is None:
        if len(_cache) > 64:
            _cache.clear()
        found = _cache[key] = tuple(x.tolist() for x in (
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
    n = vmax.shape[0]
    (N,) = np.broadcast_shapes(*((a.shape[0],) for a in (q0, v0, q1, v1)))
    vm, am, lim, two_a, vm2, inv_av, inv_a, reach = _constants(vmax, amax, vlim)
    # Velocities beyond vlim make a pair infinite. goto_batch clips a one-state side always and a side of
    # N states when one of its chunk's values is beyond vlim (here the whole side: one chunk); a value in
    # (vmax, vlim] of a side without such a value stays as it is there, and so here.
    rows = [a.tolist() for a in (q0, v0, q1, v1)]
    bad = [False] * N
    for side in (1, 3):
        over = [any(abs(u) > c for u, c in zip(r, lim, strict=True)) for r in rows[side]]
        if len(over) == 1 or any(over):
            rows[side] = [[min(max(u, -m), m) for u, m in zip(r, vm, strict=True)] for r in rows[side]]
        bad = [b or o for b, o in zip(bad, over * N if len(over) == 1 else over, strict=True)]
    out = [0.0] * N
    picked: list[int] = []
    for j in range(N):
        P0, V0, P1, V1 = (r[j] if len(r) > 1 else r[0] for r in rows)
        t, g = -math.inf, -math.inf
        for i in range(n):
            u0, u1 = V0[i], V1[i]
            d = P1[i] - P0[i]
            vsum = u0 + u1
            x = d - abs(u1 - u0) * vsum / two_a[i]  # eq. (1), (2): s = sgn(x)
            s = math.copysign(1.0, vsum if x == 0.0 else x)  # x = 0 (a pure ramp): s follows the motion
            s2 = (u0 * u0 + u1 * u1) * 0.5
            r = s2 + s * d * am[i]  # eq. (3) in the peak velocity
            c = min(r, vm2[i])
            ti = (2.0 * math.sqrt(max(c, 0.0)) - s * vsum) * inv_a[i] + (r - c) * inv_av[i]  # eqs. (4)-(7)
            t = t if t >= ti else ti
            gi = s2 * reach[i]
            g = g if g >= gi else gi
        t = t if t >= 0.0 else 0.0  # np.maximum(t, 0.0) of goto_batch, signed zeros included
        out[j] = t
        if synchronised and g >= t * t and not bad[j]:
            picked.append(j)
    if picked:
        p0c, u0c, p1c, u1c = (np.array([r[j] if len(r) > 1 else r[0] for j in picked]).T for r in rows)
        lo, hi = infeasible_core(p1c - p0c, u0c, u1c, vmax[:, None], amax[:, None])
        lb = np.array([out[j] for j in picked])
        for j, t in zip(picked, sync_core(np.broadcast_to(lb[:, None], (lb.size, n)), lo.T, hi.T).tolist(),
                        strict=True):
            out[j] = t
    return np.array([math.inf if b else t for b, t in zip(bad, out, strict=True)])
