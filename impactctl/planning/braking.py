"""The braking leg after a release: every joint stops on its own at a fraction of its acceleration limit.

q_i(t) = q_i + q̇_i t − ½ a_i sgn(q̇_i) t² for t ≤ |q̇_i| / a_i, at rest after: an analytic leg from any
moving state to rest, which the sequencer runs right after a one-arm release before it plans back to
safety from rest. It stops at q + q̇|q̇| / (2a); the toss release optimisation keeps that inside the
position limits, so the leg always exists.
"""

from __future__ import annotations

import numpy as np

from impactctl.budget import ACCELERATION_SHARE
from impactctl.steering.trajectory import Segment, Trajectory
from impactctl.types import JointState

__all__ = ["BRAKE_FRACTION", "braking_stop", "braking_trajectory"]

#: The braking leg's default fraction of the joint acceleration limits: the one acceleration budget
#: (impactctl.budget; a task's ``planner.acceleration_fraction`` replaces it where the task is known).
BRAKE_FRACTION = ACCELERATION_SHARE


def braking_trajectory(state: JointState, a_max: np.ndarray) -> Trajectory:
    """Every joint brakes independently at ``a_max`` [rad/s^2] from ``state`` to rest (a piecewise
    quadratic :class:`Trajectory`, breakpoints at the joints' stop times)."""
    q, qd = np.asarray(state.q, float), np.asarray(state.qd, float)
    t_stop = np.abs(qd) / np.asarray(a_max, float)
    moving = t_stop > 1e-12  # a joint at rest to rounding (|q̇| ~ 1e-16) stays at rest: no braking at all
    t_stop = np.where(moving, t_stop, 0.0)
    a = np.where(moving, np.asarray(a_max, float) * np.sign(qd), 0.0)
    qd = np.where(moving, qd, 0.0)
    breaks = np.unique(np.concatenate([[0.0], t_stop[moving]]))
    if breaks.size == 1:
        breaks = np.array([0.0, 1e-3])
    coeffs = np.zeros((breaks.size - 1, q.size, 4))
    for k, (t0, t1) in enumerate(zip(breaks[:-1], breaks[1:], strict=True)):
        tt = np.minimum(t0, t_stop)
        braking = t_stop >= t1 - 1e-12  # still braking over the whole of [t0, t1]
        coeffs[k, :, 0] = q + qd * tt - 0.5 * a * tt**2
        coeffs[k, :, 1] = np.where(braking, qd - a * tt, 0.0)
        coeffs[k, :, 2] = np.where(braking, -0.5 * a, 0.0)
    return Trajectory((Segment(breaks, coeffs),))


def braking_stop(state: JointState, a_max: np.ndarray) -> np.ndarray:
    """Where the braking leg stops: q + q̇|q̇| / (2a) [rad]."""
    return np.asarray(state.q) + np.asarray(state.qd) * np.abs(state.qd) / (2.0 * np.asarray(a_max))
