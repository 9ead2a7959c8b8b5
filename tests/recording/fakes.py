"""A small planned sequence and task for the recorder tests (no planner, no simulation)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np

from impactctl.plan_types import Piece, SequencePlan, StepRecord, TimedEvent, ViaPointRecord
from impactctl.skills.base import ObjectState, Pose, WorldState
from impactctl.skills.payloads import ImpactData
from impactctl.skills.steps import PoseSpec
from impactctl.taskfile import FixtureSpec, ObjectSpec
from impactctl.types import JointState

HOME = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])


class SineTrajectory:
    """q(t) = q0 + a sin(w t) per joint: smooth, analytic derivatives."""

    def __init__(self, q0, duration: float, amplitude: float = 0.2, omega: float = 2.0):
        self.q0, self.duration, self.a, self.w = np.asarray(q0, dtype=float), duration, amplitude, omega

    def at_time(self, t: float):
        s, c = math.sin(self.w * t), math.cos(self.w * t)
        return self.q0 + self.a * s, self.a * self.w * c * np.ones_like(self.q0), \
            -self.a * self.w ** 2 * s * np.ones_like(self.q0)


def make_task(tmp_path):
    src = tmp_path / "task.yaml"
    src.write_text("cell: dual_panda\n# fake task for recorder tests\n")
    objects = {"parcel": ObjectSpec(size=(0.2, 0.15, 0.1), mass=0.5, pose=PoseSpec(position=(0.55, 0.0, 0.05)))}
    fixtures = {
        "table": FixtureSpec(kind="box", size=(0.8, 1.2, 0.02), pose=PoseSpec(position=(0.55, 0.0, -0.01))),
        "container": FixtureSpec(kind="container", size=(0.35, 0.35, 0.15), wall=0.01,
                                 pose=PoseSpec(position=(0.0, 0.85, 0.075), rpy=(0.0, 0.0, 0.3))),
    }
    return SimpleNamespace(objects=objects, fixtures=fixtures, source=src)


def make_plan(arms=("left", "right"), duration: float = 1.0) -> SequencePlan:
    pieces = {a: [Piece(0.0, (a,), SineTrajectory(HOME, duration), 0, "approach")] for a in arms}
    vias = [ViaPointRecord(a, 0.5, tuple(HOME.tolist()), (0.1,) * 7, "release") for a in arms]
    steps = [
        StepRecord(index=0, skill="toss", robots=tuple(arms), t_start_s=0.0, t_end_s=duration, via_points=vias,
                   trajectory_duration_s=duration, lower_bound_s=0.8 * duration, planning_time_s=0.01,
                   prediction={"target_position": [0.0, 0.85, 0.05],
                               "predicted_landing_position": [0.0, 0.85, 0.05],
                               "desired_landing_velocity": [0.0, 0.5, -2.0],
                               "predicted_release_position": [0.5, 0.2, 0.6],
                               "predicted_release_velocity": [-0.8, 1.0, 1.5]}),
    ]
    events = [TimedEvent(0.2, "attach", tuple(arms), "parcel", 0), TimedEvent(0.5, "release", tuple(arms), "parcel", 0),
              TimedEvent(0.9, "impact", (arms[0],), None, 0,
                         ImpactData(np.array([0.1, 0.2, 0.3]), np.zeros(3)))]
    initial = WorldState(0.0, {a: JointState(HOME) for a in arms},
                         {"parcel": ObjectState("parcel", Pose(np.array([0.55, 0.0, 0.05])))})
    return SequencePlan(arm_names=tuple(arms), dof={a: 7 for a in arms}, pieces=pieces, events=events, steps=steps,
                        initial=initial, duration_s=duration)


def drive(recorder, plan: SequencePlan, n_ticks: int, dt: float = 1e-3, fail_at: int | None = None):
    """Call the recorder like ``run_sequence`` does: on_tick every tick, on_event at event times."""
    pending = list(plan.events)
    for i in range(n_ticks):
        t = i * dt
        if fail_at is not None and i == fail_at:
            raise RuntimeError("simulated failure mid-run")
        while pending and pending[0].time_s <= t + 1e-12:
            recorder.on_event(t, pending.pop(0))
        states, refs = {}, {}
        for a in plan.arm_names:
            q, qd, qdd = plan.reference(a, t)
            states[a] = (q + 1e-3, qd, qdd, np.linspace(-5.0, 5.0, 7))
            refs[a] = (q, qd, qdd)
        z = 0.05 + 0.3 * t
        objects = {"parcel": (np.array([0.55, 0.0, z]), np.array([0.0, 0.0, math.sin(t / 2), math.cos(t / 2)]),
                              np.array([0.0, 0.0, 0.3]), np.zeros(3))}
        recorder.on_tick(t, states, refs, objects)
