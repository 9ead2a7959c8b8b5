"""Double Integrator Minimum Time (DIMIT) steering (paper sec. III, eqs. 1-8, corrected).

Acceleration-limited, velocity-limited steering between joint states with non-zero velocities:

* :func:`min_time` — 1-DoF minimum time (bang-coast-bang), numpy-broadcasting.
* :func:`infeasible_interval` — the blocked durations of a DoF (Kunz & Stilman 2014, sec. IV-C).
* :func:`sync_time` / :func:`goto_time` — smallest common duration of all DoFs (one state, or a batch
  of tree nodes for nearest-neighbour search); :func:`goto_constants` — its few-pair kernel's constants.
* :func:`steer` — the synchronised trajectory: each DoF's fixed-time minimum-acceleration profile.

The math is in ``docs/steering.md``; the vectorised kernels are in :mod:`impactctl.steering.profile1d`.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from impactctl.errors import SteeringError
from impactctl.steering.batch import goto_batch
from impactctl.steering.goto_scalar import SCALAR_MAX_PAIRS, Constants, constants, goto_scalar
from impactctl.steering.pieces import segment_from_profiles, segment_lists
from impactctl.steering.profile1d import (
    extrema_lists,
    fixed_time_core,
    fixed_time_lists,
    infeasible_core,
    min_time_core,
    sync_core,
)
from impactctl.steering.trajectory import Segment
from impactctl.types import JointLimits, JointState

#: Boundary velocities may exceed vmax by this relative amount (rounding); they are then clipped.
VEL_RTOL = 1e-9
#: Tolerance [rad] on position limits.
POS_ATOL = 1e-9
#: Up to this many DoF, :func:`steer` computes the profiles DoF by DoF in plain floats.
SCALAR_MAX_DOF = 32


def _joint_name(limits: JointLimits | None, i: int) -> str:
    if limits is not None and limits.names:
        return f"joint {i} ({limits.names[i]})"
    return f"joint {i}"


def _check_finite(name: str, arr: np.ndarray, limits: JointLimits | None = None) -> None:
    bad = np.argwhere(~np.isfinite(np.atleast_1d(arr)))
    if bad.size:
        idx = tuple(int(k) for k in bad[0]) if arr.ndim else ()
        where = _joint_name(limits, idx[-1]) if arr.ndim else "value"
        raise SteeringError(f"{name}{list(idx)} = {arr[idx]} is not finite ({where})",
                            hint="every state and limit must be a finite number")


def _check_velocity(name: str, v: np.ndarray, vmax: np.ndarray, limits: JointLimits | None = None) -> np.ndarray:
    over = np.abs(v) > vmax * (1.0 + VEL_RTOL)
    if over.any():
        idx = tuple(int(k) for k in np.argwhere(np.atleast_1d(over))[0]) if v.ndim else ()
        where = _joint_name(limits, idx[-1]) if v.ndim else "value"
        vm = np.broadcast_to(vmax, v.shape)[idx]
        raise SteeringError(f"{name}{list(idx)} = {v[idx]} exceeds the velocity limit {vm} ({where})",
                            hint="boundary velocities must satisfy |v| <= v_max")
    return np.clip(v, -vmax, vmax)


def _arrays(p0: npt.ArrayLike, v0: npt.ArrayLike, p1: npt.ArrayLike, v1: npt.ArrayLike, vmax: npt.ArrayLike,
            amax: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    given = [np.asarray(x, dtype=float) for x in (p0, v0, p1, v1, vmax, amax)]
    try:
        arrs = np.broadcast_arrays(*given)
    except ValueError as exc:
        shapes = ", ".join(str(a.shape) for a in given)
        raise SteeringError(f"inputs do not broadcast: shapes {shapes}") from exc
    for name, a in zip(("p0", "v0", "p1", "v1", "vmax", "amax"), arrs, strict=True):
        _check_finite(name, a)
    p0a, v0a, p1a, v1a, vmaxa, amaxa = arrs
    for name, a in (("vmax", vmaxa), ("amax", amaxa)):
        bad = np.argwhere(np.atleast_1d(a) <= 0)
        if bad.size:
            idx = tuple(int(k) for k in bad[0]) if a.ndim else ()
            raise SteeringError(f"{name}{list(idx)} = {a[idx]} must be > 0")
    v0a = _check_velocity("v0", v0a, vmaxa)
    v1a = _check_velocity("v1", v1a, vmaxa)
    return p0a, v0a, p1a, v1a, vmaxa, amaxa


def _scalar_or_array(x: np.ndarray) -> float | np.ndarray:
    return float(x) if x.ndim == 0 else x


def min_time(p0: npt.ArrayLike, v0: npt.ArrayLike, p1: npt.ArrayLike, v1: npt.ArrayLike, vmax: npt.ArrayLike,
             amax: npt.ArrayLike) -> float | np.ndarray:
    """Minimum time [s] from (p0 [rad], v0 [rad/s]) to (p1, v1) with |v| <= vmax, |a| <= amax.

    Broadcasts over numpy arrays (eqs. 1-7, corrected). Raises :class:`SteeringError` on non-finite
    input, non-positive limits or ``|v| > vmax``. Returns a float for scalar input.
    """
    p0a, v0a, p1a, v1a, vmaxa, amaxa = _arrays(p0, v0, p1, v1, vmax, amax)
    return _scalar_or_array(min_time_core(p1a - p0a, v0a, v1a, vmaxa, amaxa))


def infeasible_interval(p0: npt.ArrayLike, v0: npt.ArrayLike, p1: npt.ArrayLike, v1: npt.ArrayLike,
                        vmax: npt.ArrayLike, amax: npt.ArrayLike
                        ) -> tuple[float | np.ndarray, float | np.ndarray]:
    """Open interval (lo, hi) [s] of durations > the minimum time with no bounded profile (nan if none)."""
    p0a, v0a, p1a, v1a, vmaxa, amaxa = _arrays(p0, v0, p1, v1, vmax, amax)
    lo, hi = infeasible_core(p1a - p0a, v0a, v1a, vmaxa, amaxa)
    return _scalar_or_array(lo), _scalar_or_array(hi)


def _states(start: JointState, goal: JointState, limits: JointLimits
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    if not isinstance(start, JointState) or not isinstance(goal, JointState):
        raise SteeringError("start and goal must be JointState values")
    if not isinstance(limits, JointLimits):
        raise SteeringError("limits must be a JointLimits value")
    n = limits.dof
    for name, s in (("start", start), ("goal", goal)):
        if s.dof != n:
            raise SteeringError(f"{name} has {s.dof} joints, the limits have {n}")
    v0 = _check_velocity("start.qd", start.qd, limits.v_max, limits)
    v1 = _check_velocity("goal.qd", goal.qd, limits.v_max, limits)
    return start.q, v0, goal.q, v1


def sync_time(start: JointState, goal: JointState, limits: JointLimits) -> float:
    """Smallest common duration [s] >= max_i T_i outside every DoF's infeasible interval."""
    p0, v0, p1, v1 = _states(start, goal, limits)
    d = p1 - p0
    t_min = min_time_core(d, v0, v1, limits.v_max, limits.a_max)
    lo, hi = infeasible_core(d, v0, v1, limits.v_max, limits.a_max)
    return float(sync_core(t_min, lo, hi))


