"""Joint trajectories as piecewise polynomials (up to cubic) with analytic evaluation and extrema.

A :class:`Segment` is one steer: common breakpoints ``breaks`` (m+1,) starting at 0 and coefficients
``coeffs`` (m, n, 4) in local time ``tau = t - breaks[k]``: ``q = c0 + c1 tau + c2 tau^2 + c3 tau^3``.
DIMIT segments have quadratic pieces (``order=2``: q, qd continuous), Ruckig segments cubic pieces
(``order=3``: q, qd, qdd continuous). A :class:`Trajectory` is a continuous chain of segments.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np
import numpy.typing as npt

from impactctl.errors import SteeringError
from impactctl.types import JointState

#: Times may exceed [0, duration] by this much [s] (then they are clamped).
TIME_ATOL = 1e-9
#: Continuity tolerance between chained segments (relative to 1 + |value|).
JOIN_RTOL = 1e-9


def _eval(breaks: np.ndarray, coeffs: np.ndarray, duration: float, t: float | np.ndarray
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    if np.ndim(t) == 0:  # one time: the 1 kHz tracker's hot path, without array bookkeeping
        return _eval_scalar(breaks, coeffs, duration, float(t))
    t = np.asarray(t, dtype=float)
    if not np.all(np.isfinite(t)):
        raise SteeringError("time contains non-finite values")
    if t.size and (t.min() < -TIME_ATOL or t.max() > duration + TIME_ATOL):
        raise SteeringError(f"time {t.min() if t.min() < 0 else t.max()} [s] is outside [0, {duration}]")
    t = np.clip(t, 0.0, duration)
    m = coeffs.shape[0]
    idx = np.clip(np.searchsorted(breaks, t, side="right") - 1, 0, m - 1)
    tau = (t - breaks[idx])[..., None]
    c = coeffs[idx]
    c0, c1, c2, c3 = c[..., 0], c[..., 1], c[..., 2], c[..., 3]
    q = c0 + tau * (c1 + tau * (c2 + tau * c3))
    qd = c1 + tau * (2.0 * c2 + 3.0 * tau * c3)
    qdd = 2.0 * c2 + 6.0 * tau * c3
    return q, qd, qdd


def _eval_scalar(breaks: np.ndarray, coeffs: np.ndarray, duration: float, t: float
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    if not math.isfinite(t):
        raise SteeringError("time contains non-finite values")
    if t < -TIME_ATOL or t > duration + TIME_ATOL:
        raise SteeringError(f"time {t} [s] is outside [0, {duration}]")
    t = min(max(t, 0.0), duration)
    i = min(max(int(np.searchsorted(breaks, t, side="right")) - 1, 0), coeffs.shape[0] - 1)
    tau = t - float(breaks[i])
    c = coeffs[i]
    c1, c2, c3 = c[:, 1], c[:, 2], c[:, 3]
    q = c[:, 0] + tau * (c1 + tau * (c2 + tau * c3))
    qd = c1 + tau * (2.0 * c2 + 3.0 * tau * c3)
    qdd = 2.0 * c2 + 6.0 * tau * c3
    return q, qd, qdd


def _extrema(breaks: np.ndarray, coeffs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Analytic min/max of every DoF: piece end points and the real roots of q'(tau) inside pieces."""
    h = np.diff(breaks)[:, None]
    c0, c1, c2, c3 = (coeffs[..., k] for k in range(4))
    A, B, C = 3.0 * c3, 2.0 * c2, c1  # q'(tau) = A tau^2 + B tau + C
    with np.errstate(divide="ignore", invalid="ignore"):
        disc = B * B - 4.0 * A * C
        sq = np.sqrt(np.maximum(disc, 0.0))
        qq = -0.5 * (B + np.where(B >= 0.0, sq, -sq))
        r1 = np.where(A != 0.0, qq / A, np.nan)
        r2 = np.where(qq != 0.0, C / qq, np.nan)  # the linear root -C/B when A == 0
    cands = [np.zeros_like(c0), np.broadcast_to(h, c0.shape)]
    for r in (r1, r2):
        ok = (disc >= 0.0) & np.isfinite(r) & (r > 0.0) & (r < h)
        cands.append(np.where(ok, r, 0.0))
    tau = np.stack(cands)
    q = c0 + tau * (c1 + tau * (c2 + tau * c3))
    return q.min(axis=(0, 1)), q.max(axis=(0, 1))


