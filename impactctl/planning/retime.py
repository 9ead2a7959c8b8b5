"""Jerk-limited retiming of a planned acceleration-limited path (paper sec. III: "if any jerk
constraints exist, it can be used within the steering function").

The waypoints are the states where the planned path's segments join (position and velocity exactly as
planned, acceleration zero there), the start state (its own acceleration, so that a chained plan stays
acceleration-continuous) and the goal (its acceleration, zero when not given). Consecutive waypoints
are joined by Ruckig's time-optimal jerk-limited steer; a piece that leaves the position limits or is in
collision is split at the middle of the planned path between its waypoints and retried.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from impactctl.steering.trajectory import Segment, Trajectory
from impactctl.types import JointLimits, JointState

#: How often a failing stretch between two waypoints may be split in two.
MAX_SPLIT_DEPTH = 5
#: How many waypoints ahead a direct jerk-limited connection is tried.
LOOKAHEAD = 8


def _at(traj: Trajectory, t: float, limits: JointLimits | None = None) -> JointState:
    """The planned state at ``t`` [s]; acceleration zero, or the planned one when ``limits`` is given."""
    q, qd, qdd = traj.at_time(t)
    qdd = np.zeros_like(q) if limits is None else np.clip(qdd, -limits.a_max, limits.a_max)
    return JointState(q, qd, qdd)


def jerk_steer(start: JointState, goal: JointState, limits: JointLimits) -> Segment | None:
    """Ruckig steer; None also when Ruckig raises (it does for a boundary state at the velocity limit
    whose acceleration points outwards, e.g. from rounding, instead of returning an error code)."""
    from ruckig import RuckigError

    from impactctl.steering import ruckig_  # ruckig is imported only in jerk-limited mode

    try:
        return ruckig_.steer(start, goal, limits, check_position_limits=True)
    except RuckigError:
        return None


def retime_jerk_limited(traj: Trajectory, start: JointState, goal: JointState, limits: JointLimits,
                        edge_valid: Callable[[Segment], bool]) -> Trajectory | None:
    """Jerk-limited trajectory through (a subset of) the waypoints of ``traj``; None when a stretch
    cannot be made valid (within the limits and collision-free) even after ``MAX_SPLIT_DEPTH`` splits.

    From each waypoint, the farthest waypoint (up to ``LOOKAHEAD`` ahead) that a valid Ruckig steer
    reaches is connected -- Ruckig's steer is time-optimal between two states, so skipping waypoints
    never makes the trajectory slower. When not even the next waypoint can be reached, the planned
    path's state halfway between them is inserted as a waypoint, with the planned acceleration there
    (consistent with the path, so that short pieces follow it closely).

    Args:
        traj: Planned acceleration-limited path from ``start`` to ``goal``.
        start: Start state; its ``qdd`` (zero if None) is the first waypoint's acceleration.
        goal: Goal state; position, velocity and ``qdd`` (zero if None) are kept.
        limits: Joint limits including ``j_max``.
        edge_valid: Collision check of one segment.
    """
    times = list(np.concatenate((traj.segment_starts, [traj.duration])))
    times = [t for k, t in enumerate(times) if k == 0 or t > times[k - 1]]
    if len(times) < 2:
        times = [0.0, traj.duration]
    first = JointState(start.q, start.qd, start.acceleration)
    last = JointState(goal.q, goal.qd, goal.acceleration)
    states = [first] + [_at(traj, float(t)) for t in times[1:-1]] + [last]
    depth = [0] * len(states)  # how often the stretch ending at waypoint k was split

    out: list[Segment] = []
    current, i = first, 0
    while i < len(states) - 1:
        for j in range(min(len(states) - 1, i + LOOKAHEAD), i, -1):
            seg = jerk_steer(current, states[j], limits)
            if seg is not None and edge_valid(seg):
                out.append(seg)
                # Start the next piece where this one really ends: Ruckig meets its targets to ~1e-9
                # [rad], not bit-exactly, and q, qd, qdd must stay continuous.
                q, qd, qdd = seg.at_time(seg.duration)
                current, i = JointState(q, qd, qdd), j
                break
        else:
            if depth[i + 1] >= MAX_SPLIT_DEPTH or times[i + 1] - times[i] <= 1e-6:
                return None
            tm = 0.5 * (times[i] + times[i + 1])
            d = depth[i + 1] + 1
            times.insert(i + 1, tm)
            states.insert(i + 1, _at(traj, tm, limits))
            depth.insert(i + 1, d)
            depth[i + 2] = d
    return Trajectory(tuple(out))
