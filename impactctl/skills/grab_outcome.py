"""What a grab measures in the simulation and how it is judged (the lifecycle half of the grab skill).

``arrival_time_difference_s`` = |t₁ − t₂| of each arm's first contact point between its hand/finger links
and the parcel; ``impact_velocities_m_s``: each tool's speed just before its first contact; ``held`` =
during ``HOLD_CHECK_S`` of lifting (or until a later step releases it), the parcel keeps its offset from
the midpoint of the two tool points within ``HOLD_TOLERANCE_M`` and both arms still touch it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from impactctl.skills.lifecycle import (
    Monitor,
    MonitorContext,
    Outcome,
    OutcomeFields,
    SimEvent,
    SimView,
    TrackingStats,
    Verdict,
    fmt,
    jsonable,
)

#: Lifting time checked [s] and allowed drift of the object relative to the tools [m].
HOLD_CHECK_S = 1.0
HOLD_TOLERANCE_M = 0.02
#: Largest first-contact time difference of the two pads for a grab to count as simultaneous [s].
GRAB_ARRIVAL_TOLERANCE_S = 2e-3

FIELDS = OutcomeFields(
    predicted=("predicted_arrival_time_difference_s", "predicted_impact_velocities_m_s"),
    measured=("arrival_time_difference_s", "contact_times_s", "impact_velocities_m_s", "held", "max_slip_m"))


@dataclass(frozen=True)
class GrabOutcome:
    """Measured grab: |Δt| of the two first contacts [s], contact times per arm [s], tool speed per arm at
    its first contact [m/s], whether the lift held the parcel, its largest drift from the tools [m]."""

    arrival_time_difference_s: float | None
    contact_times_s: dict[str, float] = field(default_factory=dict)
    held: bool = False
    max_slip_m: float | None = None
    impact_velocities_m_s: list[float] | None = None

    def to_dict(self) -> dict[str, Any]:
        return {k: jsonable(getattr(self, k)) for k in FIELDS.measured}


class GrabMonitor(Monitor):
    """First contact time per arm, then whether the object follows the tools while lifting."""

    def __init__(self, obj: str, arms: tuple[str, ...], t_start: float) -> None:
        self.obj = obj
        self.arms = tuple(arms)
        self.t_start = t_start
        self.contact_at: dict[str, float] = {}
        self.contact_speed: dict[str, float | None] = {}
        self.released_at: float | None = None
        self.lift_at: float | None = None
        self._offset0: np.ndarray | None = None
        self._slip = 0.0
        self._lost = False
        self._finished = False

    @property
    def needs_contacts(self) -> bool:
        return len(self.contact_at) < len(self.arms)

    @property
    def done(self) -> bool:
        """Finished the hold check, or nothing to wait for (never lifted)."""
        return self._finished or self.lift_at is None

    def on_event(self, event: SimEvent, view: SimView) -> None:
        if event.object != self.obj:
            return
        if event.kind == "lift":
            self.on_lift(event.time_s)
        elif event.kind == "release":
            self.on_release(event.time_s)

    def on_contact(self, t: float, arm: str, speed: float | None = None) -> None:
        """First contact of ``arm`` at time t [s], with its tool speed then [m/s]."""
        if arm not in self.contact_at:
            self.contact_at[arm] = t
            self.contact_speed[arm] = speed

    def on_lift(self, t: float) -> None:
        if self.lift_at is None:
            self.lift_at = t

    def on_release(self, t: float) -> None:
        """The arms let the parcel go (e.g. a two-arm toss) before the hold check ended: the check ends
        here; ``held`` then means held from the lift until the release."""
        if self.lift_at is not None and not self._finished:
            self.released_at = t
            self._finished = True

    def sample(self, t: float, view: SimView) -> None:
        if self._finished or t < self.t_start:
            return
        if self.needs_contacts:
            for a in self.arms:
                if a not in self.contact_at and view.tool_contacts(a, self.obj) > 0:
                    self.on_contact(t, a, float(np.linalg.norm(view.arm(a).tool_velocity)))
        if self.lift_at is not None:
            pos, _ = view.object_pose(self.obj)
            tools = [view.arm(a).tool_position for a in self.arms]
            touching = all(view.tool_contacts(a, self.obj) > 0 for a in self.arms)
            self.update(t, pos, tools, touching)

    def update(self, t: float, obj_pos: np.ndarray, tool_positions: list[np.ndarray], touching: bool) -> None:
        if self.lift_at is None or self._finished:
            return
        offset = np.asarray(obj_pos, dtype=float) - np.mean(tool_positions, axis=0)
        if self._offset0 is None:
            self._offset0 = offset
        self._slip = max(self._slip, float(np.linalg.norm(offset - self._offset0)))
        if not touching:
            self._lost = True
        if t >= self.lift_at + HOLD_CHECK_S:
            self._finished = True

    def result(self) -> GrabOutcome:
        times = [self.contact_at.get(a) for a in self.arms]
        diff = None if any(x is None for x in times) else float(abs(times[0] - times[-1]))  # type: ignore[operator]
        held = self._finished and not self._lost and self._slip <= HOLD_TOLERANCE_M
        speeds = [self.contact_speed.get(a) for a in self.arms]
        return GrabOutcome(arrival_time_difference_s=diff, contact_times_s=dict(self.contact_at), held=bool(held),
                           max_slip_m=None if self._offset0 is None else self._slip,
                           impact_velocities_m_s=None if any(v is None for v in speeds)
                           else [float(v) for v in speeds if v is not None])


def grab_monitor(record: Any, ctx: MonitorContext) -> GrabMonitor:
    """The monitor of a planned grab step (parcel in ``data``, arms and start time from the record)."""
    return GrabMonitor(record.data["object"], tuple(record.robots), record.t_start_s)


def judge_grab(step: Any, record: Any, outcome: Outcome | None, tracking: TrackingStats) -> Verdict:
    """Both pads touched within ``GRAB_ARRIVAL_TOLERANCE_S`` of each other, and the lift held the parcel."""
    if not isinstance(outcome, GrabOutcome):
        return Verdict.of(["the grab was not measured"])
    problems = []
    dt = outcome.arrival_time_difference_s
    if dt is None:
        touched = ", ".join(sorted(outcome.contact_times_s)) or "none"
        problems.append(f"both pads did not touch the parcel (touched: {touched})")
    elif dt > GRAB_ARRIVAL_TOLERANCE_S:
        problems.append(f"arrival time difference {1e3 * dt:.1f} ms > {1e3 * GRAB_ARRIVAL_TOLERANCE_S:.0f} ms: "
                        "the pads did not hit simultaneously")
    if not outcome.held:
        slip = "" if outcome.max_slip_m is None else f" (largest slip {1e3 * outcome.max_slip_m:.1f} mm, " \
                                                    f"allowed {1e3 * HOLD_TOLERANCE_M:.0f} mm)"
        problems.append(f"the parcel was not held for {HOLD_CHECK_S:.0f} s of lifting{slip}")
    return Verdict.of(problems)


def summarize_grab(o: dict[str, Any], measured: bool) -> str:
    if not measured:
        return (f"Δt {fmt(o.get('predicted_arrival_time_difference_s'))} s, "
                f"v {fmt(o.get('predicted_impact_velocities_m_s'))} m/s")
    return (f"Δt {fmt(o.get('arrival_time_difference_s'))} s, v {fmt(o.get('impact_velocities_m_s'))} m/s, "
            f"held {fmt(o.get('held'))}")


__all__ = ["FIELDS", "GRAB_ARRIVAL_TOLERANCE_S", "HOLD_CHECK_S", "HOLD_TOLERANCE_M", "GrabMonitor", "GrabOutcome",
           "grab_monitor", "judge_grab", "summarize_grab"]