def goto_time(q0: npt.ArrayLike, v0: npt.ArrayLike, q1: npt.ArrayLike, v1: npt.ArrayLike, limits: JointLimits,
              synchronised: bool = True) -> np.ndarray:
    """Go-to time [s] from each row of (q0, v0) to each row of (q1, v1), in one vectorised call.

    Args:
        q0, v0: Start positions [rad] and velocities [rad/s], shape (N, n) or (n,).
        q1, v1: Goal positions and velocities, shape (N, n) or (n,).
        limits: Joint limits (v_max, a_max are used).
        synchronised: True: the exact synchronised minimum duration (infeasible intervals skipped);
            False: the cheap lower bound max_i T_i.

    Returns:
        (N,) array (a 0-d array when every input is (n,)); inf where no profile exists (|v| > v_max).
    """
    n = limits.dof
    arrs = [np.asarray(x, dtype=float) for x in (q0, v0, q1, v1)]
    for name, a in zip(("q0", "v0", "q1", "v1"), arrs, strict=True):
        if a.ndim not in (1, 2) or a.shape[-1] != n:
            raise SteeringError(f"{name} has shape {a.shape}, expected (N, {n}) or ({n},)")
    # A sum is finite when every term is (cheap, no temporary); locate the culprit only if not
    # (a sum of huge finite values may overflow: then the element-wise check finds nothing).
    with np.errstate(over="ignore", invalid="ignore"):
        totals = [float(a.sum()) for a in arrs]
    for name, a, total in zip(("q0", "v0", "q1", "v1"), arrs, totals, strict=True):
        if not math.isfinite(total):
            _check_finite(name, a, limits)
    try:
        shape = np.broadcast_shapes(*(a.shape for a in arrs))[:-1]
    except ValueError as exc:
        raise SteeringError("q0, v0, q1, v1 do not broadcast: shapes "
                            + ", ".join(str(a.shape) for a in arrs)) from exc
    # Chunked (n, m) kernel; one-state sides stay (1, n) rows and are broadcast (see steering.batch).
    q0r, v0r, q1r, v1r = (a.reshape(-1, n) for a in arrs)
    kernel = goto_scalar if max(a.shape[0] for a in (q0r, v0r, q1r, v1r)) <= SCALAR_MAX_PAIRS else goto_batch
    t = kernel(q0r, v0r, q1r, v1r, limits.v_max, limits.a_max, limits.v_max * (1.0 + VEL_RTOL), synchronised)
    return t.reshape(shape)


