"""Batched go-to times of many (start, goal) pairs: cache-sized chunks, reused buffers, in-place ufuncs.

The planner asks for the go-to time from every tree node (``N`` x ``n``) to one sample (``n``) in every
extension, so this is the inner loop of the search. The math is that of
:func:`impactctl.steering.profile1d.min_time_core` (``precise=False``) and of ``sync_batch``; only the
evaluation differs:

* Columns (pairs) are processed in chunks of ``CHUNK_ELEMS / n`` columns in (n, m) layout, so every
  intermediate stays in L2 and no ufunc allocates (a fresh ~0.5 MB temporary page-faults, which costs
  more than the arithmetic). The buffers are kept per thread and reused across calls.
* A side given as one state (``n`` values) is filled once per call into a chunk-sized buffer, and the
  per-DoF constants (``amax``, ``1/amax``, ...) once per limits, so every ufunc in the loop has
  contiguous operands of one shape (an (n, 1) broadcast operand runs ~2x slower).
* ``s * y`` with ``s = copysign(1, X)`` is a sign-bit XOR on int64 views (exact; copysign is slow).
* Synchronisation: the time is ``lb = max_i T_i`` unless some DoF's infeasible interval
  ``(lo, hi)`` contains ``lb`` (docs/steering.md), which needs ``hi > lb``. A DoF with an interval has
  ``e >= d_lo >= 0``, so ``w^2 = s2 - amax e <= s2 = (v0^2 + v1^2)/2 <= vmax^2`` (no coast term) and
  ``u0 + u1 <= 2 sqrt(s2)``: ``hi <= 4 sqrt(s2)/amax``. Only columns with ``16 s2 (1 + 1e-9) >=
  (amax lb)^2`` for some DoF (about 1 % for random pairs) go through the exact
  :func:`~impactctl.steering.profile1d.infeasible_core` and ``sync_core``; the others keep ``lb``.
"""

from __future__ import annotations

import threading

import numpy as np

from impactctl.steering.profile1d import infeasible_core, sync_core

#: Elements (DoFs x pairs) per chunk: 18 float buffers of 12 Ki doubles ~ 1.7 MiB, inside L2.
CHUNK_ELEMS = 12288
#: Relative margin of the infeasible-interval pre-filter (only widens the superset; exactness unaffected).
_FILTER_RTOL = 1e-9
_SIGN = np.int64(np.iinfo(np.int64).min)  # the float64 sign bit

_local = threading.local()


class _Workspace:
    """Reusable buffers for one DoF count ``n``: 10 working, 8 per-DoF constants, 2 boolean.

    Storage is flat (``n * cap`` elements each) and handed out as C-contiguous (n, m) views for the
    chunk width m of a call: a ufunc on a strided ``[:, :m]`` slice runs ~2.5x slower.
    """

    def __init__(self, n: int, cap: int) -> None:
        self.n, self.cap = n, cap
        self.f = np.empty((10, n * cap))
        self.c = np.empty((8, n * cap))
        self.b = np.empty((2, n * cap), dtype=bool)
        self.key: tuple[int, bytes, bytes, bytes] | None = None

    def views(self, m: int, vmax: np.ndarray, amax: np.ndarray, vlim: np.ndarray
              ) -> tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray]]:
        """(n, m) views: working floats, constants (amax, 2 amax, vmax^2, 1/(amax vmax), vmax, 1/amax,
        vlim^2, 16 (1 + 1e-9)/amax^2), booleans."""
        k = self.n * m
        f = [x[:k].reshape(self.n, m) for x in self.f]
        c = [x[:k].reshape(self.n, m) for x in self.c]
        b = [x[:k].reshape(self.n, m) for x in self.b]
        key = (m, vmax.tobytes(), amax.tobytes(), vlim.tobytes())
        if key != self.key:
            for buf, col in zip(c, (amax, 2.0 * amax, vmax * vmax, 1.0 / (amax * vmax), vmax, 1.0 / amax,
                                    vlim * vlim, 16.0 * (1.0 + _FILTER_RTOL) / (amax * amax)), strict=True):
                buf[...] = col[:, None]
            self.key = key
        return f, c, b


