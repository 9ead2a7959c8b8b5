"""Edge validation at a stated resolution, and validity checkers of stacked (multi-arm) joint spaces."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from impactctl.errors import PlanningError
from impactctl.sampling import bisection_order

Validity = Callable[[np.ndarray], bool]


def check_count(duration: float, v_bound: float, resolution: float) -> int:
    """Number of intervals so that no joint moves more than ``resolution`` [rad] between checks.

    A joint moves at most ``v_bound`` [rad/s] (the largest velocity limit), so intervals of
    ``resolution / v_bound`` [s] bound every joint's motion by ``resolution``.
    """
    if duration <= 0.0:
        return 1
    return max(1, int(math.ceil(duration * v_bound / resolution)))


def speed_bound(segment, v_bound: float) -> float:
    """Largest joint speed along ``segment`` [rad/s]: exact for quadratic pieces (velocity is linear, so
    its extremes are at piece ends), ``v_bound`` (the largest velocity limit) otherwise."""
    c = segment.coeffs
    if segment.order != 2 or not np.all(c[..., 3] == 0.0):
        return v_bound
    h = np.diff(segment.breaks)[:, None]
    v = np.maximum(np.abs(c[..., 1]), np.abs(c[..., 1] + 2.0 * c[..., 2] * h))
    return float(min(v.max(), v_bound))


def edge_is_valid(segment, is_valid: Validity, resolution: float, v_bound: float,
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
    T = float(segment.duration)
    n = check_count(T, speed_bound(segment, v_bound), resolution)
    Q = segment.at_time(np.linspace(0.0, T, n + 1))[0]
    if check_start and not is_valid(Q[0]):
        return False
    if check_end and not is_valid(Q[n]):
        return False
    for i in bisection_order(n):
        if not is_valid(Q[i]):
            return False
    return True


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
        if not all(bool(c(p)) for c, p in zip(checkers, parts)):
            return False
        return True if pair_check is None else bool(pair_check(parts))

    return is_valid
