"""The few-pair go-to kernel (steering.goto_scalar) against the chunked kernel (steering.batch): the same
results bit for bit, so the planner's choices do not depend on which kernel a tree size selects."""

import numpy as np
import pytest

from impactctl.steering import dimit
from impactctl.steering.batch import goto_batch
from impactctl.steering.goto_scalar import SCALAR_MAX_PAIRS, goto_scalar

from .conftest import V_MAX
from .test_dimit_7dof import _blocked_cases, _random
from .test_goto_batch import _edge_rows


def _cases(rng: np.random.Generator, n: int) -> list[tuple[np.ndarray, ...]]:
    q0, v0, q1, v1 = _random(rng, n)
    slow = (q0, 0.1 * v0, q1, 0.1 * v1)  # the planner's slow samples
    near = (q0, v0, q0 + rng.uniform(-1e-2, 1e-2, (n, 7)), v0 + rng.uniform(-0.1, 0.1, (n, 7)) * V_MAX)
    beyond = (q0, v0.copy(), q1, v1)
    beyond[1][::7, 3] = V_MAX[3] * (1 + 1e-6)  # inf rows
    within = (q0, v0.copy(), q1, v1)
    within[1][::5, 2] = V_MAX[2] * (1 + 1e-12)  # clipped rows
    return [_edge_rows(rng, n), _blocked_cases(rng, n), slow, near, beyond, within]


@pytest.mark.parametrize("synchronised", [True, False])
def test_bit_for_bit_the_chunked_kernel(panda, synchronised):
    rng = np.random.default_rng(30)
    vm, am, vlim = panda.v_max, panda.a_max, panda.v_max * (1.0 + dimit.VEL_RTOL)
    compared, blocked = 0, 0
    for q0, v0, q1, v1 in _cases(rng, 240):
        for N in range(1, SCALAR_MAX_PAIRS + 1):
            for j in range(0, q0.shape[0] - N, N):
                rows = slice(j, j + N)
                for args in ((q0[rows], v0[rows], q1[j:j + 1], v1[j:j + 1]),  # nodes -> one sample
                             (q0[j:j + 1], v0[j:j + 1], q1[rows], v1[rows]),  # one sample -> nodes
                             (q0[rows], v0[rows], q1[rows], v1[rows])):
                    want = goto_batch(*args, vm, am, vlim, synchronised)
                    got = goto_scalar(*args, vm, am, vlim, synchronised)
                    assert got.tobytes() == want.tobytes()
                    compared += N
                    if synchronised:
                        lb = goto_batch(*args, vm, am, vlim, False)
                        blocked += int(np.sum(want > lb))
    assert compared > 10_000
    assert blocked > 200 if synchronised else blocked == 0  # the exact synchronisation was exercised


def test_goto_time_takes_the_scalar_kernel_for_a_few_pairs(panda, monkeypatch):
    calls = []
    monkeypatch.setattr(dimit, "goto_scalar", lambda *a: calls.append(a[0].shape[0]) or goto_scalar(*a))
    rng = np.random.default_rng(31)
    q0, v0, q1, v1 = _random(rng, SCALAR_MAX_PAIRS + 1)
    dimit.goto_time(q0[:SCALAR_MAX_PAIRS], v0[:SCALAR_MAX_PAIRS], q1[0], v1[0], panda)
    dimit.goto_time(q0, v0, q1[0], v1[0], panda)
    assert calls == [SCALAR_MAX_PAIRS]
