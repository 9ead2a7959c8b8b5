"""Edge validation at a stated resolution, validity checkers of stacked (multi-arm) joint spaces, and the
acceptance check of a planned leg at the tracker's rate (1 kHz)."""

from __future__ import annotations

import hashlib
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

from impactctl.errors import PlanningError
from impactctl.sampling import bisection_order
from impactctl.steering.trajectory import Trajectory

if TYPE_CHECKING:
    from impactctl.steering.trajectory import Segment

Validity = Callable[[np.ndarray], bool]
#: The first row of Q (k, n) a validity check refuses, rows checked in order and none after it (None: all pass).
RowScan = Callable[[np.ndarray], "int | None"]

#: Period of the samples a leg is re-checked at before it is accepted [s]: the simulation's and the
#: tracker's step (1 kHz), so no configuration the robot is commanded to is left unchecked.
TRACKING_PERIOD_S = 1e-3


#: Clearance [m] of the first swept certificates of a leg's samples (:func:`leg_collision`): samples whose
#: geometries all lie within this distance of a certified configuration's need no check of their own.
SWEEP_CLEARANCE = 0.02
#: A certificate refused at clearance c is retried on its window at c / SWEEP_REFINE, down to
#: MIN_SWEEP_CLEARANCE [m]; below that the window's samples are checked one by one.
SWEEP_REFINE = 4.0
MIN_SWEEP_CLEARANCE = 0.002


class CollisionModel(Protocol):
    """What the leg check needs of a collision checker (:class:`impactctl.robot.collision.CollisionChecker`)."""

    def is_valid(self, q_stacked: Any) -> bool: ...

    def first_collision(self, q_stacked: Any) -> str | None: ...


@runtime_checkable
class SweptCollisionModel(CollisionModel, Protocol):
    """A collision model with the swept certificate of :mod:`impactctl.robot.swept` (the sequencer's
    :class:`~impactctl.robot.collision.CollisionChecker`); :func:`leg_collision` uses it when present."""

    def rows_in_limits(self, Q: np.ndarray) -> np.ndarray: ...

    def displacement_bounds(self, Q: np.ndarray) -> np.ndarray: ...

    def is_clear_by(self, q_stacked: Any, clearance: float) -> bool: ...


@dataclass(frozen=True)
class LegCollision:
    """The first invalid sample of a leg: at ``time_s`` [s] from the leg's start, configuration ``q``,
    ``what`` = ``"a <-> b"`` (the colliding geometries) or the violated joint limit."""

    time_s: float
    q: np.ndarray
    what: str

    def __str__(self) -> str:
        return f"{self.what} at t = {self.time_s:.3f} s"


def check_count(duration: float, v_bound: float, resolution: float) -> int:
    """Number of intervals so that no joint moves more than ``resolution`` [rad] between checks.

    A joint moves at most ``v_bound`` [rad/s] (the largest velocity limit), so intervals of
    ``resolution / v_bound`` [s] bound every joint's motion by ``resolution``.
    """
    if duration <= 0.0:
        return 1
    return max(1, int(math.ceil(duration * v_bound / resolution)))


def speed_bound(segment: Segment, v_bound: float) -> float:
    """Largest joint speed along ``segment`` [rad/s]: exact for quadratic pieces (velocity is linear, so
    its extremes are at piece ends), ``v_bound`` (the largest velocity limit) otherwise."""
    c = segment.coeffs
    if segment.order != 2 or not np.all(c[..., 3] == 0.0):
        return v_bound
    h = np.diff(segment.breaks)[:, None]
    v = np.maximum(np.abs(c[..., 1]), np.abs(c[..., 1] + 2.0 * c[..., 2] * h))
    return float(min(v.max(), v_bound))


def row_scan(is_valid: Validity) -> RowScan:
    """``is_valid`` over the rows of a matrix, in order, up to the first it refuses.

    A :class:`~impactctl.robot.collision.CollisionChecker`'s ``is_valid`` gets the checker's own scan
    (``first_invalid_row``: the same answers without the per-call conversions, ~2 us of a ~10 us collision
    query); any other callable is called row by row.
    """
    owner = getattr(is_valid, "__self__", None)
    batch = getattr(owner, "first_invalid_row", None)
    if batch is not None and getattr(is_valid, "__name__", None) == "is_valid":
        return batch

    def scan(Q: np.ndarray) -> int | None:
        for k, q in enumerate(Q):
            if not is_valid(q):
                return k
        return None

    return scan


