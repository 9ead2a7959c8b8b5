"""The divergence guard: a run that leaves the stated physical bounds stops, and the report says where,
when and why."""

from __future__ import annotations

import json

import numpy as np
import pytest
from simkit import CosineMove, simple_plan, task_text

from impactctl.judge import judge_run
from impactctl.report import run_report
from impactctl.sim.outcomes import (
    CONTACT_FORCE_HOLD_S,
    MAX_CONTACT_FORCE_N,
    MAX_OBJECT_SPEED_M_S,
    MAX_TRACKING_ERROR_RAD,
    PHYSICS_CHECK_TICKS,
    DivergenceGuard,
)
from impactctl.sim.runner import run_sequence
from impactctl.sim.world import build_world
from impactctl.taskfile import parse_taskfile


def test_a_reference_the_arm_cannot_follow_stops_the_run(panda_cell):
    task = parse_taskfile(task_text("panda", settle=0.5))
    q0 = panda_cell.arms["panda"].home
    # 1 rad at 20 rad/s: 400 rad/s² asked of joint 1, far beyond what the tracker may command
    traj = CosineMove(q0, [1.0, 0, 0, 0, 0, 0, 0], [20.0, 0, 0, 0, 0, 0, 0], 2.0)
    plan = simple_plan(panda_cell, {"panda": traj})
    res = run_sequence(task, panda_cell, plan)
    assert res.stopped is not None and res.stopped.step_index == 0
    assert 0.0 < res.stopped.time_s < 0.5 and res.simulated_time_s == pytest.approx(res.stopped.time_s)
    assert res.stopped.reason.startswith("tracking error |e_q| of panda joint 1 = ")
    assert f"> {MAX_TRACKING_ERROR_RAD} rad" in res.stopped.reason
    report = run_report(task, plan, judge_run(task, plan, res), 0, planning_time_s=0.0, wall_time_s=0.0)
    step = json.loads(report.to_json())["steps"][0]
    assert not report.success and step["status"] == "failed"
    assert step["message"].startswith(f"the simulation diverged at t = {res.stopped.time_s:.3f} s and was stopped: "
                                      "tracking error")


def test_a_tracked_run_is_not_stopped(panda_cell):
    task = parse_taskfile(task_text("panda", settle=0.1))
    q0 = panda_cell.arms["panda"].home
    traj = CosineMove(q0, [0.3, 0.2, 0, 0.2, 0, 0, 0], [3.0, 3.0, 0, 3.0, 0, 0, 0], 1.0)
    res = run_sequence(task, panda_cell, simple_plan(panda_cell, {"panda": traj}))
    assert res.stopped is None and res.ticks == pytest.approx(1100, abs=1)


def test_largest_contact_force_names_the_bodies(panda_cell):
    objects = "  parcel: {size: [0.2, 0.15, 0.1], mass: 0.5, pose: {position: [0.6, 0.0, 0.05]}}\n"
    fixtures = "  table: {kind: box, size: [0.5, 0.5, 0.02], pose: {position: [0.6, 0.0, -0.01]}}\n"
    task = parse_taskfile(task_text("panda", objects=objects, fixtures=fixtures))
    with build_world(task, panda_cell) as world:
        world.put_in_play("parcel")  # a parcel nothing has touched yet is idle: its contacts are not read
        for _ in range(300):
            world.step()
        force, a, b = world.largest_contact_force()
    assert {a, b} == {"parcel", "table"}
    assert force == pytest.approx(0.5 * 9.81, rel=0.05)  # the parcel's weight, at rest
    assert np.isfinite(force)


class _World:
    """A stand-in world for the guard: one object's velocity and the hardest-pressing pair of bodies."""

    def __init__(self):
        self.objects = {"parcel": 0}
        self.v = np.zeros(3)
        self.force = 0.0

    def object_velocity(self, name):
        return self.v, np.zeros(3)

    def fastest_object(self):
        return float(np.linalg.norm(self.v)), "parcel"

    def total_contact_force(self):
        return self.force

    def largest_contact_force(self):
        return self.force, "parcel", "bin"


def _guard(world):
    return DivergenceGuard(world, [f"panda joint {j + 1}" for j in range(7)], lambda t: 3 if t > 1.0 else 2)


def test_an_impact_spike_is_not_a_divergence_but_a_sustained_force_is():
    world, dt = _World(), 1e-3
    guard = _guard(world)
    world.force = 5.0 * MAX_CONTACT_FORCE_N  # one tick: an impact
    assert guard.check(0.5, np.zeros(7)) is None
    world.force = 10.0
    assert guard.check(0.5 + dt, np.zeros(7)) is None
    world.force = 1.2 * MAX_CONTACT_FORCE_N  # pressed on end: a body driven into another
    n = round(CONTACT_FORCE_HOLD_S / dt)
    stops = [guard.check(1.1 + k * dt, np.zeros(7)) for k in range(n + 1)]
    assert all(s is None for s in stops[:n]) and stops[n] is not None
    assert stops[n].step_index == 3 and stops[n].time_s == pytest.approx(1.1 + n * dt)
    assert stops[n].reason == f"contact force between parcel and bin = 2400 N > 2000 N for {n} ms"


def test_at_the_runners_cadence_a_press_held_over_two_checks_stops_the_run_and_a_spike_does_not():
    world, dt = _World(), 1e-3
    guard = _guard(world)
    every = PHYSICS_CHECK_TICKS * dt
    assert every == pytest.approx(CONTACT_FORCE_HOLD_S)  # two checks on end span the hold
    world.force = 5.0 * MAX_CONTACT_FORCE_N
    world.v = np.array([0.0, 0.0, -2.0 * MAX_OBJECT_SPEED_M_S])
    assert guard.check(0.5, np.zeros(7), bodies=False) is None  # between checks: only the arms' errors
    e_q = np.zeros(7)
    e_q[2] = 1.1 * MAX_TRACKING_ERROR_RAD
    assert "tracking error" in guard.check(0.5, e_q, bodies=False).reason
    world.v = np.zeros(3)
    assert guard.check(0.5, np.zeros(7)) is None  # an impact seen at one check
    world.force = 10.0
    assert guard.check(0.5 + every, np.zeros(7)) is None
    world.force = 1.2 * MAX_CONTACT_FORCE_N
    assert guard.check(1.1, np.zeros(7)) is None
    stop = guard.check(1.1 + every, np.zeros(7))
    assert stop is not None and stop.time_s == pytest.approx(1.1 + every)
    assert stop.reason == "contact force between parcel and bin = 2400 N > 2000 N for 5 ms"


def test_object_speed_and_tracking_error_bounds():
    world = _World()
    guard = _guard(world)
    world.v = np.array([0.0, 0.0, -1.01 * MAX_OBJECT_SPEED_M_S])
    assert guard.check(0.2, np.zeros(7)).reason == "parcel moves at 20.2 m/s > 20.0 m/s"
    world.v = np.zeros(3)
    e_q = np.zeros(7)
    e_q[4] = -1.05 * MAX_TRACKING_ERROR_RAD
    assert guard.check(0.2, e_q).reason == "tracking error |e_q| of panda joint 5 = 0.210 rad > 0.2 rad"
    e_q[4] = 0.99 * MAX_TRACKING_ERROR_RAD
    assert guard.check(0.2, e_q) is None
