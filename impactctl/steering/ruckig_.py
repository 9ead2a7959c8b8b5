"""Jerk-limited, time-synchronised steering with Ruckig (community edition; paper sec. III, ref. [26]).

State = (q, qd, qdd). Ruckig's community edition ignores position limits, so the segment's position
extrema are checked here, analytically, on the cubic pieces. Intermediate waypoints are never used (they
call a cloud service). Without a jerk limit Ruckig solves exactly the DIMIT problem, which makes it the
test oracle of :mod:`impactctl.steering.dimit`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from impactctl.errors import SteeringError
from impactctl.steering.dimit import POS_ATOL, VEL_RTOL, _states
from impactctl.steering.trajectory import Segment
from impactctl.types import JointLimits, JointState

if TYPE_CHECKING:  # ruckig ships no type information: these are Any to mypy, names for the reader
    from ruckig import InputParameter, Ruckig
    from ruckig import Trajectory as RuckigTrajectory

#: Phase boundaries closer than this [s] are merged.
_T_MERGE = 1e-12

_SOLVERS: dict[int, tuple[Ruckig, InputParameter, RuckigTrajectory]] = {}


def _solver(n: int) -> tuple[Ruckig, InputParameter, RuckigTrajectory]:
    """One Ruckig, InputParameter, Trajectory triple per DoF count (built once, reused)."""
    if n not in _SOLVERS:
        from ruckig import InputParameter, Ruckig, Trajectory
        _SOLVERS[n] = (Ruckig(n), InputParameter(n), Trajectory(n))
    return _SOLVERS[n]


def _calculate(start: JointState, goal: JointState, limits: JointLimits, jerk: bool
               ) -> RuckigTrajectory | None:
    """Run Ruckig; returns its Trajectory, or None when it finds no trajectory."""
    from ruckig import Result

    _states(start, goal, limits)
    if jerk and limits.j_max is None:
        raise SteeringError("jerk-limited steering needs limits.j_max", hint="set j_max or use DIMIT")
    if jerk:
        for name, s in (("start", start), ("goal", goal)):
            over = np.abs(s.acceleration) > limits.a_max * (1.0 + VEL_RTOL)
            if over.any():
                i = int(np.flatnonzero(over)[0])
                raise SteeringError(f"{name}.qdd[{i}] = {s.acceleration[i]} exceeds the acceleration limit "
                                    f"{limits.a_max[i]} (joint {i})")
    otg, inp, traj = _solver(limits.dof)
    inp.current_position = start.q
    inp.current_velocity = np.clip(start.qd, -limits.v_max, limits.v_max)
    inp.target_position = goal.q
    inp.target_velocity = np.clip(goal.qd, -limits.v_max, limits.v_max)
    inp.max_velocity = limits.v_max
    inp.max_acceleration = limits.a_max
    if jerk:
        inp.current_acceleration = np.clip(start.acceleration, -limits.a_max, limits.a_max)
        inp.target_acceleration = np.clip(goal.acceleration, -limits.a_max, limits.a_max)
        inp.max_jerk = limits.j_max
    else:
        zeros = np.zeros(limits.dof)
        inp.current_acceleration = zeros
        inp.target_acceleration = zeros
        inp.max_jerk = np.full(limits.dof, np.inf)
    try:
        result = otg.calculate(inp, traj)
    except ValueError:  # e.g. "-101 is not a valid Result": trajectory longer than 7000 s
        return None
    if result not in (Result.Working, Result.Finished):
        return None
    return traj


def min_time(start: JointState, goal: JointState, limits: JointLimits, jerk: bool = True) -> float:
    """Ruckig's time-synchronised minimum duration [s] (inf when Ruckig finds no trajectory)."""
    traj = _calculate(start, goal, limits, jerk)
    return float("inf") if traj is None else float(traj.duration)


def _breaks(traj: RuckigTrajectory) -> np.ndarray:
    """Union of every DoF's phase boundaries: pre-brake, the 7 phases, post-profile."""
    T = float(traj.duration)
    cuts = [0.0, T]
    for prof in traj.profiles[0]:
        t0 = 0.0
        for t in list(prof.brake.t) + list(prof.t) + list(prof.accel.t):
            t0 += t
            cuts.append(t0)
    c = np.unique(np.clip(np.array(cuts), 0.0, T))
    keep = np.concatenate(([True], np.diff(c) > _T_MERGE))
    c = c[keep]
    c[-1] = T
    return c if c.size >= 2 else np.array([0.0, T])


def _to_segment(traj: RuckigTrajectory, jerk: bool, j_max: np.ndarray | None = None) -> Segment:
    """Cubic pieces: (p, v, a) at each piece start from ``at_time``, jerk from the acceleration at its middle."""
    b = _breaks(traj)
    starts, ends = b[:-1], b[1:]
    mids = 0.5 * (starts + ends)
    n = traj.degrees_of_freedom
    m = starts.size
    P = np.empty((m, n))
    V = np.empty((m, n))
    A0 = np.empty((m, n))
    Am = np.empty((m, n))
    for k in range(m):
        p, v, a = traj.at_time(float(starts[k]))
        P[k], V[k], A0[k] = p, v, a
        Am[k] = traj.at_time(float(mids[k]))[2]
    h = (ends - starts)[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        J = np.where(h > 0.0, (Am - A0) / (0.5 * h), 0.0) if jerk else np.zeros_like(A0)
    if jerk and j_max is not None:
        # Rounding in (a_mid - a_start)/(h/2) on very short pieces can exceed j_max by ~1e-9 relative;
        # the true jerk is within the limit, and clipping moves the piece end by at most ~|dj| h^3/6.
        J = np.clip(J, -j_max, j_max)
    if not jerk:  # acceleration-limited: take the piece's constant acceleration at its middle
        A0 = Am
    coeffs = np.stack([P, V, 0.5 * A0, J / 6.0], axis=-1)
    return Segment(b, coeffs, order=3 if jerk else 2)


def steer(start: JointState, goal: JointState, limits: JointLimits, *,
          check_position_limits: bool = True, jerk: bool = True) -> Segment | None:
    """Time-synchronised jerk-limited segment (Ruckig) from ``start`` to ``goal``.

    Args:
        start, goal: Boundary states (q [rad], qd [rad/s], qdd [rad/s^2]; qdd None means 0).
        limits: Joint limits; needs ``j_max`` when ``jerk``.
        check_position_limits: Reject (None) a segment whose analytic extrema leave [q_min, q_max].
        jerk: False gives Ruckig's acceleration-limited profile (same durations as DIMIT).

    Returns:
        The :class:`Segment` (order 3 when jerk-limited), or None when Ruckig finds no trajectory or it
        leaves the position limits.
    """
    traj = _calculate(start, goal, limits, jerk)
    if traj is None:
        return None
    if traj.duration == 0.0:
        return Segment.constant(start.q, start.qd, start.acceleration, order=3 if jerk else 2)
    seg = _to_segment(traj, jerk, limits.j_max)
    if check_position_limits:
        lo, hi = seg.position_extrema()
        if np.any(lo < limits.q_min - POS_ATOL) or np.any(hi > limits.q_max + POS_ATOL):
            return None
    return seg
