"""The tracker's joint model of the arms: its dynamics are the per-arm dynamics stacked, bit for bit."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from impactctl.errors import TrackingError
from impactctl.sim.stacked_model import stack_models
from impactctl.sim.tracker import build_tracker, tracked_arms

DT = 1e-3


def _per_arm(models: list[pin.Model], q: np.ndarray, v: np.ndarray,
             a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(RNEA, CRBA upper triangles block-diagonal, nonlinear effects) arm by arm, stacked."""
    tau, h, M, i = [], [], np.zeros((q.size, q.size)), 0
    for m in models:
        d, s = m.createData(), slice(i, i + m.nv)
        tau.append(pin.rnea(m, d, q[s], v[s], a[s]))
        M[s, s] = pin.crba(m, d, q[s])
        h.append(pin.nonLinearEffects(m, d, q[s], v[s]))
        i += m.nv
    return np.concatenate(tau), M, np.concatenate(h)


def test_joint_model_dynamics_are_the_arms_bit_for_bit(dual_cell):
    arms = tracked_arms(dual_cell)
    models = [a.model for a in arms]
    stacked = stack_models([a.name for a in arms], models)
    assert stacked.joint_offsets == (0, 7)
    joint = stacked.model
    data = joint.createData()
    rng = np.random.default_rng(3)
    for _ in range(300):
        q, v, a = rng.uniform(-2.5, 2.5, 14), rng.uniform(-3, 3, 14), rng.uniform(-20, 20, 14)
        tau, M, h = _per_arm(models, q, v, a)
        assert np.array_equal(pin.rnea(joint, data, q, v, a), tau)
        assert np.array_equal(pin.crba(joint, data, q), M)  # upper triangle, zeros between the arms
        assert np.array_equal(pin.nonLinearEffects(joint, data, q, v), h)


def test_stacked_tracker_torques_are_the_single_arm_trackers_bit_for_bit(dual_cell):
    """The calm tick's RNEA with a payload on one arm, both arms in one tracker against one tracker per arm."""
    both = build_tracker(tracked_arms(dual_cell), dt=DT, skip_unconstrained=True)
    single = [build_tracker(tracked_arms(dual_cell, [nm]), dt=DT, skip_unconstrained=True) for nm in ("left", "right")]
    T = np.eye(4)
    T[:3, 3] = [0.01, -0.02, 0.05]
    both.set_payload("right", 0.7, [2e-3, 3e-3, 4e-3], T)
    single[1].set_payload("right", 0.7, [2e-3, 3e-3, 4e-3], T)
    rng = np.random.default_rng(5)
    home, zero7 = dual_cell.home(), np.zeros(7)
    for k in range(200):
        q = home + rng.normal(0, 0.05, 14)
        qd = rng.normal(0, 0.05, 14)
        both.reset(None)
        out = both.step(k, q, qd, q, qd, np.zeros(14))
        parts = []
        for tr, s in zip(single, (slice(0, 7), slice(7, 14)), strict=True):
            tr.reset(None)
            parts.append(tr.step(k, q[s], qd[s], q[s], qd[s], zero7))
        assert out.status == "unconstrained" and all(p.status == "unconstrained" for p in parts)
        assert np.array_equal(out.tau, np.concatenate([p.tau for p in parts]))
    both.clear_payload("right")
    single[1].clear_payload("right")
    q = home.copy()
    both.reset(None)
    single[1].reset(None)
    assert np.array_equal(both.step(0, q, np.zeros(14), q, np.zeros(14), np.zeros(14)).tau[7:],
                          single[1].step(0, q[7:], zero7, q[7:], zero7, zero7).tau)


def test_stack_models_needs_one_name_per_model(dual_cell):
    arms = tracked_arms(dual_cell)
    with pytest.raises(TrackingError, match="one name per model"):
        stack_models(["left"], [a.model for a in arms])
