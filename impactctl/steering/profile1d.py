"""Vectorised 1-DoF double-integrator profiles (no input checks; see :mod:`impactctl.steering.dimit`).

Every function broadcasts over numpy arrays: ``d = p1 - p0`` [rad], ``v0, v1`` [rad/s], ``vmax`` [rad/s]
(> 0), ``amax`` [rad/s^2] (> 0), with ``|v0|, |v1| <= vmax``. The derivations are in ``docs/steering.md``.

A profile is at most three phases: acceleration ``a1`` on ``[0, t1]``, constant velocity on ``[t1, t2]``,
acceleration ``a3`` on ``[t2, T]`` (paper sec. III, Fig. 4: P+ L+ P-, P- L- P+, or P P without L).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

#: Relative tolerance on velocities used to accept a profile branch that rounding made slightly invalid.
_VTOL = 1e-12


def min_time_core(d: np.ndarray, v0: np.ndarray, v1: np.ndarray, vmax: np.ndarray, amax: np.ndarray,
                  precise: bool = True) -> np.ndarray:
    """Minimum time [s] of the bang(-coast)-bang profile (eqs. 1-7, corrected), branch-free.

    Eq. (1): the first acceleration has sign ``s = sgn(d - dq_acc)`` with ``dq_acc = (v0+v1)|v1-v0|/(2amax)``
    (eq. 2). Mirroring by ``s`` (``u = s v``, ``e = s d``) leaves one case, P+ [L+] P-: the unbounded peak
    velocity is ``sqrt(r)``, ``r = amax e + (v0^2 + v1^2)/2`` (eq. 3 rewritten in the peak velocity;
    ``r >= max(u0^2, u1^2)`` so both bang phases have non-negative length). When ``sqrt(r) > vmax`` the
    peak is clipped to ``vmax`` and a coast of ``(r - vmax^2)/(amax vmax)`` is added (eqs. 4-6):
    ``T = (2 min(sqrt(r), vmax) - u0 - u1)/amax + max(r - vmax^2, 0)/(amax vmax)``.

    ``precise`` evaluates ``sqrt(r) - u`` without cancellation as ``(r - u^2)/(sqrt(r) + |u|) + |u| - u``
    with ``r - u0^2 = amax e + (u1 - u0)(u1 + u0)/2`` (matters when ``v0 ~ v1`` and T is short, where the
    fixed-time solve of eq. 8 amplifies the error of T); ``precise=False`` is ~30% cheaper (batch
    go-to times), with relative error ~1e-16 v/(amax T).
    """
    vsum = v0 + v1
    dv = v1 - v0
    x = d - vsum * np.abs(dv) / (2.0 * amax)
    # Eq. (1), (2). At X = 0 the optimum is a single ramp v0 -> v1; only the mirror that follows the
    # motion, s = sgn(v0 + v1), represents it (sgn(+0) = +1 would add a needless reversal).
    s = np.copysign(1.0, np.where(x == 0.0, vsum, x))
    ae = amax * (s * d)
    r = 0.5 * (v0 * v0 + v1 * v1) + ae
    coast = np.maximum(r - vmax * vmax, 0.0) / (amax * vmax)
    vp = np.sqrt(np.maximum(r, 0.0))
    if not precise:
        t = (2.0 * np.minimum(vp, vmax) - s * vsum) / amax + coast
        return np.maximum(t, 0.0)
    u0, u1 = s * v0, s * v1
    half = 0.5 * (s * dv) * (s * vsum)  # (u1 - u0)(u1 + u0)/2
    with np.errstate(divide="ignore", invalid="ignore"):
        g = []
        for u, num in ((u0, ae + half), (u1, ae - half)):
            au = np.abs(u)
            den = vp + au
            x = np.where(den > 0.0, num / den, 0.0) + (au - u)  # sqrt(r) - |u| + |u| - u
            g.append(np.minimum(x, vmax - u))
    return np.maximum((g[0] + g[1]) / amax + coast, 0.0)


def interval_mask(d: np.ndarray, v0: np.ndarray, v1: np.ndarray, amax: np.ndarray) -> np.ndarray:
    """Where a DoF has an infeasible interval (see :func:`infeasible_core`)."""
    s = np.copysign(1.0, v0 + v1)
    u0, u1, e = s * v0, s * v1, s * d
    two_a = 2.0 * amax
    return ((u0 >= 0.0) & (u1 >= 0.0) & (e >= (u0 + u1) * np.abs(u1 - u0) / two_a)
            & (e < (u0 * u0 + u1 * u1) / two_a))


def infeasible_core(d: np.ndarray, v0: np.ndarray, v1: np.ndarray, vmax: np.ndarray, amax: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Open interval ``(lo, hi)`` [s] of durations for which no bounded profile exists (nan where none).

    Mirror so that ``u0 + u1 >= 0`` (``u = s v``, ``e = s d``). The smallest displacement reachable in time
    T while ending at ``u1`` is ``pmin(T)``: decelerate, (coast at -vmax), accelerate. Its slope is the
    lowest velocity of that profile, so it rises while that velocity is positive, peaks at
    ``(u0^2 + u1^2)/(2 amax)`` and then falls. When both velocities are >= 0 and
    ``d_lo <= e < d_peak`` (``d_lo = (u0+u1)|u1-u0|/(2 amax)``, eq. 2), durations with ``pmin(T) > e``
    are blocked: ``lo`` and ``hi`` are the rising and falling roots of ``pmin(T) = e``
    (Kunz & Stilman 2014, sec. IV-C).
    """
    s = np.copysign(1.0, v0 + v1)
    u0 = s * v0
    u1 = s * v1
    e = s * d
    usum = u0 + u1
    s2 = 0.5 * (v0 * v0 + v1 * v1)
    d_lo = usum * np.abs(u1 - u0) / (2.0 * amax)
    d_peak = s2 / amax
    has = (u0 >= 0.0) & (u1 >= 0.0) & (e >= d_lo) & (e < d_peak)
    w2 = s2 - amax * e  # square of the lowest velocity of the profile with pmin(T) = e
    w = np.sqrt(np.maximum(w2, 0.0))
    lo = (usum - 2.0 * w) / amax
    wc = np.minimum(w, vmax)
    hi = (usum + 2.0 * wc) / amax + np.maximum(w2 - vmax * vmax, 0.0) / (amax * vmax)
    return np.where(has, lo, np.nan), np.where(has, hi, np.nan)


