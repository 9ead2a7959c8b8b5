"""Segment / Trajectory: evaluation, chaining, sub-trajectories, extrema, serialisation."""

import numpy as np
import pytest

from impactctl.errors import SteeringError
from impactctl.steering import Segment, Trajectory, dimit, ruckig_
from impactctl.types import JointState


def _chain(panda, rng, k=4):
    states = [JointState(np.array([0.1, 0.2, -0.1, -1.5, 0.0, 1.5, 0.3]))]
    for _ in range(k):
        q = states[-1].q + rng.uniform(-0.3, 0.3, 7)
        states.append(JointState(q, rng.uniform(-0.5, 0.5, 7)))
    segs = [dimit.steer(a, b, panda) for a, b in zip(states[:-1], states[1:], strict=True)]
    assert all(s is not None for s in segs)
    return Trajectory(tuple(segs)), states


def test_chain_continuity_and_states(panda):
    traj, states = _chain(panda, np.random.default_rng(30))
    assert traj.duration == pytest.approx(sum(s.duration for s in traj.segments))
    t, Q, QD, QDD = traj.sample(1e-3)
    assert Q.shape == (t.size, 7) and t[-1] == traj.duration
    np.testing.assert_allclose(traj.end_state.q, states[-1].q, atol=1e-9)
    for off, st in zip(np.cumsum([s.duration for s in traj.segments]), states[1:], strict=True):
        np.testing.assert_allclose(traj.state_at(off).q, st.q, atol=1e-9)
        np.testing.assert_allclose(traj.state_at(off).qd, st.qd, atol=1e-9)
    # velocity continuous on the 1 kHz grid: |dqd| <= amax dt
    assert np.all(np.abs(np.diff(QD, axis=0)) <= panda.a_max * 1e-3 * (1 + 1e-9))


def test_append_concat_and_discontinuity_error(panda):
    traj, _ = _chain(panda, np.random.default_rng(31))
    a = Trajectory(traj.segments[:2])
    b = a.append(traj.segments[2]).append(Trajectory(traj.segments[3:]))
    assert b.duration == pytest.approx(traj.duration)
    assert Trajectory.concat(traj.segments[0], Trajectory(traj.segments[1:])).duration == pytest.approx(
        traj.duration)
    with pytest.raises(SteeringError, match="does not start"):
        Trajectory((traj.segments[0], traj.segments[2]))


def test_sub_trajectory(panda):
    traj, _ = _chain(panda, np.random.default_rng(32))
    t0, t1 = 0.3 * traj.duration, 0.8 * traj.duration
    sub = traj.sub(t0, t1)
    assert sub.duration == pytest.approx(t1 - t0)
    for t in np.linspace(0, sub.duration, 37):
        for x, y in zip(sub.at_time(t), traj.at_time(t + t0), strict=True):
            np.testing.assert_allclose(x, y, atol=1e-10)
    assert traj.sub(t0, t0).duration == 0.0


def test_position_extrema_analytic(panda):
    rng = np.random.default_rng(33)
    traj, _ = _chain(panda, rng)
    lo, hi = traj.position_extrema()
    _, Q, _, _ = traj.sample(1e-5)
    assert np.all(lo <= Q.min(0) + 1e-12) and np.all(hi >= Q.max(0) - 1e-12)
    np.testing.assert_allclose(lo, Q.min(0), atol=1e-8)
    np.testing.assert_allclose(hi, Q.max(0), atol=1e-8)
    s = JointState(np.zeros(7), np.full(7, 0.4), np.full(7, 3.0))
    seg = ruckig_.steer(s, JointState(np.full(7, 0.05)), panda, check_position_limits=False)
    lo, hi = seg.position_extrema()
    _, Q, _, _ = seg.sample(1e-5)
    np.testing.assert_allclose(hi, Q.max(0), atol=1e-9)


def test_serialisation_roundtrip(panda, tmp_path):
    traj, _ = _chain(panda, np.random.default_rng(34))
    import json
    back = Trajectory.from_dict(json.loads(json.dumps(traj.to_dict())))
    traj.save_npz(tmp_path / "t.npz")
    back2 = Trajectory.load_npz(tmp_path / "t.npz")
    t = np.linspace(0, traj.duration, 101)
    for other in (back, back2):
        for x, y in zip(other.at_time(t), traj.at_time(t), strict=True):
            np.testing.assert_array_equal(x, y)
    with pytest.raises(SteeringError):
        Trajectory.from_dict({"segments": [{"breaks": [0, 1], "coeffs": [[[0, 1, 0]]], "order": 2}]})


def test_time_outside_raises(panda):
    traj, _ = _chain(panda, np.random.default_rng(35), k=1)
    with pytest.raises(SteeringError, match="outside"):
        traj.at_time(traj.duration + 1.0)
    with pytest.raises(SteeringError):
        Segment(np.array([0.0, np.nan]), np.zeros((1, 7, 4)))
