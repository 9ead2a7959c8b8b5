"""The execution reference (impactctl.sim.reference) and the free-motion ticks (impactctl.sim.free_motion),
on hand-built bang-bang plans, without PyBullet."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from simkit import simple_plan

from impactctl.budget import ACCELERATION_SHARE
from impactctl.errors import TrackingError
from impactctl.plan_types import TimedEvent, ViaPointRecord
from impactctl.sim import reference
from impactctl.sim.free_motion import ATTACH_SETTLE_S, CONTACT_RECOVERY_S, free_motion_mask
from impactctl.sim.reference import execution_reference, smoothing_window
from impactctl.steering import dimit
from impactctl.steering.trajectory import Trajectory
from impactctl.types import JointState

DT = 1e-3


def _bang_bang(cell):
    """home → via (passed at speed) → goal at rest, DIMIT at the plans' share of a_max; the via time [s]."""
    arm = cell.arms["panda"]
    lim = replace(arm.limits, a_max=ACCELERATION_SHARE * arm.limits.a_max)
    q0 = arm.home
    via = JointState(q0 + np.array([0.5, -0.3, 0.4, 0.3, -0.5, 0.4, 0.6]),
                     np.array([0.8, -0.4, 0.5, 0.5, -0.6, 0.7, 1.0]))
    goal = JointState(q0 + np.array([0.9, -0.4, 0.8, 0.5, -0.9, 0.9, 1.2]))
    s1 = dimit.steer(JointState(q0), via, lim)
    s2 = dimit.steer(via, goal, lim)
    assert s1 is not None and s2 is not None
    t_via = s1.duration
    record = ViaPointRecord("panda", t_via, tuple(via.q), tuple(via.qd), "release")
    plan = simple_plan(cell, {"panda": Trajectory((s1, s2))}, via_points=[record])
    return plan, t_via, via


def test_the_reference_is_jerk_limited_within_the_acceleration_limits(panda_cell):
    plan, _, _ = _bang_bang(panda_cell)
    lim = panda_cell.arms["panda"].limits
    ref = execution_reference(plan, ["panda"], lim, DT)
    assert (ref.window_ticks == smoothing_window(lim, DT)).all() and (ref.window_ticks == 5).all()
    q, qd, qdd = ref.table()
    jerk = np.abs(np.diff(qdd[:-1], axis=0)).max(axis=0) / DT
    assert np.all(jerk <= lim.j_max + 1e-6)  # the plan steps by up to 2 x 0.9 a_max within one instant
    assert np.all(np.abs(qdd).max(axis=0) <= lim.a_max)
    assert np.all(np.abs(qd).max(axis=0) <= lim.v_max + 1e-9)  # the plan rides v_max (joint 1)
    # consistent: constant acceleration per tick, integrated exactly
    assert np.allclose(qd[1:], qd[:-1] + qdd[:-1] * DT, atol=1e-12)
    assert np.allclose(q[1:], q[:-1] + qd[:-1] * DT + 0.5 * qdd[:-1] * DT**2, atol=1e-12)


def test_the_reference_passes_the_via_point_and_ends_at_the_plans_end(panda_cell):
    plan, t_via, via = _bang_bang(panda_cell)
    ref = execution_reference(plan, ["panda"], panda_cell.arms["panda"].limits, DT)
    q, qd, _ = ref.table()
    k = ref.tick(t_via)
    q_plan, qd_plan, _ = plan.reference("panda", k * DT)
    assert np.abs(q[k] - q_plan).max() <= 1e-9 and np.abs(qd[k] - qd_plan).max() <= 1e-9
    q_end, _, _ = plan.reference("panda", plan.duration_s)
    assert np.abs(q[-1] - q_end).max() <= 1e-9 and np.abs(qd[-1]).max() <= 1e-9
    # between via-points it stays next to the plan (the centred ramps and their anchoring corrections)
    t = np.arange(q.shape[0] - 1) * DT
    far = max(np.abs(q[i] - plan.reference("panda", float(ti))[0]).max() for i, ti in enumerate(t))
    assert far <= 1e-3
    q_ref, qd_ref, qdd_ref = np.zeros(7), np.ones(7), np.ones(7)
    ref.fill(plan.duration_s + 1.0, q_ref, qd_ref, qdd_ref)  # after the end: the end state, at rest
    assert np.array_equal(q_ref, q[-1]) and np.abs(qd_ref).max() <= 1e-9 and not qdd_ref.any()


