"""The tracking-error log keeps, per tick and arm, exactly the largest |e_q| and |e_q̇| over the arm's joints."""

from __future__ import annotations

import numpy as np
import pytest

from impactctl.sim.error_log import ERROR_BLOCK, ErrorLog


@pytest.mark.parametrize(("slices", "n"), [([slice(0, 7), slice(7, 14)], 14), ([slice(0, 7)], 7),
                                           ([slice(0, 3), slice(3, 10)], 10)])
def test_the_per_arm_maxima_are_numpys_row_maxima_bit_for_bit(slices: list[slice], n: int) -> None:
    """Over several blocks, a partial last one, magnitudes from 1e-6 to 1e3 and a NaN (kept as NaN)."""
    rng = np.random.default_rng(3)
    ticks = 5 * ERROR_BLOCK + 37
    rows = rng.normal(size=(ticks, 2 * n)) * rng.choice([1e-6, 1.0, 1e3], size=(ticks, 1))
    rows[77, 2] = np.nan
    log = ErrorLog(ticks + 10, n, slices)
    for k in range(ticks):
        log._row(k)[:] = rows[k]
    q, qd = log.finish()
    want_q = np.stack([np.abs(rows[:, s]).max(axis=1) for s in slices], axis=1)
    want_qd = np.stack([np.abs(rows[:, n + s.start:n + s.stop]).max(axis=1) for s in slices], axis=1)
    assert q.shape == qd.shape == (ticks, len(slices))
    assert np.array_equal(q, want_q, equal_nan=True) and np.array_equal(qd, want_qd, equal_nan=True)
    assert np.isnan(q[77, 0]) and not np.isnan(q[76]).any()