def edge_is_valid(segment: Segment, is_valid: Validity, resolution: float, v_bound: float,
                  check_start: bool = False, check_end: bool = False) -> bool:
    """True when ``is_valid`` holds at every check point of ``segment``.

    Check points are equally spaced in time so that no joint moves more than ``resolution`` [rad]
    between two of them (spacing = resolution / the largest joint speed on the segment); they are
    visited coarse to fine (midpoint first) so that an invalid edge is rejected after few checks.

    Args:
        segment: A :class:`impactctl.steering.trajectory.Segment`. Position and velocity limits are the
            steering function's business; this checks the configurations only.
        is_valid: Configuration validity (collision) check, q -> bool.
        resolution: Largest motion of any joint between two checks [rad].
        v_bound: Upper bound of every joint's speed (the largest velocity limit) [rad/s].
        check_start, check_end: Also check the end points (off when they are known-valid tree nodes).
    """
    return edge_scan(segment, row_scan(is_valid), resolution, v_bound, check_start, check_end) is None


#: :func:`edge_scan` evaluates and scans the first 1/EVAL_SHARE of an edge's check points (its coarse
#: points) before the rest: an invalid edge is mostly refused by them, and its other points are not computed.
EVAL_SHARE = 8


@lru_cache(maxsize=512)
def check_order(n: int) -> np.ndarray:
    """:func:`~impactctl.sampling.bisection_order` of ``n`` intervals as a read-only index array (kept: the
    planner asks for the same few counts again and again)."""
    idx = np.array(bisection_order(n), dtype=np.intp)
    idx.setflags(write=False)
    return idx