def sync_batch(d: np.ndarray, v0: np.ndarray, v1: np.ndarray, vmax: np.ndarray, amax: np.ndarray) -> np.ndarray:
    """Synchronised minimum time of each column of (n, N) arrays (``vmax``, ``amax`` shape (n, 1)).

    Infeasible intervals are rare, so they are computed only for the columns that have one. This is
    the plain reference; :func:`impactctl.steering.dimit.goto_time` uses the chunked, allocation-free
    :func:`impactctl.steering.batch.goto_batch` (same results, tested against this function).
    """
    t_min = min_time_core(d, v0, v1, vmax, amax, precise=False)
    t = t_min.max(axis=0)
    has = interval_mask(d, v0, v1, amax)
    if has.any():
        cols = np.flatnonzero(has.any(axis=0))
        lo, hi = infeasible_core(d[:, cols], v0[:, cols], v1[:, cols], vmax, amax)
        t[cols] = sync_core(t_min[:, cols].T, lo.T, hi.T)
    return t


def sync_core(t_min: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Smallest ``T >= max_i t_min[..., i]`` outside every open interval ``(lo_i, hi_i)`` (last axis)."""
    t = t_min.max(axis=-1)
    for _ in range(t_min.shape[-1]):
        tt = t[..., None]
        blocked = (lo < tt) & (tt < hi)  # nan compares False
        if not blocked.any():
            break
        t = np.maximum(t, np.where(blocked, hi, -np.inf).max(axis=-1))
    return t


@dataclass(frozen=True)
class Profile1D:
    """Per-DoF three-phase profiles of a common duration (arrays of one shape).

    Attributes:
        t1: End of the first acceleration phase [s].
        t2: End of the constant-velocity phase [s] (``t2 == t1`` without coast).
        a1: Acceleration of phase 1 [rad/s^2].
        a3: Acceleration of phase 3 [rad/s^2].
        duration: Common duration T [s].
        feasible: Whether a profile with ``|a| <= amax`` and ``|v| <= vmax`` was found.
    """

    t1: np.ndarray
    t2: np.ndarray
    a1: np.ndarray
    a3: np.ndarray
    duration: np.ndarray
    feasible: np.ndarray


def fixed_time_core(d: npt.ArrayLike, v0: npt.ArrayLike, v1: npt.ArrayLike, vmax: npt.ArrayLike,
                    amax: npt.ArrayLike, T: npt.ArrayLike, *, rtol: float = 1e-7) -> Profile1D:
    """Minimum-acceleration profile of duration ``T`` [s] for each DoF.

    Candidates (the valid one with the smallest |a| wins):

    * two phases ``+b, -b`` with ``b`` a root of eq. (8), corrected:
      ``T^2 b^2 + (2T(v0+v1) - 4d) b - (v1-v0)^2 = 0`` (valid when both phases have non-negative length and
      the peak ``(bT + v0 + v1)/2`` is within ``vmax``);
    * accelerate, coast at ``s*vmax``, decelerate, with one magnitude
      ``a = ((vmax - s v0)^2 + (vmax - s v1)^2) / (2 (vmax T - s d))`` (valid when the coast is >= 0).

    ``feasible`` is False where the best candidate needs ``|a| > amax (1 + rtol)``; accepted magnitudes
    are clipped to ``amax``. (When ``v0 ~ v1`` and T is short, eq. 8 is ill-conditioned: a relative error
    e of T changes ``b`` by ~ ``e v0 / (amax T)`` relative, so a 1e-12 rounding of the minimum time can ask
    for ``amax (1 + 1e-8)``; clipping moves the state at the last switch time by ~ ``1e-8 amax t^2``.)
    """
    d, v0, v1, vmax, amax, T = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in
                                                      (d, v0, v1, vmax, amax, T)))
    vtol = 1e-9 * vmax
    ttol = 1e-12 * np.maximum(T, 1e-300)
    dv = v1 - v0
    vsum = v0 + v1
    with np.errstate(divide="ignore", invalid="ignore"):
        # Two-phase candidates, eq. (8) with a signed first acceleration b (stable quadratic roots).
        B = 2.0 * T * vsum - 4.0 * d
        C = -dv * dv
        T2 = T * T
        disc = np.sqrt(B * B - 4.0 * T2 * C)
        q = -0.5 * (B + np.where(B >= 0.0, disc, -disc))
        roots = (np.where(q != 0.0, q / T2, 0.0), np.where(q != 0.0, C / q, 0.0))
        best_a = np.full(d.shape, np.inf)
        t1 = np.zeros(d.shape)
        t2 = np.zeros(d.shape)
        a1 = np.zeros(d.shape)
        a3 = np.zeros(d.shape)
        for b in roots:
            ab = np.abs(b)
            zero = ab * T <= 1e-14 * (np.abs(vsum) + vmax)
            tb = np.where(zero, 0.5 * T, 0.5 * T + 0.5 * dv / b)
            vp = np.where(zero, v0, 0.5 * (b * T + vsum))
            ok = (tb >= -ttol) & (tb <= T + ttol) & (np.abs(vp) <= vmax + vtol)
            ok &= ~zero | ((np.abs(dv) <= vtol) & (np.abs(d - v0 * T) <= 1e-9 * (np.abs(d) + vmax * T)))
            take = ok & (ab < best_a)
            best_a = np.where(take, ab, best_a)
            tb = np.clip(tb, 0.0, T)
            t1 = np.where(take, tb, t1)
            t2 = np.where(take, tb, t2)
            a1 = np.where(take, np.where(zero, 0.0, b), a1)
            a3 = np.where(take, np.where(zero, 0.0, -b), a3)
        # Three-phase candidates: accelerate, coast at s*vmax, decelerate (same magnitude).
        for s in (1.0, -1.0):
            g0 = vmax - s * v0
            g1 = vmax - s * v1
            num = g0 * g0 + g1 * g1
            den = 2.0 * (vmax * T - s * d)
            a = num / den
            ok = (num > 0.0) & (den > 0.0)
            ta = g0 / a
            tc = T - ta - g1 / a
            ok &= tc >= -ttol
            take = ok & (a < best_a)
            best_a = np.where(take, a, best_a)
            t1 = np.where(take, np.clip(ta, 0.0, T), t1)
            t2 = np.where(take, np.clip(ta + np.maximum(tc, 0.0), 0.0, T), t2)
            a1 = np.where(take, s * a, a1)
            a3 = np.where(take, -s * a, a3)
    feasible = np.isfinite(best_a) & (best_a <= amax * (1.0 + rtol))
    a1 = np.clip(a1, -amax, amax)
    a3 = np.clip(a3, -amax, amax)
    return Profile1D(t1, t2, a1, a3, T, feasible)


def profile_state(p0: np.ndarray, v0: np.ndarray, p1: np.ndarray, v1: np.ndarray, prof: Profile1D,
                  t: np.ndarray, t_phase: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position, velocity and acceleration of ``prof`` at times ``t`` [s] (broadcast with the profile).

    Phase 1 is integrated forward from ``(p0, v0)``, phase 3 backward from ``(p1, v1)`` so the end state is
    exact; the coast phase starts from the end of phase 1. ``t_phase`` (default ``t``) selects which
    phase's polynomial is evaluated (used to get a piece's start state from its own polynomial).
    """
    if t_phase is None:
        t_phase = t
    t1, t2, a1, a3, T = prof.t1, prof.t2, prof.a1, prof.a3, prof.duration
    vc = v0 + a1 * t1
    pc = p0 + v0 * t1 + 0.5 * a1 * t1 * t1
    r = T - t  # time to go
    in1 = t_phase < t1
    in3 = t_phase >= t2
    q = np.where(in1, p0 + v0 * t + 0.5 * a1 * t * t, pc + vc * (t - t1))
    q = np.where(in3 & ~in1, p1 - v1 * r + 0.5 * a3 * r * r, q)
    v = np.where(in1, v0 + a1 * t, vc)
    v = np.where(in3 & ~in1, v1 - a3 * r, v)
    a = np.where(in1, a1, np.where(in3, a3, 0.0))
    return q, v, a


def fixed_time_lists(d: list[float], v0: list[float], v1: list[float], vmax: list[float], amax: list[float],
                     T: float, rtol: float = 1e-7
                     ) -> tuple[list[float], list[float], list[float], list[float], list[bool]]:
    """:func:`fixed_time_core` for one steer (a few DoF) on float lists: the same candidates and tests, DoF
    by DoF, without numpy's per-call overhead on tiny arrays (the planner's inner loop). Returns the lists
    (t1, t2, a1, a3, feasible) of :class:`Profile1D`."""
    n = len(d)
    t1s, t2s, a1s, a3s = [0.0] * n, [0.0] * n, [0.0] * n, [0.0] * n
    feas = [False] * n
    T = float(T)
    T2 = T * T
    ttol = 1e-12 * max(T, 1e-300)
    for i in range(n):
        di, u0, u1, vm, am = d[i], v0[i], v1[i], vmax[i], amax[i]
        vtol = 1e-9 * vm
        dv, vsum = u1 - u0, u0 + u1
        best, t1, t2, a1, a3 = math.inf, 0.0, 0.0, 0.0, 0.0
        # Two phases, eq. (8) (stable quadratic roots of T^2 b^2 + B b + C = 0).
        B = 2.0 * T * vsum - 4.0 * di
        C = -dv * dv
        disc = math.sqrt(B * B - 4.0 * T2 * C)
        qr = -0.5 * (B + (disc if B >= 0.0 else -disc))
        for b in ((qr / T2, C / qr) if qr != 0.0 else (0.0, 0.0)):
            ab = abs(b)
            zero = ab * T <= 1e-14 * (abs(vsum) + vm)
            tb = 0.5 * T if zero else 0.5 * T + 0.5 * dv / b
            vp = u0 if zero else 0.5 * (b * T + vsum)
            ok = -ttol <= tb <= T + ttol and abs(vp) <= vm + vtol
            if zero:
                ok = ok and abs(dv) <= vtol and abs(di - u0 * T) <= 1e-9 * (abs(di) + vm * T)
            if ok and ab < best:
                best = ab
                tb = min(max(tb, 0.0), T)
                t1 = t2 = tb
                a1, a3 = (0.0, 0.0) if zero else (b, -b)
        # Three phases: accelerate, coast at s*vmax, decelerate (same magnitude).
        for s in (1.0, -1.0):
            g0, g1 = vm - s * u0, vm - s * u1
            num = g0 * g0 + g1 * g1
            den = 2.0 * (vm * T - s * di)
            if not (num > 0.0 and den > 0.0):
                continue
            a = num / den
            ta = g0 / a
            tc = T - ta - g1 / a
            if tc >= -ttol and a < best:
                best = a
                t1 = min(max(ta, 0.0), T)
                t2 = min(max(ta + max(tc, 0.0), 0.0), T)
                a1, a3 = s * a, -s * a
        feas[i] = math.isfinite(best) and best <= am * (1.0 + rtol)
        t1s[i], t2s[i] = t1, t2
        a1s[i], a3s[i] = min(max(a1, -am), am), min(max(a3, -am), am)
    return t1s, t2s, a1s, a3s, feas


def fixed_time_scalar(d: np.ndarray, v0: np.ndarray, v1: np.ndarray, vmax: np.ndarray, amax: np.ndarray,
                      T: float, *, rtol: float = 1e-7) -> Profile1D:
    """:func:`fixed_time_lists` on arrays, as a :class:`Profile1D`."""
    dl, v0l, v1l, vml, aml = (np.asarray(x, dtype=float).tolist() for x in (d, v0, v1, vmax, amax))
    t1, t2, a1, a3, feas = fixed_time_lists(dl, v0l, v1l, vml, aml, float(T), rtol)
    return Profile1D(np.array(t1), np.array(t2), np.array(a1), np.array(a3), np.full(len(t1), float(T)),
                     np.array(feas))


def extrema_lists(p0: list[float], v0: list[float], p1: list[float], v1: list[float], t1s: list[float],
                  t2s: list[float], a1s: list[float], a3s: list[float], Ts: list[float]
                  ) -> tuple[list[float], list[float]]:
    """Analytic (min, max) position of each DoF's profile (float lists, durations ``Ts`` [s]): end points, phase
    boundaries, and the stationary points of the two parabolic phases (phase 1 forward from p0, phase 3
    backward from p1)."""
    n = len(p0)
    lo, hi = [0.0] * n, [0.0] * n
    for i in range(n):
        q0, u0, q1, u1, t1, t2, a1, a3 = p0[i], v0[i], p1[i], v1[i], t1s[i], t2s[i], a1s[i], a3s[i]
        pc = q0 + u0 * t1 + 0.5 * a1 * t1 * t1  # end of phase 1 (the coast is linear from there)
        r3 = Ts[i] - t2
        cands = [q0, q1, pc, q1 - u1 * r3 + 0.5 * a3 * r3 * r3]
        if a1 != 0.0:
            ts = -u0 / a1
            if 0.0 < ts < t1:
                cands.append(q0 + u0 * ts + 0.5 * a1 * ts * ts)
        if a3 != 0.0:
            rs = u1 / a3
            if 0.0 < rs < r3:
                cands.append(q1 - u1 * rs + 0.5 * a3 * rs * rs)
        lo[i], hi[i] = min(cands), max(cands)
    return lo, hi


def profile_extrema(p0: np.ndarray, v0: np.ndarray, p1: np.ndarray, v1: np.ndarray, prof: Profile1D
                    ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`extrema_lists` of a :class:`Profile1D`, as arrays."""
    lists = [np.asarray(x, dtype=float).tolist() for x in (p0, v0, p1, v1, prof.t1, prof.t2, prof.a1, prof.a3,
                                                            prof.duration)]
    lo, hi = extrema_lists(*lists)
    return np.array(lo), np.array(hi)