@pytest.mark.parametrize("block", [1, 7, 100])
def test_the_reference_computed_in_blocks_is_the_one_computed_at_once(panda_cell, monkeypatch, block):
    """Block boundaries anywhere (inside the filter window, inside a via-point's correction) change no bit."""
    plan, _, _ = _bang_bang(panda_cell)
    lim = panda_cell.arms["panda"].limits
    monkeypatch.setattr(reference, "REFERENCE_BLOCK", 10**6)
    whole = execution_reference(plan, ["panda"], lim, DT).table()
    monkeypatch.setattr(reference, "REFERENCE_BLOCK", block)
    ref = execution_reference(plan, ["panda"], lim, DT)
    rows = [tuple(x.copy() for x in ref.at(k)) for k in range(ref.ticks)]
    for i in range(3):
        assert np.array_equal(np.array([r[i] for r in rows]), whole[i])


@pytest.mark.parametrize("jerk_limited", [True, False])
def test_a_caller_cannot_write_into_the_reference(panda_cell, monkeypatch, jerk_limited):
    """The rows at() hands out are read-only (within a block and after the end): writing raises and the
    reference keeps its values; fill and fill_stacked still write the rows into the caller's vectors."""
    monkeypatch.setattr(reference, "REFERENCE_BLOCK", 100)
    plan, _, _ = _bang_bang(panda_cell)
    lim = panda_cell.arms["panda"].limits
    ref, again = (execution_reference(plan, ["panda"], lim, DT, jerk_limited) for _ in range(2))
    for k in (0, 150, ref.ticks - 1, ref.ticks + 50):  # first block, a later one, the last row, the held end
        rows = ref.at(k)
        before = tuple(x.copy() for x in rows)
        for x in rows[:2] if k >= ref.ticks else rows:  # (after the end q̈ is a fresh zero vector)
            with pytest.raises(ValueError, match="read-only"):
                x[0] = 1.0
            with pytest.raises(ValueError, match="read-only"):
                x += 1.0
        assert all(np.array_equal(x, y) for x, y in zip(ref.at(k), before, strict=True))
        q, qd, qdd = (np.full(7, np.nan) for _ in range(3))
        row = np.full(21, np.nan)
        again.fill(k * DT, q, qd, qdd)
        ref.fill_stacked(k * DT, row)
        assert np.array_equal(row, np.concatenate(before)) and np.array_equal(row, np.concatenate((q, qd, qdd)))


def test_without_the_jerk_limit_the_reference_is_the_plan_on_the_ticks(panda_cell):
    plan, _, _ = _bang_bang(panda_cell)
    ref = execution_reference(plan, ["panda"], panda_cell.arms["panda"].limits, DT, jerk_limited=False)
    assert (ref.window_ticks == 1).all()
    for k in range(0, int(plan.duration_s / DT), 37):
        expected = plan.reference("panda", k * DT)
        assert all(np.array_equal(x, y) for x, y in zip(ref.at(k), expected, strict=True))
    q_end, qd_end, _ = plan.pieces["panda"][-1].trajectory.at_time(plan.pieces["panda"][-1].trajectory.duration)
    q, qd, qdd = ref.at(ref.ticks + 50)  # after the end: the end state, zero acceleration
    assert np.array_equal(q, q_end) and np.array_equal(qd, qd_end) and not qdd.any()


def test_a_non_finite_plan_is_a_tracking_error_naming_the_tick(panda_cell):
    plan, _, _ = _bang_bang(panda_cell)

    class Broken:
        duration = plan.pieces["panda"][0].trajectory.duration

        def at_time(self, t: float) -> tuple[np.ndarray, ...]:
            q, qd, qdd = plan.pieces["panda"][0].trajectory.at_time(t)
            return q, (qd * np.nan if t > 0.1 else qd), qdd

    broken = simple_plan(panda_cell, {"panda": Broken()})
    with pytest.raises(TrackingError) as info:
        execution_reference(broken, ["panda"], panda_cell.arms["panda"].limits, DT)
    assert info.value.tick == 101 and info.value.constraint == "input"