def edge_scan(segment: Segment, scan: RowScan, resolution: float, v_bound: float, check_start: bool = False,
              check_end: bool = False) -> int | None:
    """:func:`edge_is_valid` with a :data:`RowScan`: None when every check point is valid, else the number of
    points checked up to the first invalid one (in the order of :func:`edge_is_valid`: start, end, then coarse
    to fine)."""
    T = float(segment.duration)
    n = check_count(T, speed_bound(segment, v_bound), resolution)
    ends = ([0] if check_start else []) + ([n] if check_end else [])
    order = np.concatenate((np.array(ends, dtype=np.intp), check_order(n))) if ends else check_order(n)
    if not order.size:
        return None
    t = np.linspace(0.0, T, n + 1)[order]  # the check times in checking order
    first = max(1, -(-order.size // EVAL_SHARE))
    k = scan(segment.positions(t[:first]))
    if k is not None or first == order.size:
        return None if k is None else k + 1
    k = scan(segment.positions(t[first:]))
    return None if k is None else first + k + 1


def stacked_validity(checkers: Sequence[Validity], sizes: Sequence[int],
                     pair_check: Callable[[list[np.ndarray]], bool] | None = None) -> Validity:
    """Validity of a stacked joint space (e.g. two 7-DoF arms = 14 DoF).

    Args:
        checkers: One ``is_valid`` per robot, each on its own joint vector.
        sizes: DoF of each robot, in stacking order.
        pair_check: Optional check across robots (arm-arm collisions), given the split vectors.
    """
    if len(checkers) != len(sizes):
        raise PlanningError(f"{len(checkers)} validity checkers for {len(sizes)} robots",
                            hint="pass one checker per robot")
    bounds = np.cumsum([0, *sizes])
    total = int(bounds[-1])

    def is_valid(q: np.ndarray) -> bool:
        q = np.asarray(q, dtype=float)
        if q.shape != (total,):
            raise PlanningError(f"stacked configuration has shape {q.shape}, expected ({total},)")
        parts = [q[bounds[i]:bounds[i + 1]] for i in range(len(sizes))]
        if not all(bool(c(p)) for c, p in zip(checkers, parts, strict=True)):
            return False
        return True if pair_check is None else bool(pair_check(parts))

    return is_valid


def tracking_samples(duration: float, period: float = TRACKING_PERIOD_S) -> np.ndarray:
    """The times a leg of ``duration`` [s] is commanded at: 0, period, 2 period, ... and the end [s]."""
    n = int(math.floor(duration / period + 1e-9))
    t = np.arange(n + 1) * period
    return t if duration - t[-1] <= 1e-12 else np.append(t, duration)


@dataclass(frozen=True)
class TrackingStates:
    """A leg's states at its tracking samples (:func:`tracking_samples`): times (k,) [s] and q, q̇, q̈ (k, n),
    read-only."""

    times: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray


#: The last (trajectory, period, states) of :func:`tracking_states`: the leg check and the torque check of a
#: planned leg read the same samples of the same (immutable) trajectory.
_LAST_STATES: list[tuple[Trajectory, float, TrackingStates]] = []


def tracking_states(trajectory: Any, period: float = TRACKING_PERIOD_S) -> TrackingStates:
    """The states of ``trajectory`` at its tracking samples every ``period`` [s] (``trajectory.at_time`` on
    the array of sample times). A :class:`~impactctl.steering.trajectory.Trajectory` (immutable) keeps its
    last answer, found again by identity: the same arrays, evaluated once."""
    last = _LAST_STATES[0] if _LAST_STATES else None
    if last is not None and last[0] is trajectory and last[1] == period:
        return last[2]
    times = tracking_samples(float(trajectory.duration), period)
    q, qd, qdd = (np.atleast_2d(x) for x in trajectory.at_time(times))
    for a in (times, q, qd, qdd):
        a.setflags(write=False)
    states = TrackingStates(times, q, qd, qdd)
    if isinstance(trajectory, Trajectory):
        _LAST_STATES[:] = [(trajectory, period, states)]
    return states


def forget_last_states() -> None:
    """Drop :func:`tracking_states`' last answer (at the end of a plan: it would keep that trajectory alive)."""
    _LAST_STATES.clear()


def _samples_key(times: np.ndarray, Q: np.ndarray) -> bytes:
    """A 32-byte digest of a leg's samples (shape, configurations, times) for the ``checked_legs`` memo: equal
    samples give equal keys, and a leg's key costs 32 bytes instead of its samples' (~360 kB for a 3 s two-arm
    leg)."""
    digest = hashlib.blake2b(str(Q.shape).encode(), digest_size=32)
    digest.update(np.ascontiguousarray(Q).tobytes())
    digest.update(np.ascontiguousarray(times).tobytes())
    return digest.digest()


def leg_collision(trajectory: Any, checker: CollisionModel,
                  period: float = TRACKING_PERIOD_S) -> LegCollision | None:
    """The first sample of ``trajectory`` (every ``period`` [s], default 1 ms) that ``checker`` refuses, or None.

    This is the acceptance check of a leg: the planner's edge checks are spaced by a joint-space
    resolution; this check sees every configuration the 1 kHz tracker will be commanded to, against the
    same geometry (ground, fixtures, objects, held objects at true size plus the margin).

    With a :class:`SweptCollisionModel` the answer is the same, computed with fewer collision queries: the
    samples are covered by windows around a centre sample whose geometries all stay within a clearance c
    of the centre's (the cumulative bound of :mod:`impactctl.robot.swept`, eq. (1)); the centre checked
    with every margin raised by c certifies the whole window (no sample that collides can pass). A
    refused window is covered again at c / ``SWEEP_REFINE``, and below ``MIN_SWEEP_CLEARANCE`` its samples
    are checked one by one, in order, so the first invalid sample is exactly the one a sample-by-sample
    scan finds. The joint limits are checked at every sample (vectorised).

    A checker with a ``checked_legs`` memo (the :class:`~impactctl.robot.collision.CollisionChecker`, one per built
    geometry, shared with its views) answers samples it checked before from it: a leg a skill checked (a two-arm
    toss's run-up) is not checked again when the sequencer accepts it.
    """
    if not (math.isfinite(period) and period > 0):
        raise PlanningError(f"period = {period} must be > 0 [s]")
    states = tracking_states(trajectory, period)
    times, Q = states.times, states.q
    checked: dict[bytes, LegCollision | None] | None = getattr(checker, "checked_legs", None)
    key = b"" if checked is None else _samples_key(times, Q)
    if checked is not None and key in checked:  # these very samples against this very world: checked before
        return checked[key]
    if isinstance(checker, SweptCollisionModel):
        k = _first_invalid_swept(checker, Q)
    else:
        k = next((i for i, q in enumerate(Q) if not checker.is_valid(q)), None)
    hit = None if k is None else LegCollision(float(times[k]), Q[k].copy(),
                                              checker.first_collision(Q[k]) or "invalid configuration")
    if checked is not None:
        checked[key] = hit
    return hit


def _first_invalid_swept(checker: SweptCollisionModel, Q: np.ndarray) -> int | None:
    """Index of the first row of Q that ``checker.is_valid`` refuses (see :func:`leg_collision`)."""
    inside = checker.rows_in_limits(Q)
    limit = int(np.argmin(inside)) if not inside.all() else None
    if limit is not None:
        checker.is_valid(Q[limit])  # raises on NaN/inf, as the sample-by-sample scan does
    hi = Q.shape[0] if limit is None else limit
    L = checker.displacement_bounds(Q[:hi]) if hi > 0 else np.zeros((1, 0))
    hit = _first_colliding(checker, Q, L, 0, hi, SWEEP_CLEARANCE)
    return hit if hit is not None else limit


def _first_colliding(checker: SweptCollisionModel, Q: np.ndarray, L: np.ndarray, lo: int, hi: int,
                     clearance: float) -> int | None:
    """First row in [lo, hi) of Q (all within the limits) that collides, covering the rows with windows
    certified at ``clearance`` [m]; L: the cumulative displacement bounds (n_arms, >= hi) of the rows."""
    reach = _reach(L, lo, hi, clearance)
    i = lo
    while i < hi:
        centre = min(hi - 1, reach[i - lo])
        end = min(hi - 1, reach[centre - lo])
        if not checker.is_clear_by(Q[centre], clearance):
            finer = clearance / SWEEP_REFINE
            if finer >= MIN_SWEEP_CLEARANCE:
                hit = _first_colliding(checker, Q, L, i, end + 1, finer)
            else:
                hit = next((k for k in range(i, end + 1) if not checker.is_valid(Q[k])), None)
            if hit is not None:
                return hit
        i = end + 1
    return None


def _reach(L: np.ndarray, lo: int, hi: int, clearance: float) -> list[int]:
    """Per row r in [lo, hi), the last row k whose cumulative bound is within ``clearance`` [m] of row r's for
    every arm, L_a[k] <= L_a[r] + clearance (the rows a certificate at r covers onwards), for all rows at once."""
    last = np.minimum.reduce([np.searchsorted(La, La[lo:hi] + clearance, side="right") for La in L]) - 1
    return list(last.tolist())


def accept_leg(plan: Callable[[float], Any], checker: CollisionModel, what: str, resolution: float,
               attempts: int = 3) -> Any:
    """Plan a leg with ``plan(edge_resolution_rad)`` (a :class:`~impactctl.planning.result.PlanResult`) until
    it passes :func:`leg_collision`; re-plans up to ``attempts`` times.

    Attempt k plans with the edge checks ``resolution / 2**k`` apart: a leg that collided between the
    planner's checks is not found again by the next attempt. (Re-planning at the same resolution does: a
    direct connection of the start to a goal takes no random draw, so every attempt returns the same leg
    and the same collision.)

    Returns the first result that is not found (the caller reports the planner's status) or whose
    trajectory is valid at every 1 ms sample. Raises PlanningError naming the colliding geometries when
    every attempt collides between the planner's edge checks.
    """
    hit = None
    for attempt in range(max(1, attempts)):
        res = plan(resolution / 2**attempt)
        if not res.found:
            return res
        hit = leg_collision(res.trajectory, checker)
        if hit is None:
            return res
    raise PlanningError(f"{what}: every planned trajectory collides between the planner's edge checks "
                        f"({attempts} attempts, the last at {resolution / 2**(attempts - 1):.4g} rad; "
                        f"last: {hit})",
                        hint="lower planner.edge_resolution_rad, or give the obstacle named more room")


def require_clear(trajectory: Any, checker: CollisionModel, what: str,
                  hint: str = "move the obstacle named, or the target, away") -> None:
    """Raise PlanningError naming what collides with what (and ``hint``, how to fix it) when ``trajectory``
    fails :func:`leg_collision`."""
    hit = leg_collision(trajectory, checker)
    if hit is not None:
        raise PlanningError(f"{what} collides: {hit}", hint=hint)