def _sample_times(duration: float, dt: float, include_end: bool) -> np.ndarray:
    if not (np.isfinite(dt) and dt > 0):
        raise SteeringError(f"dt = {dt} must be > 0 [s]")
    k = int(np.floor(duration / dt + 1e-9))
    t = np.arange(k + 1) * dt
    t = t[t <= duration + TIME_ATOL]
    if include_end and duration - t[-1] > 1e-12:
        t = np.append(t, duration)
    return np.minimum(t, duration)


@dataclass(frozen=True, eq=False)
class Segment:
    """One steer: a piecewise polynomial in joint space.

    Attributes:
        breaks: Piece boundaries [s], shape (m+1,), ``breaks[0] == 0``, non-decreasing.
        coeffs: Local-time coefficients, shape (m, n, 4): [rad], [rad/s], [rad/s^2], [rad/s^3].
        order: 2 (acceleration-limited; q, qd continuous) or 3 (jerk-limited; q, qd, qdd continuous).
    """

    breaks: np.ndarray
    coeffs: np.ndarray
    order: int = 2

    def __post_init__(self) -> None:
        b = np.array(self.breaks, dtype=float).reshape(-1)
        c = np.array(self.coeffs, dtype=float)
        if c.ndim != 3 or c.shape[-1] != 4 or b.size != c.shape[0] + 1 or c.shape[0] < 1:
            raise SteeringError(f"segment shapes breaks {b.shape}, coeffs {c.shape} are inconsistent; "
                                "expected (m+1,) and (m, n, 4)")
        if not (np.all(np.isfinite(b)) and np.all(np.isfinite(c))):
            raise SteeringError("segment contains non-finite breaks or coefficients")
        if b[0] != 0.0 or np.any(np.diff(b) < 0.0):
            raise SteeringError("segment breaks must start at 0 and be non-decreasing")
        if self.order not in (2, 3):
            raise SteeringError(f"segment order = {self.order} must be 2 or 3")
        b.setflags(write=False)
        c.setflags(write=False)
        object.__setattr__(self, "breaks", b)
        object.__setattr__(self, "coeffs", c)

    @staticmethod
    def of_pieces(breaks: np.ndarray, coeffs: np.ndarray, order: int = 2) -> Segment:
        """A segment of arrays built by a steering function (finite, breaks from 0 non-decreasing, shapes
        (m+1,) and (m, n, 4) by construction): taken as they are, without the checks and copies of the
        constructor (made read-only). Anything else goes through ``Segment(breaks, coeffs, order)``."""
        seg = object.__new__(Segment)
        breaks.setflags(write=False)
        coeffs.setflags(write=False)
        object.__setattr__(seg, "breaks", breaks)
        object.__setattr__(seg, "coeffs", coeffs)
        object.__setattr__(seg, "order", order)
        return seg

    @staticmethod
    def constant(q: npt.ArrayLike, qd: npt.ArrayLike | None = None, qdd: npt.ArrayLike | None = None,
                 order: int = 2) -> Segment:
        """A zero-duration segment at state (q, qd, qdd) (the steer between equal states)."""
        q = np.asarray(q, dtype=float)
        qd = np.zeros_like(q) if qd is None else np.asarray(qd, dtype=float)
        qdd = np.zeros_like(q) if qdd is None else np.asarray(qdd, dtype=float)
        c = np.stack([q, qd, 0.5 * qdd, np.zeros_like(q)], axis=-1)[None]
        return Segment(np.zeros(2), c, order=order)

    @property
    def duration(self) -> float:
        """Duration [s]."""
        return float(self.breaks[-1])

    @property
    def dof(self) -> int:
        return int(self.coeffs.shape[1])

    def at_time(self, t: float | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, qd, qdd) at time(s) ``t`` [s]; shape (n,) for scalar t, (len(t), n) for arrays."""
        return _eval(self.breaks, self.coeffs, self.duration, t)

    def positions(self, t: np.ndarray) -> np.ndarray:
        """q at the times ``t`` (k,) [s], any order, each within [0, duration] -- the planner's edge check
        points (``linspace(0, duration)`` in checking order): ``at_time(t)[0]`` bit for bit, without its
        range checks and the velocities and accelerations (the edge checks' inner loop)."""
        c = self.coeffs
        idx = np.searchsorted(self.breaks, t, side="right") - 1
        np.clip(idx, 0, c.shape[0] - 1, out=idx)
        tau = (t - self.breaks[idx])[:, None]
        c = c[idx]
        return c[..., 0] + tau * (c[..., 1] + tau * (c[..., 2] + tau * c[..., 3]))

    def state_at(self, t: float) -> JointState:
        q, qd, qdd = self.at_time(float(t))
        return JointState(q, qd, qdd if self.order == 3 else None)

    @property
    def start_state(self) -> JointState:
        return self.state_at(0.0)

    @property
    def end_state(self) -> JointState:
        return self.state_at(self.duration)

    def sample(self, dt: float, include_end: bool = True
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(t, Q, QD, QDD) on the grid 0, dt, 2dt, ... (plus the end time if ``include_end``)."""
        t = _sample_times(self.duration, dt, include_end)
        return (t, *self.at_time(t))

    def position_extrema(self) -> tuple[np.ndarray, np.ndarray]:
        """Analytic (min (n,), max (n,)) position over the whole segment [rad]."""
        return _extrema(self.breaks, self.coeffs)

    def sub(self, t0: float, t1: float) -> Segment:
        """The piece between ``t0`` and ``t1`` [s], re-based to start at 0."""
        t0, t1 = float(t0), float(t1)
        if not (-TIME_ATOL <= t0 <= t1 + TIME_ATOL and t1 <= self.duration + TIME_ATOL):
            raise SteeringError(f"sub({t0}, {t1}) is outside [0, {self.duration}] or reversed")
        t0 = min(max(t0, 0.0), self.duration)
        t1 = min(max(t1, t0), self.duration)
        b = self.breaks
        inner = b[(b > t0) & (b < t1)]
        nb = np.concatenate(([t0], inner, [t1]))
        q, qd, qdd = self.at_time(nb[:-1])  # pieces chosen by their start (side="right" in _eval)
        mids = np.minimum(0.5 * (nb[:-1] + nb[1:]), self.duration)
        k = np.clip(np.searchsorted(b, mids, side="right") - 1, 0, self.coeffs.shape[0] - 1)
        c3 = self.coeffs[k, :, 3]
        # Re-expand each piece about its new start (Taylor shift): c2' = q''/2, c3' = c3.
        c = np.stack([q, qd, 0.5 * qdd, c3], axis=-1)
        return Segment(nb - t0, c, order=self.order)

    def to_dict(self) -> dict:
        return {"order": self.order, "breaks": self.breaks.tolist(), "coeffs": self.coeffs.tolist()}

    @staticmethod
    def from_dict(d: dict) -> Segment:
        try:
            return Segment(np.asarray(d["breaks"], float), np.asarray(d["coeffs"], float), int(d["order"]))
        except (KeyError, TypeError, ValueError) as exc:
            raise SteeringError(f"invalid segment data: {exc}") from exc


def _close(a: np.ndarray, b: np.ndarray) -> bool:
    return bool(np.all(np.abs(a - b) <= JOIN_RTOL * (1.0 + np.abs(a))))


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A continuous chain of segments (q and qd continuous; qdd too between jerk-limited segments)."""

    segments: tuple[Segment, ...] = field(default=())

    def __post_init__(self) -> None:
        segs = tuple(self.segments)
        if not segs or not all(isinstance(s, Segment) for s in segs):
            raise SteeringError("a Trajectory needs at least one Segment")
        for i, (a, b) in enumerate(zip(segs[:-1], segs[1:], strict=True)):
            if a.dof != b.dof:
                raise SteeringError(f"segment {i + 1} has {b.dof} DoF, segment {i} has {a.dof}")
            qa, va, aa = a.at_time(a.duration)
            qb, vb, ab = b.at_time(0.0)
            if not (_close(qa, qb) and _close(va, vb)):
                raise SteeringError(f"segment {i + 1} does not start where segment {i} ends "
                                    f"(|dq| = {np.abs(qa - qb).max():.3g}, |dqd| = {np.abs(va - vb).max():.3g})")
            if a.order == 3 and b.order == 3 and not _close(aa, ab):
                raise SteeringError(f"segment {i + 1} acceleration jumps by {np.abs(aa - ab).max():.3g}")
        object.__setattr__(self, "segments", segs)

    @cached_property
    def _pp(self) -> tuple[np.ndarray, np.ndarray]:
        offs = self.segment_starts
        breaks = [np.array([0.0])] + [s.breaks[1:] + o for s, o in zip(self.segments, offs, strict=True)]
        return np.concatenate(breaks), np.concatenate([s.coeffs for s in self.segments])

    @cached_property
    def segment_starts(self) -> np.ndarray:
        """Start time [s] of each segment."""
        return np.concatenate(([0.0], np.cumsum([s.duration for s in self.segments])[:-1]))

    @cached_property
    def duration(self) -> float:
        return float(sum(s.duration for s in self.segments))

    @property
    def dof(self) -> int:
        return self.segments[0].dof

    @property
    def order(self) -> int:
        return 3 if all(s.order == 3 for s in self.segments) else 2

    def at_time(self, t: float | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, qd, qdd) at time(s) ``t`` [s]; shape (n,) for scalar t, (len(t), n) for arrays."""
        b, c = self._pp
        return _eval(b, c, self.duration, t)

    def state_at(self, t: float) -> JointState:
        q, qd, qdd = self.at_time(float(t))
        return JointState(q, qd, qdd if self.order == 3 else None)

    @property
    def start_state(self) -> JointState:
        return self.segments[0].start_state

    @property
    def end_state(self) -> JointState:
        return self.segments[-1].end_state

    def sample(self, dt: float, include_end: bool = True
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(t, Q, QD, QDD) on the grid 0, dt, 2dt, ... (plus the end time if ``include_end``)."""
        t = _sample_times(self.duration, dt, include_end)
        return (t, *self.at_time(t))

    def position_extrema(self) -> tuple[np.ndarray, np.ndarray]:
        """Analytic (min (n,), max (n,)) position over the whole trajectory [rad]."""
        return _extrema(*self._pp)

    def append(self, other: Segment | Trajectory) -> Trajectory:
        """A new trajectory: this one followed by ``other`` (must start where this one ends)."""
        more = (other,) if isinstance(other, Segment) else tuple(other.segments)
        return Trajectory(self.segments + more)

    @staticmethod
    def concat(*parts: Segment | Trajectory) -> Trajectory:
        segs: list[Segment] = []
        for p in parts:
            segs.extend([p] if isinstance(p, Segment) else p.segments)
        return Trajectory(tuple(segs))

    def sub(self, t0: float, t1: float) -> Trajectory:
        """The part between ``t0`` and ``t1`` [s] as a new trajectory starting at time 0."""
        T = self.duration
        if not (-TIME_ATOL <= t0 <= t1 + TIME_ATOL and t1 <= T + TIME_ATOL):
            raise SteeringError(f"sub({t0}, {t1}) is outside [0, {T}] or reversed")
        t0 = min(max(float(t0), 0.0), T)
        t1 = min(max(float(t1), t0), T)
        out = []
        for s, o in zip(self.segments, self.segment_starts, strict=True):
            a, b = max(t0, o), min(t1, o + s.duration)
            if b > a:
                out.append(s.sub(a - o, b - o))
        if not out:  # t0 == t1: a zero-duration piece at that instant
            k = int(np.clip(np.searchsorted(self.segment_starts, t0, side="right") - 1, 0,
                            len(self.segments) - 1))
            s, o = self.segments[k], self.segment_starts[k]
            out.append(s.sub(t0 - o, t0 - o))
        return Trajectory(tuple(out))

    def to_dict(self) -> dict:
        return {"segments": [s.to_dict() for s in self.segments]}

    @staticmethod
    def from_dict(d: dict) -> Trajectory:
        try:
            segs = d["segments"]
        except (KeyError, TypeError) as exc:
            raise SteeringError(f"invalid trajectory data: {exc}") from exc
        return Trajectory(tuple(Segment.from_dict(s) for s in segs))

    def save_npz(self, path: str | Path) -> None:
        arrays: dict[str, np.ndarray] = {"n_segments": np.array(len(self.segments))}
        for i, s in enumerate(self.segments):
            arrays[f"breaks_{i}"] = s.breaks
            arrays[f"coeffs_{i}"] = s.coeffs
            arrays[f"order_{i}"] = np.array(s.order)
        np.savez(path, allow_pickle=True, **arrays)  # the default, explicit: **arrays then only fills **kwds

    @staticmethod
    def load_npz(path: str | Path) -> Trajectory:
        with np.load(path) as z:
            try:
                n = int(z["n_segments"])
                segs = tuple(Segment(z[f"breaks_{i}"], z[f"coeffs_{i}"], int(z[f"order_{i}"]))
                             for i in range(n))
            except KeyError as exc:
                raise SteeringError(f"{path}: not a trajectory file ({exc})") from exc
        return Trajectory(segs)