def goto_constants(limits: JointLimits) -> Constants:
    """What :func:`goto_time` hands its few-pair kernel of ``limits``: the constants of
    :func:`~impactctl.steering.goto_scalar.goto_lists` (whose rows skip :func:`goto_time`'s per-call checks)."""
    return constants(limits.v_max, limits.a_max, limits.v_max * (1.0 + VEL_RTOL))


def steer(start: JointState, goal: JointState, limits: JointLimits, *, duration: float | None = None,
          check_position_limits: bool = True) -> Segment | None:
    """Time-synchronised acceleration-limited segment from ``start`` to ``goal``.

    Args:
        start, goal: Boundary states (q [rad], qd [rad/s]); accelerations are ignored.
        limits: Joint limits; v_max, a_max bound the profile, q_min/q_max are checked if asked.
        duration: Requested duration [s]; default: :func:`sync_time`.
        check_position_limits: Reject (return None) a segment whose analytic position extrema leave
            [q_min, q_max] (by more than ``POS_ATOL``).

    Returns:
        The :class:`Segment`, or None when no bounded profile of the requested duration exists or the
        profile leaves the position limits.
    """
    p0, v0, p1, v1 = _states(start, goal, limits)
    return steer_arrays(p0, v0, p1, v1, limits, duration=duration, check_position_limits=check_position_limits)


def steer_arrays(p0: np.ndarray, v0: np.ndarray, p1: np.ndarray, v1: np.ndarray, limits: JointLimits, *,
                 duration: float | None = None, check_position_limits: bool = True) -> Segment | None:
    """:func:`steer` between states given as arrays (the planner's tree nodes and samples, no
    :class:`JointState` built for them).

    Args:
        p0, v0, p1, v1: Positions [rad] and velocities [rad/s], (n,) float arrays, finite, with
            ``|v| <= v_max (1 + VEL_RTOL)`` (what :func:`steer` checks of its states); velocities are
            clipped to ``[-v_max, v_max]``.
        limits, duration, check_position_limits: As for :func:`steer`.
    """
    vmax, amax = limits.v_max, limits.a_max
    if duration is None:
        v0c, v1c = np.clip(v0, -vmax, vmax), np.clip(v1, -vmax, vmax)
        d = p1 - p0
        t_min = min_time_core(d, v0c, v1c, vmax, amax)
        lo, hi = infeasible_core(d, v0c, v1c, vmax, amax)
        T = float(sync_core(t_min, lo, hi))
    else:
        T = float(duration)
        if not math.isfinite(T) or T < 0:
            raise SteeringError(f"duration = {duration} must be a finite number >= 0 [s]")
    if T == 0.0:
        v0c, v1c = np.clip(v0, -vmax, vmax), np.clip(v1, -vmax, vmax)
        if np.any(p1 != p0) or np.any(v0c != v1c):
            return None
        return Segment.constant(p0, v0c)
    if p0.size <= SCALAR_MAX_DOF:  # a few DoF: plain floats beat numpy's per-call overhead (the same maths)
        return _steer_small(p0, v0, p1, v1, limits, T, check_position_limits)
    v0, v1 = np.clip(v0, -vmax, vmax), np.clip(v1, -vmax, vmax)
    prof = fixed_time_core(p1 - p0, v0, v1, vmax, amax, T)
    if not prof.feasible.all():
        return None
    seg = segment_from_profiles(p0, v0, p1, v1, prof, T)
    if check_position_limits:
        qlo, qhi = seg.position_extrema()
        if np.any(qlo < limits.q_min - POS_ATOL) or np.any(qhi > limits.q_max + POS_ATOL):
            return None
    return seg


def _steer_small(p0: np.ndarray, v0: np.ndarray, p1: np.ndarray, v1: np.ndarray, limits: JointLimits, T: float,
                 check_position_limits: bool) -> Segment | None:
    """:func:`steer_arrays` on float lists, DoF by DoF: the profiles (:func:`fixed_time_lists`), their
    analytic extrema against the position limits (:func:`extrema_lists`), before the segment is built."""
    VM, AM = limits.v_max.tolist(), limits.a_max.tolist()
    P0, P1 = p0.tolist(), p1.tolist()
    V0 = [min(max(u, -m), m) for u, m in zip(v0.tolist(), VM, strict=True)]  # np.clip, value for value
    V1 = [min(max(u, -m), m) for u, m in zip(v1.tolist(), VM, strict=True)]
    t1, t2, a1, a3, feas = fixed_time_lists([b - a for a, b in zip(P0, P1, strict=True)], V0, V1, VM, AM, T)
    if not all(feas):
        return None
    if check_position_limits:  # analytic extrema of the profile itself, before building the segment
        lo, hi = extrema_lists(P0, V0, P1, V1, t1, t2, a1, a3, [T] * len(P0))
        if any(x < q - POS_ATOL for x, q in zip(lo, limits.q_min.tolist(), strict=True)) or \
                any(x > q + POS_ATOL for x, q in zip(hi, limits.q_max.tolist(), strict=True)):
            return None
    return segment_lists(P0, V0, P1, V1, t1, t2, a1, a3, T)
