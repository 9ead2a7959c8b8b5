"""Chunked batch kernel of dimit.goto_time (steering.batch) against the plain numpy reference kernels."""

import threading

import numpy as np
import pytest

from impactctl.errors import SteeringError
from impactctl.steering import batch, dimit
from impactctl.steering.profile1d import min_time_core, sync_batch

from .conftest import A_MAX, Q_MAX, Q_MIN, V_MAX
from .test_dimit_7dof import _blocked_cases, _random


def _reference(q0, v0, q1, v1, synchronised):
    """The pre-chunking evaluation: (n, N) layout, profile1d.sync_batch / min_time_core."""
    q0, v0, q1, v1 = (np.ascontiguousarray(a.reshape(-1, 7).T) for a in np.broadcast_arrays(q0, v0, q1, v1))
    d = q1 - q0
    vm, am = V_MAX[:, None], A_MAX[:, None]
    if synchronised:
        return sync_batch(d, v0, v1, vm, am)
    return min_time_core(d, v0, v1, vm, am, precise=False).max(axis=0)


def _edge_rows(rng, n):
    """Rows with zero/limit velocities, zero displacement, equal and opposite velocities."""
    q0, v0, q1, v1 = _random(rng, n)
    k = n // 6
    v0[:k] = V_MAX * rng.choice([-1.0, 1.0], (k, 7))
    v1[k:2 * k] = 0.0
    q1[2 * k:3 * k] = q0[2 * k:3 * k]
    v1[3 * k:4 * k] = -v0[3 * k:4 * k]
    q1[4 * k:5 * k] = q0[4 * k:5 * k] + rng.uniform(-1e-4, 1e-4, (k, 7))
    return q0, v0, q1, v1


@pytest.mark.parametrize("synchronised", [True, False])
def test_matches_reference_kernels(panda, synchronised):
    rng = np.random.default_rng(20)
    for q0, v0, q1, v1 in (_edge_rows(rng, 6000), _blocked_cases(rng, 3000)):
        T = dimit.goto_time(q0, v0, q1, v1, panda, synchronised=synchronised)
        np.testing.assert_allclose(T, _reference(q0, v0, q1, v1, synchronised), rtol=1e-13, atol=1e-15)
    q0, v0, q1, v1 = _blocked_cases(rng, 3000)
    T = dimit.goto_time(q0, v0, q1, v1, panda)
    assert np.sum(T > dimit.goto_time(q0, v0, q1, v1, panda, synchronised=False) * (1 + 1e-9)) > 300


def test_one_state_sides_and_chunk_edges(panda):
    """One sample to N nodes (both directions), pairs, every chunk boundary case."""
    rng = np.random.default_rng(21)
    cap = batch._workspace(7).cap
    for N in (1, 2, cap - 1, cap, cap + 1, 2 * cap + 3):
        q0, v0, q1, v1 = _blocked_cases(rng, N)
        q1[N // 2:] = rng.uniform(Q_MIN, Q_MAX, (N - N // 2, 7))
        for args in ((q0, v0, q1[0], v1[0]), (q0[0], v0[0], q1, v1), (q0, v0, q1, v1),
                     (q0, v0[:1], q1[:1], v1)):
            for sync in (True, False):
                T = dimit.goto_time(*args, panda, synchronised=sync)
                assert T.shape == (N,)
                np.testing.assert_allclose(T, _reference(*args, sync), rtol=1e-13, atol=1e-15)
    T = dimit.goto_time(q0[0], v0[0], q1[0], v1[0], panda)
    assert T.shape == () and np.isclose(T, _reference(q0[0], v0[0], q1[0], v1[0], True)[0], rtol=1e-13)
    assert dimit.goto_time(np.zeros((0, 7)), np.zeros((0, 7)), q1[0], v1[0], panda).shape == (0,)


def test_velocity_limit_handling(panda):
    rng = np.random.default_rng(22)
    cap = batch._workspace(7).cap
    N = cap + 5
    q0, v0, q1, v1 = _random(rng, N)
    v0[3, 2] = V_MAX[2] * (1 + 1e-6)  # beyond the tolerance: inf
    v0[cap + 2, 6] = -V_MAX[6] * (1 + 1e-6)
    v0[7, 1] = V_MAX[1] * (1 + 1e-12)  # within VEL_RTOL: clipped, finite
    for sync in (True, False):
        T = dimit.goto_time(q0, v0, q1[0], v1[0], panda, synchronised=sync)
        assert np.isinf(T[[3, cap + 2]]).all() and np.isfinite(np.delete(T, [3, cap + 2])).all()
        v0c = np.clip(v0, -V_MAX, V_MAX)
        ok = np.delete(np.arange(N), [3, cap + 2])
        np.testing.assert_allclose(T[ok], _reference(q0, v0c, q1[0], v1[0], sync)[ok], rtol=1e-13)
        # The one-state side beyond the limit: every row infinite (either direction).
        assert np.isinf(dimit.goto_time(q0, v0c, q1[0], v0[3], panda, synchronised=sync)).all()
        assert np.isinf(dimit.goto_time(q1[0], v0[3], q0, v0c, panda, synchronised=sync)).all()


def test_non_finite_and_huge_inputs(panda):
    rng = np.random.default_rng(23)
    q0, v0, q1, v1 = _random(rng, 50)
    for bad in (np.nan, np.inf, -np.inf):
        v = v0.copy()
        v[17, 3] = bad
        with pytest.raises(SteeringError, match=r"v0\[17, 3\].*not finite"):
            dimit.goto_time(q0, v, q1[0], v1[0], panda)
    q = np.full((4, 7), 1e308)  # the sum overflows, every value is finite: no error
    T = dimit.goto_time(q, np.zeros((4, 7)), q[0], np.zeros(7), panda, synchronised=False)
    np.testing.assert_array_equal(T, 0.0)


def test_threads_do_not_share_buffers(panda):
    rng = np.random.default_rng(24)
    problems = [_blocked_cases(rng, 4000) for _ in range(2)]
    want = [dimit.goto_time(*p, panda) for p in problems]
    got = [None, None]

    def work(i):
        for _ in range(5):
            got[i] = dimit.goto_time(*problems[i], panda)

    threads = [threading.Thread(target=work, args=(i,)) for i in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for g, w in zip(got, want, strict=True):
        np.testing.assert_array_equal(g, w)
