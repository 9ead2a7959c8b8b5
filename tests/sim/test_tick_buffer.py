"""The runner's stacked tick buffer [q; q̇; q_ref; q̇_ref; q̈_ref]: the reference written into it, the error log
and the tracking QP reading it give bit for bit what the separate vectors give (no PyBullet)."""

from __future__ import annotations

import numpy as np
from test_reference import _bang_bang

from impactctl.sim import reference
from impactctl.sim.error_log import ERROR_BLOCK, ErrorLog
from impactctl.sim.reference import execution_reference
from impactctl.sim.tracker import TrackedArm, build_tracker

DT = 1e-3


def test_the_stacked_reference_row_is_fill_bit_for_bit(panda_cell, monkeypatch):
    monkeypatch.setattr(reference, "REFERENCE_BLOCK", 100)
    plan, _, _ = _bang_bang(panda_cell)
    lim = panda_cell.arms["panda"].limits
    one, stacked = (execution_reference(plan, ["panda"], lim, DT) for _ in range(2))
    q, qd, qdd = (np.full(7, np.nan) for _ in range(3))
    row = np.full(21, np.nan)
    ticks = one.ticks + 50  # past the end too: the held end state
    assert ticks > 5 * reference.REFERENCE_BLOCK  # block boundaries crossed
    for k in range(ticks):
        one.fill(k * DT, q, qd, qdd)
        stacked.fill_stacked(k * DT, row)
        assert np.array_equal(row, np.concatenate((q, qd, qdd))), k


def test_the_error_log_from_the_stacked_buffer_is_the_per_vector_log():
    rng = np.random.default_rng(5)
    n, ticks = 14, 3 * ERROR_BLOCK + 17
    slices = [slice(0, 7), slice(7, 14)]
    by_vector, by_stack = ErrorLog(ticks, n, slices), ErrorLog(ticks, n, slices)
    for k in range(ticks):
        x = rng.normal(0.0, 1.0, 5 * n)
        e_q = by_vector.record(k, x[:n], x[2 * n:3 * n], x[n:2 * n], x[3 * n:4 * n]).copy()
        e = by_stack.record_stacked(k, x)
        assert np.array_equal(e[:n], e_q) and np.array_equal(e[n:], x[n:2 * n] - x[3 * n:4 * n])
    for a, b in zip(by_vector.finish(), by_stack.finish(), strict=True):
        assert a.shape == (ticks, 2) and np.array_equal(a, b)


def test_the_stacked_tracker_tick_is_step_bit_for_bit(panda_cell):
    arm = panda_cell.arms["panda"]
    lim = arm.limits
    make = lambda: build_tracker(TrackedArm("panda", arm.model, lim, arm.tool_frame_id), dt=DT,  # noqa: E731
                                 skip_unconstrained=True)
    plain, stacked = make(), make()
    rng = np.random.default_rng(11)
    solved = 0
    for k in range(200):
        q = rng.uniform(lim.q_min + 0.05, lim.q_max - 0.05)
        qd = rng.uniform(-0.3, 0.3, 7) * lim.v_max
        far = k % 3 == 0  # far references: OSQP with active bounds; else a small error, unconstrained
        q_ref = q + rng.normal(0, 0.3 if far else 1e-3, 7)
        qd_ref = qd + rng.normal(0, 1.0 if far else 1e-2, 7)
        qdd_ref = rng.normal(0, 20.0 if far else 0.5, 7)
        ff = rng.normal(0, 2.0, 7) if k % 2 else None
        a = plain.step(k, q, qd, q_ref, qd_ref, qdd_ref, ff)
        x = np.concatenate((q, qd, q_ref, qd_ref, qdd_ref))
        e = x[:14] - x[14:28] if k % 4 < 2 else None  # with the error log's row, or without
        b = stacked.step_stacked(k, x, ff, e)
        assert np.array_equal(a.qdd, b.qdd) and np.array_equal(a.tau, b.tau), k
        assert a.status == b.status and a.iterations == b.iterations
        solved += a.iterations > 0
    assert 30 < solved < 170  # both kinds of tick exercised
