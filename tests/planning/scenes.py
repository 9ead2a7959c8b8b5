"""Joint-space test scenes with the Franka Panda's limits (pure joint space: no robot model needed)."""

from __future__ import annotations

import numpy as np

from impactctl.types import JointLimits, JointState

Q_MIN = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
Q_MAX = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
V_MAX = np.array([2.175] * 4 + [2.61] * 3)
A_MAX = np.array([15, 7.5, 10, 12.5, 15, 20, 20], dtype=float)
J_MAX = np.array([7500, 3750, 5000, 6250, 7500, 10000, 10000], dtype=float)
PANDA = JointLimits(Q_MIN, Q_MAX, V_MAX, A_MAX, J_MAX)
START_Q = Q_MIN + 0.15 * (Q_MAX - Q_MIN)
GOAL_Q = Q_MAX - 0.15 * (Q_MAX - Q_MIN)
SLACK = 1e-9


def wall(half_gap: float = 0.6, margin: float = 0.0, index=(0, 1, 2)):
    """|q_i| < 0.2 blocked except the gap |q_j - 0.8| < half_gap, |q_k + 0.8| < half_gap.

    ``margin`` [rad] inflates the obstacle in the inf-norm: a configuration valid with margin m has
    every configuration within m (each joint) valid without margin.
    """
    i, j, k = index

    def is_valid(q) -> bool:
        if abs(q[i]) >= 0.2 + margin:
            return True
        return abs(q[j] - 0.8) < half_gap - margin and abs(q[k] + 0.8) < half_gap - margin

    return is_valid


def assert_within_limits(traj, limits: JointLimits, dt: float = 1e-3) -> None:
    """Position, velocity and acceleration limits at 1 kHz (and the end), with 1e-9 slack."""
    _, Q, QD, QDD = traj.sample(dt)
    assert np.all(Q >= limits.q_min - SLACK) and np.all(Q <= limits.q_max + SLACK)
    assert np.all(np.abs(QD) <= limits.v_max + SLACK)
    assert np.all(np.abs(QDD) <= limits.a_max + SLACK)
    lo, hi = traj.position_extrema()
    assert np.all(lo >= limits.q_min - SLACK) and np.all(hi <= limits.q_max + SLACK)


def assert_valid_along(traj, is_valid, dt: float = 1e-3) -> None:
    """Valid at every 1 kHz sample (finer than the planner's 0.05 rad: at most 2.6e-3 rad per sample)."""
    _, Q, _, _ = traj.sample(dt)
    bad = [i for i, q in enumerate(Q) if not is_valid(q)]
    assert not bad, f"{len(bad)} invalid samples, first at t = {bad[0] * dt:.3f} s"


def random_goal(rng: np.random.Generator, scale: float = 0.5) -> JointState:
    return JointState(GOAL_Q, rng.uniform(-scale, scale, 7) * V_MAX)
