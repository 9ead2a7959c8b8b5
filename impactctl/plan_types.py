"""The planned sequence handed from the sequencer to the simulation: per-arm references and timed events."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from impactctl.skills.base import Event, WorldState
from impactctl.skills.payloads import EventData


@dataclass(frozen=True)
class TimedEvent:
    """An event at an absolute time of the sequence.

    Attributes:
        time_s: When the command is issued [s] (already shifted by any release delay).
        kind: ``attach``, ``release``, ``impact``, ``contact`` or ``lift``.
        robots: Arms involved.
        object: Object involved, or None.
        step_index: Index of the step that owns the event.
        data: The event's typed payload (:mod:`impactctl.skills.payloads`: the attach grasp, the squeeze
            force and normals, the release delay, the impact point), or None.
    """

    time_s: float
    kind: Event
    robots: tuple[str, ...]
    object: str | None
    step_index: int
    data: EventData | None = None


@dataclass(frozen=True)
class Piece:
    """A stretch of the timeline on which some arms follow one (stacked) trajectory.

    ``trajectory`` is an :class:`impactctl.steering.trajectory.Trajectory` over the DoFs of ``robots``
    stacked in order, starting at local time 0 = ``t0_s``.
    """

    t0_s: float
    robots: tuple[str, ...]
    trajectory: Any  # impactctl.steering.trajectory.Trajectory
    step_index: int
    phase: str = ""  # e.g. "approach", "retreat", "hold"

    @property
    def t1_s(self) -> float:
        return self.t0_s + float(self.trajectory.duration)


@dataclass(frozen=True)
class ViaPointRecord:
    """A planned via-point of one arm: when it is passed [s] (absolute in a :class:`SequencePlan`), its joint
    position [rad] and velocity [rad/s], and the event it fires (or None)."""

    robot: str
    time_s: float
    q: tuple[float, ...]
    qd: tuple[float, ...]
    event: Event | None = None


@dataclass(frozen=True)
class StepRecord:
    """Planning result of one step, as the report shows it (predicted fields only).

    ``prediction`` holds the predicted outcome fields (``plan --json``); ``data`` the skill's values for its
    own monitor and the log (not reported); ``warnings`` what the skill could not do as asked.
    """

    index: int
    skill: str
    robots: tuple[str, ...]
    t_start_s: float
    t_end_s: float
    via_points: list[ViaPointRecord]
    trajectory_duration_s: float
    lower_bound_s: float
    planning_time_s: float
    prediction: dict[str, Any]
    data: dict[str, Any] = field(default_factory=dict)
    status: str = "ok"
    message: str = ""
    warnings: tuple[str, ...] = ()


@dataclass(frozen=True)
class SequencePlan:
    """A whole planned task: every arm has a reference at every time in [0, duration_s].

    Attributes:
        arm_names: All arms of the cell, in cell order.
        dof: DoF per arm.
        pieces: Per arm, its pieces sorted by time, contiguous (continuous q and qd).
        events: Timed events sorted by time.
        steps: One record per task step.
        initial: The world at time 0.
        duration_s: End of the last piece.
    """

    arm_names: tuple[str, ...]
    dof: dict[str, int]
    pieces: dict[str, list[Piece]]
    events: list[TimedEvent]
    steps: list[StepRecord]
    initial: WorldState
    duration_s: float

    def reference(self, arm: str, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Reference (q, qd, qdd) of ``arm`` at absolute time ``t`` [s].

        Before 0 and after ``duration_s`` the reference holds the end state with zero acceleration (the
        last piece's final acceleration is that of a bang-bang stop, not of holding still).
        """
        pieces = self.pieces[arm]
        if t >= self.duration_s:
            q, qd, _ = self.reference(arm, self.duration_s - 1e-12)
            return q, qd, np.zeros_like(q)
        t = max(t, 0.0)
        for p in pieces:
            if t <= p.t1_s or p is pieces[-1]:
                q, qd, qdd = p.trajectory.at_time(min(max(t - p.t0_s, 0.0), p.trajectory.duration))
                i = p.robots.index(arm)
                sl = slice(sum(self.dof[r] for r in p.robots[:i]), sum(self.dof[r] for r in p.robots[: i + 1]))
                return np.asarray(q)[sl], np.asarray(qd)[sl], np.asarray(qdd)[sl]
        raise KeyError(arm)


def sample_arm(plan: SequencePlan, arm: str, dt: float = 1e-3) -> tuple[np.ndarray, ...]:
    """(t, Q, QD, QDD) of ``arm``'s reference on the grid 0, dt, ..., duration_s [s] (vectorised per piece)."""
    n_ticks = int(np.floor(plan.duration_s / dt + 1e-9)) + 1
    t = np.arange(n_ticks) * dt
    dof = plan.dof[arm]
    Q, QD, QDD = (np.empty((n_ticks, dof)) for _ in range(3))
    pieces = plan.pieces[arm]
    ends = np.array([p.t1_s for p in pieces])
    which = np.minimum(np.searchsorted(ends, t, side="left"), len(pieces) - 1)
    for k, p in enumerate(pieces):
        mask = which == k
        if not np.any(mask):
            continue
        local = np.clip(t[mask] - p.t0_s, 0.0, p.trajectory.duration)
        q, qd, qdd = p.trajectory.at_time(local)
        i = p.robots.index(arm)
        lo = sum(plan.dof[r] for r in p.robots[:i])
        Q[mask], QD[mask], QDD[mask] = q[:, lo:lo + dof], qd[:, lo:lo + dof], qdd[:, lo:lo + dof]
    return t, Q, QD, QDD


def plan_to_dict(plan: SequencePlan, dt: float = 1e-3) -> dict[str, Any]:
    """The ``plan --out`` document: per arm the segment representation of every piece and dt samples."""
    arms = {}
    for arm in plan.arm_names:
        t, Q, QD, QDD = sample_arm(plan, arm, dt)
        arms[arm] = {
            "pieces": [{"t0_s": p.t0_s, "robots": list(p.robots), "step_index": p.step_index,
                        "phase": p.phase, "trajectory": p.trajectory.to_dict()} for p in plan.pieces[arm]],
            "samples": {"dt_s": dt, "t": t.tolist(), "q": Q.tolist(), "qd": QD.tolist(), "qdd": QDD.tolist()},
        }
    return {"duration_s": plan.duration_s, "arms": arms,
            "events": [{"time_s": e.time_s, "kind": e.kind, "robots": list(e.robots), "object": e.object,
                        "step_index": e.step_index} for e in plan.events]}