def _workspace(n: int) -> _Workspace:
    cache = getattr(_local, "ws", None)
    if cache is None:
        cache = _local.ws = {}
    ws = cache.get(n)
    if ws is None:
        ws = cache[n] = _Workspace(n, max(64, CHUNK_ELEMS // n))
    return ws


def goto_batch(q0: np.ndarray, v0: np.ndarray, q1: np.ndarray, v1: np.ndarray, vmax: np.ndarray,
               amax: np.ndarray, vlim: np.ndarray, synchronised: bool) -> np.ndarray:
    """Go-to time [s] of each pair; every input is an (N, n) array or an (1, n) row (broadcast).

    Args:
        q0, v0, q1, v1: Positions [rad] and velocities [rad/s], finite, each (N, n) or (1, n).
        vmax, amax: Limits [rad/s], [rad/s^2], shape (n,), > 0.
        vlim: Velocity acceptance bound [rad/s], shape (n,): rows with ``|v| > vlim`` get ``inf``; the
            others are clipped to ``[-vmax, vmax]``.
        synchronised: Exact synchronised time (infeasible intervals skipped) or the bound max_i T_i.

    Returns:
        (N,) array.
    """
    n = vmax.shape[0]
    (N,) = np.broadcast_shapes(*((a.shape[0],) for a in (q0, v0, q1, v1)))
    out = np.empty(N)
    if N == 0:
        return out
    ws = _workspace(n)
    nchunk = -(-N // ws.cap)
    C = -(-N // nchunk)  # balanced chunk width <= ws.cap
    # Every chunk is exactly C wide (contiguous views); the last one overlaps its predecessor (< nchunk
    # columns are computed twice, with identical results).
    starts = [min(k * C, N - C) for k in range(nchunk)]
    (A, B, E, F, D, T, V0, V1, Q, S), (am, two_a, vm2, inv_av, vm, inv_a, lim2, reach), (M0, _) = \
        ws.views(C, vmax, amax, vlim)
    IA, IB, ID = (x.view(np.int64) for x in (A, B, D))
    q0 = np.broadcast_to(q0, (N, n))  # q0 is always copied chunk-wise into D (stride 0 if one state)
    # One-state sides: check, clip and fill once (a velocity beyond the limit makes every row infinite).
    all_bad = False
    big: dict[str, np.ndarray] = {"q0": q0}
    for key, a, buf in (("v0", v0, V0), ("q1", q1, Q), ("v1", v1, V1)):
        if a.shape[0] != 1:
            big[key] = a
            continue
        c = a[0]
        if key[0] == "v":
            all_bad |= bool(np.any(np.abs(c) > vlim))
            c = np.clip(c, -vmax, vmax)
        buf[...] = c[:, None]
    if "v1" not in big:
        np.multiply(V1, V1, out=S)  # v1^2, reused by every chunk
    vbig = [(V, SQ, big[key]) for key, V, SQ in (("v0", V0, E), ("v1", V1, S)) if key in big]
    v0col, v1col = "v0" not in big, "v1" not in big
    q1big = big.get("q1")
    g, h, k = np.empty(C), np.empty(C), np.empty(C, dtype=bool)
    picked: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
    bad_rows: list[np.ndarray] = []
    for start in starts:
        stop = start + C
        # d = q1 - q0 (q0 is always taken row-wise; a one-state q1 sits in Q).
        np.copyto(D, q0[start:stop].T)
        np.subtract(Q if q1big is None else q1big[start:stop].T, D, out=D)
        bad = None
        for V, SQ, src in vbig:
            np.copyto(V, src[start:stop].T)
            np.multiply(V, V, out=SQ)  # needed for s2 anyway
            # |v| > vlim implies fl(v^2) >= fl(vlim^2): a superset test, exact test only on a hit.
            np.greater_equal(SQ, lim2, out=M0)
            if M0.any():
                np.abs(V, out=A)
                np.greater(A, vlim[:, None], out=M0)
                if M0.any():
                    b = M0.any(axis=0)
                    bad = b if bad is None else bad | b
                    np.clip(V, -vm, vm, out=V)
                    np.multiply(V, V, out=SQ)
        # Eq. (1), (2): s = sgn(X), X = d - (v0+v1)|v1-v0|/(2 amax).
        np.add(V0, V1, out=A)  # vsum
        np.subtract(V1, V0, out=B)
        np.abs(B, out=B)
        np.multiply(B, A, out=B)
        np.divide(B, two_a, out=B)  # divide (not multiply by 1/(2 amax)): same rounding as profile1d
        np.subtract(D, B, out=B)  # X
        np.equal(B, 0.0, out=M0)  # X = 0 (a pure ramp): s follows the motion, sgn(v0 + v1)
        if M0.any():
            np.copyto(B, A, where=M0)
        np.bitwise_and(IB, _SIGN, out=IB)  # sign bit of X: s y = y XOR it
        np.bitwise_xor(IA, IB, out=IA)  # s (v0 + v1)
        np.bitwise_xor(ID, IB, out=IB)  # s d
        np.multiply(B, am, out=B)  # ae = amax s d
        # s2 = (v0^2 + v1^2)/2; r = s2 + ae (eq. 3 rewritten in the peak velocity).
        if v0col:
            np.multiply(V0, V0, out=E)
        np.add(E, S, out=E)
        np.multiply(E, 0.5, out=E)
        np.add(E, B, out=T)  # r (E keeps s2 for the interval bound below)
        # Coast (eqs. 4-6): max(r - vmax^2, 0)/(amax vmax) = (r - c)/(amax vmax), c = min(r, vmax^2).
        np.minimum(T, vm2, out=F)
        np.subtract(T, F, out=T)
        np.multiply(T, inv_av, out=T)
        # T_i = (2 min(sqrt(r), vmax) - s (v0 + v1))/amax + coast; min(sqrt(r), vmax) = sqrt(c) (the
        # correctly rounded sqrt(fl(vmax^2)) is vmax). max(T_i, 0) is applied after the reduction.
        np.maximum(F, 0.0, out=F)
        np.sqrt(F, out=F)
        np.multiply(F, 2.0, out=F)
        np.subtract(F, A, out=F)
        np.multiply(F, inv_a, out=F)
        np.add(F, T, out=T)
        t = out[start:stop]
        np.maximum.reduce(T, axis=0, out=t)
        np.maximum(t, 0.0, out=t)
        if synchronised:
            # Columns whose lower bound an infeasible interval may contain: 16 s2 >= (amax lb)^2 for
            # some DoF (see module docstring); kept for one exact pass after the loop.
            # (max_i 16 s2 (1 + 1e-9)/amax^2 >= lb^2: one row reduction, then (m,) vectors.)
            np.multiply(E, reach, out=E)
            np.maximum.reduce(E, axis=0, out=g)
            np.multiply(t, t, out=h)
            np.greater_equal(g, h, out=k)
            if k.any():
                cand = np.flatnonzero(k)
                picked.append((start + cand, np.take(D, cand, axis=1),
                               V0[:, :1] if v0col else np.take(V0, cand, axis=1),
                               V1[:, :1] if v1col else np.take(V1, cand, axis=1)))
        if bad is not None:
            bad_rows.append(start + np.flatnonzero(bad))
    if picked:
        idx_parts, d_parts, w0_parts, w1_parts = zip(*picked, strict=True)
        idx, d = np.concatenate(idx_parts), np.concatenate(d_parts, axis=-1)
        # A one-state side stays (n, 1).
        w0 = w0_parts[0].copy() if v0col else np.concatenate(w0_parts, axis=-1)
        w1 = w1_parts[0].copy() if v1col else np.concatenate(w1_parts, axis=-1)
        lo, hi = infeasible_core(d, w0, w1, vmax[:, None], amax[:, None])  # nan where no interval
        # sync_core starts at max_i t_min = lb (only the maximum of t_min enters); (k, n) views of
        # (n, k) C-order arrays, so its reductions over n run along memory.
        lb = out[idx]
        out[idx] = sync_core(np.broadcast_to(lb[:, None], (lb.size, n)), lo.T, hi.T)
    if bad_rows:
        out[np.concatenate(bad_rows)] = np.inf
    if all_bad:
        out[:] = np.inf
    return out
