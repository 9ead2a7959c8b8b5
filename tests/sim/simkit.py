"""Helpers of the simulation tests (and benchmarks/sim_speed.py): smooth joint trajectories, hand-built
SequencePlans, minimal task files."""

from __future__ import annotations

import numpy as np

from impactctl.plan_types import Piece, SequencePlan, StepRecord
from impactctl.skills.base import WorldState
from impactctl.types import JointState


class CosineMove:
    """q(t) = q0 + A (1 − cos(w t)) on [0, duration]: starts at rest, a Trajectory-like test reference."""

    def __init__(self, q0, amplitude, omega, duration):
        self.q0 = np.asarray(q0, dtype=float)
        self.A = np.asarray(amplitude, dtype=float)
        self.w = np.asarray(omega, dtype=float)
        self.duration = float(duration)

    def at_time(self, t):
        t = min(max(float(t), 0.0), self.duration)
        c, s = np.cos(self.w * t), np.sin(self.w * t)
        return self.q0 + self.A * (1.0 - c), self.A * self.w * s, self.A * self.w**2 * c


def simple_plan(cell, trajs: dict, *, skill="move", events=(), prediction=None, data=None, objects=None,
                via_points=()):
    """A one-step SequencePlan: each arm follows its trajectory from t = 0."""
    names = tuple(cell.arm_names)
    duration = max(tr.duration for tr in trajs.values())
    pieces = {a: [Piece(0.0, (a,), trajs[a], 0, skill)] for a in names}
    robots = {a: JointState(trajs[a].at_time(0.0)[0], trajs[a].at_time(0.0)[1]) for a in names}
    step = StepRecord(index=0, skill=skill, robots=names, t_start_s=0.0, t_end_s=duration,
                      via_points=list(via_points), trajectory_duration_s=duration, lower_bound_s=0.0,
                      planning_time_s=0.0, prediction=dict(prediction or {}), data=dict(data or {}))
    return SequencePlan(names, {a: cell.arms[a].nq for a in names}, pieces, list(events), [step],
                        WorldState(0.0, robots, dict(objects or {})), duration)


def task_text(cell_name: str, objects: str = "", fixtures: str = "", settle: float = 0.5) -> str:
    robot = "panda" if cell_name == "panda" else "right"
    return (f"cell: {cell_name}\n"
            + (f"objects:\n{objects}" if objects else "")
            + (f"fixtures:\n{fixtures}" if fixtures else "")
            + f"steps:\n  - {{skill: move, robot: {robot}, q: [0, -0.785, 0, -2.356, 0, 1.571, 0.785]}}\n"
            + f"sim: {{settle_time_s: {settle}}}\n")
