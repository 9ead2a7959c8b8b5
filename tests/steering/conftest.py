import numpy as np
import pytest

from impactctl.types import JointLimits

V_MAX = np.array([2.175] * 4 + [2.61] * 3)
A_MAX = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])
J_MAX = np.array([7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0])
Q_MIN = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
Q_MAX = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])


@pytest.fixture
def panda() -> JointLimits:
    return JointLimits(Q_MIN, Q_MAX, V_MAX, A_MAX, J_MAX)


def ruckig_durations(p0, v0, p1, v1, vmax, amax, a0=None, a1=None, jmax=None):
    """Ruckig's time-synchronised duration for each row (the oracle)."""
    from ruckig import InputParameter, Ruckig, Trajectory

    p0, v0, p1, v1 = (np.atleast_2d(x) for x in (p0, v0, p1, v1))
    n_rows, n = p0.shape
    otg, inp, traj = Ruckig(n), InputParameter(n), Trajectory(n)
    out = np.empty(n_rows)
    vmax = np.broadcast_to(vmax, p0.shape)
    amax = np.broadcast_to(amax, p0.shape)
    for i in range(n_rows):
        inp.current_position = p0[i]
        inp.current_velocity = v0[i]
        inp.target_position = p1[i]
        inp.target_velocity = v1[i]
        inp.max_velocity = vmax[i]
        inp.max_acceleration = amax[i]
        if jmax is not None:
            inp.max_jerk = jmax
            inp.current_acceleration = a0[i]
            inp.target_acceleration = a1[i]
        otg.calculate(inp, traj)
        out[i] = traj.duration
    return out


def random_1dof(rng: np.random.Generator, n: int):
    """Random 1-DoF problems incl. boundary velocities at the limit, zero velocities, zero displacement."""
    vmax = rng.uniform(0.2, 4.0, n)
    amax = rng.uniform(0.5, 30.0, n)
    v0 = rng.uniform(-1, 1, n) * vmax
    v1 = rng.uniform(-1, 1, n) * vmax
    p0 = rng.uniform(-3, 3, n)
    p1 = p0 + rng.uniform(-3, 3, n) * rng.choice([1.0, 0.1, 0.01], n)
    k = n // 10
    v0[:k] = vmax[:k] * rng.choice([-1.0, 1.0], k)
    v1[k:2 * k] = 0.0
    v0[2 * k:3 * k] = 0.0
    p1[3 * k:4 * k] = p0[3 * k:4 * k]
    v1[4 * k:5 * k] = -v0[4 * k:5 * k]
    v1[5 * k:6 * k] = v0[5 * k:6 * k]
    return p0, v0, p1, v1, vmax, amax