def test_free_motion_excludes_contacts_and_keeps_suction_carries():
    sl = {"left": slice(0, 7), "right": slice(7, 14)}
    events = [TimedEvent(0.5, "impact", ("right",), "box", 0),
              TimedEvent(1.0, "contact", ("left", "right"), "parcel", 1),
              TimedEvent(1.5, "release", ("left", "right"), "parcel", 2),
              TimedEvent(2.5, "attach", ("left",), "small", 3),
              TimedEvent(3.0, "release", ("left",), "small", 4)]
    mask = free_motion_mask(events, sl, 4000, 14, DT)
    left, right = mask[:, 0], mask[:, 7]
    assert mask[:, :7].all(axis=1).tolist() == left.tolist() and mask[:, 7:].all(axis=1).tolist() == right.tolist()
    assert left[499] and left[600] and not right[500] and not right[int((0.5 + CONTACT_RECOVERY_S) * 1e3)]
    assert right[int((0.5 + CONTACT_RECOVERY_S) * 1e3) + 2] and right[999]
    end = int((1.5 + CONTACT_RECOVERY_S) * 1e3)
    assert not left[1000:end + 1].any() and not right[1000:end + 1].any() and left[end + 2] and right[end + 2]
    attach_end = int((2.5 + ATTACH_SETTLE_S) * 1e3)
    assert not left[2500:attach_end + 1].any() and left[attach_end + 2:].all()  # the carry and the release


@pytest.mark.parametrize("c3", [0.5, 1e200, float("nan")])
def test_the_plans_finiteness_is_checked_by_its_coefficients_or_tick_by_tick(panda_cell, monkeypatch, c3):
    """Bounded polynomial pieces pass without being sampled; others are sampled: a NaN coefficient of the
    second piece is found at its first tick (500: t = 0.5 s evaluates it at τ = 0), a huge finite one passes."""
    from impactctl.sim import plan_rows
    from impactctl.steering.trajectory import Segment

    q0 = np.asarray(panda_cell.arms[panda_cell.arm_names[0]].home, dtype=float)
    coeffs = np.zeros((2, 7, 4))
    coeffs[:, :, 0] = q0
    coeffs[1, :, 3] = c3
    tr = Trajectory([Segment.of_pieces(np.array([0.0, 0.5, 1.0]), coeffs)])
    plan = simple_plan(panda_cell, {panda_cell.arm_names[0]: tr})
    rows = plan_rows.PlanRows(plan, list(plan.arm_names), 1e-3, "end_state")
    sampled = []
    real = plan_rows.PlanRows.rows
    monkeypatch.setattr(plan_rows.PlanRows, "rows", lambda self, *a, **k: sampled.append(a) or real(self, *a, **k))
    if np.isnan(c3):
        with pytest.raises(TrackingError) as err:
            rows.check_finite()
        assert err.value.tick == 500 and err.value.constraint == "input"
    else:
        rows.check_finite()
    assert bool(sampled) == (not abs(c3) <= plan_rows.COEFF_BOUND)


def test_a_plan_whose_pieces_are_out_of_time_order_is_refused(panda_cell):
    """The rows of a piece are found by bisection over the pieces' end times: pieces listed out of time order
    would silently give ticks to the wrong piece, so the plan is refused when its rows are built."""
    from impactctl.plan_types import Piece
    from impactctl.sim import plan_rows

    arm = panda_cell.arm_names[0]
    q0 = np.asarray(panda_cell.arms[arm].home, dtype=float)
    limits = panda_cell.arms[arm].limits
    first = Trajectory((dimit.steer(JointState(q0), JointState(q0 + 0.1), limits),))
    second = Trajectory((dimit.steer(JointState(q0 + 0.1), JointState(q0), limits),))
    plan = simple_plan(panda_cell, {arm: first})
    t1 = first.duration
    ordered = [Piece(0.0, (arm,), first, 0, "move"), Piece(t1, (arm,), second, 0, "move")]
    plan_rows.PlanRows(replace(plan, pieces={arm: ordered}), [arm], 1e-3, "end_state")  # in order: accepted
    with pytest.raises(TrackingError, match="not in time order"):
        plan_rows.PlanRows(replace(plan, pieces={arm: ordered[::-1]}), [arm], 1e-3, "end_state")
