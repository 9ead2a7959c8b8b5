"""Time-optimal shortcutting of a state-space trajectory (Hauser & Ng-Thow-Hing, ICRA 2010).

Pick two random times t_a < t_b along the trajectory, steer directly between the states there
(position and velocity), and keep the new piece when it is valid and faster than t_b - t_a. The start
and end states of the trajectory never change (position, velocity), so a shortcut trajectory still
passes its via-points exactly.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from impactctl.steering.trajectory import Segment, Trajectory
from impactctl.types import JointState

#: Smallest time saving [s] that counts as an improvement (below it, rounding would accumulate).
MIN_GAIN_S = 1e-6
#: Shortest stretch [s] worth shortcutting.
MIN_SPAN_S = 1e-3


def _merge(parts: list[Segment]) -> Segment:
    """One piecewise polynomial made of consecutive segments (continuity holds by construction)."""
    breaks, coeffs, offset = [np.zeros(1)], [], 0.0
    for p in parts:
        breaks.append(p.breaks[1:] + offset)
        coeffs.append(p.coeffs)
        offset += p.duration
    return Segment(np.concatenate(breaks), np.concatenate(coeffs), order=min(p.order for p in parts))


def shortcut(traj: Trajectory, steer: Callable[[JointState, JointState, float], Segment | None],
             edge_valid: Callable[[Segment], bool], rng: np.random.Generator, iterations: int,
             time_s: float = float("inf"), *,
             goto_time: Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], np.ndarray],
             batch: int = 16, tries: int = 3, stall: int | None = None,
             stop: Callable[[], bool] | None = None,
             on_time_cap: Callable[[], None] | None = None) -> tuple[Trajectory, int]:
    """Shorten ``traj`` by direct steers between random pairs of its states.

    Pairs are drawn ``batch`` at a time; their exact synchronised go-to times come from one vectorised
    call, and the pairs that would save time are steered, largest saving first (at most ``tries`` of
    them), until one is valid and replaces its stretch (the rest of the batch is then stale and
    dropped). Each pair drawn counts as one attempt.

    Args:
        traj: The trajectory to shorten.
        steer: (start, goal, duration [s]) -> segment, or None when it would leave the position limits;
            the duration is the ``goto_time`` (a lower bound for a jerk-limited steer, which may ignore it).
            On a jerk-limited (cubic) trajectory the states carry their accelerations.
        edge_valid: Validity check of one segment (collisions at the planner's resolution).
        rng: Source of the random times.
        iterations: Attempts (pairs) at most.
        time_s: Wall-clock cap [s] (a safety cap: the result depends on it only when it is hit first).
        goto_time: (q0, v0, q1, v1) rows -> synchronised minimum durations [s] (N,); pairs it gives no
            saving are not steered (DIMIT's time is a lower bound of the jerk-limited one).
        batch: Pairs per vectorised evaluation.
        tries: Pairs steered and checked at most per batch.
        on_time_cap: Called once when the wall-clock cap ``time_s`` ended the attempts before the
            iteration criteria did (the result then depends on the machine's speed).
        stall: Stop after this many consecutive batches without a kept shortcut (None: never).

    Returns:
        (shortened trajectory, attempts made).
    """
    t_end = time.perf_counter() + time_s
    # Work on one merged piecewise polynomial (cheap cuts); remember where the edges join (waypoints).
    path = _merge(list(traj.segments))
    joins = np.asarray(traj.segment_starts[1:], dtype=float)
    changed, done, idle = False, 0, 0
    while (done < iterations and time.perf_counter() < t_end and (stall is None or idle < stall)
           and (stop is None or not stop())):
        b = min(batch, iterations - done)
        done += b
        T = path.duration
        t = np.sort(rng.uniform(0.0, T, (b, 2)), axis=1)
        q, qd, qdd = path.at_time(t.reshape(-1))
        q, qd, qdd = q.reshape(b, 2, -1), qd.reshape(b, 2, -1), qdd.reshape(b, 2, -1)
        t_go = np.asarray(goto_time(q[:, 0], qd[:, 0], q[:, 1], qd[:, 1]), dtype=float).reshape(b)
        gain = (t[:, 1] - t[:, 0]) - t_go
        idle += 1
        ok = (t[:, 1] - t[:, 0] >= MIN_SPAN_S) & (gain > MIN_GAIN_S) & np.isfinite(t_go)
        kept: list[tuple[float, float, float]] = []  # (t_a, t_b, time saved) in this batch's time frame
        tried = 0
        for j in np.flatnonzero(ok)[np.argsort(-gain[ok], kind="stable")]:
            if tried >= tries:
                break
            ta, tb = float(t[j, 0]), float(t[j, 1])
            if any(ta < kb and tb > ka for ka, kb, _ in kept):
                continue  # overlaps a stretch replaced in this batch: its states are gone
            tried += 1
            if path.order == 3:  # jerk-limited: the states carry their accelerations
                a, z = JointState(q[j, 0], qd[j, 0], qdd[j, 0]), JointState(q[j, 1], qd[j, 1], qdd[j, 1])
            else:
                a, z = JointState(q[j, 0], qd[j, 0]), JointState(q[j, 1], qd[j, 1])
            seg = steer(a, z, float(t_go[j]))
            if seg is None or seg.duration > (tb - ta) - MIN_GAIN_S or not edge_valid(seg):
                continue
            # A pair before or after the stretches replaced earlier in the batch still holds; later
            # stretches moved earlier by what those saved.
            off = sum(saved for _, kb, saved in kept if kb <= ta)
            ca, cb, T = ta - off, tb - off, path.duration
            parts = [p for p in (path.sub(0.0, ca), seg, path.sub(min(cb, T), T)) if p.duration > 0.0]
            path = _merge(parts)
            saved = (tb - ta) - seg.duration
            joins = np.concatenate((joins[joins < ca], [ca, ca + seg.duration], joins[joins > cb] - saved))
            kept.append((ta, tb, saved))
            changed, idle = True, 0
    if (on_time_cap is not None and time.perf_counter() >= t_end and done < iterations
            and (stall is None or idle < stall) and (stop is None or not stop())):
        on_time_cap()
    if not changed:
        return traj, done
    T = path.duration
    cuts = np.unique(np.concatenate(([0.0], joins[(joins > 0.0) & (joins < T)], [T])))
    return Trajectory(tuple(path.sub(a, b) for a, b in zip(cuts[:-1], cuts[1:], strict=True) if b > a)), done
