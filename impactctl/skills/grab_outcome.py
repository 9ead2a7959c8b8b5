"""What a grab measures in the simulation and how it is judged (the lifecycle half of the grab skill).

``arrival_time_difference_s`` = |t₁ − t₂| of each arm's first contact point between its hand/finger links
and the parcel; ``impact_velocities_m_s``: each tool's speed just before its first contact; ``held`` =
during ``HOLD_CHECK_S`` of lifting (or until a later step releases it), the parcel keeps its offset from
the midpoint of the two tool points within ``HOLD_TOLERANCE_M`` and both arms still touch it.

The **hold** is the time from ``impact_settle_s`` after the second pad's first contact (the impact's
velocity jump has decayed; the skill states that time) to the end of the hold check. Over it:
``pad_normal_force_n``: each pad's mean measured normal force [N] (judged within ``FORCE_TOLERANCE`` of
``squeeze_force_n``, the requested force); ``hold_tracking_error_rad``: the largest joint error |q − q_ref|
of the two arms [rad] until the grab step ends (its contact, squeeze and lift; judged against
``tracking_tolerance_rad``, the step's stated tolerance); ``carried_tracking_error_rad``: the same after the
step's end while the parcel is still held — a later step moving it (a two-arm toss's run-up, judged by its
own outcome: the landing) or the settle after the plan (reported; None when the hold ends with the step).
``impact_transient_error_rad`` is the largest joint error between the first contact and the hold (reported;
the divergence guard bounds it). Each pad's impact speed is judged against the skill's bound
(``impact_velocity_cap_m_s``, momentum conservation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from impactctl.skills.lifecycle import (
    ArmView,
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
#: Each pad's mean normal force while held must be within this fraction of the requested squeeze force.
FORCE_TOLERANCE = 0.15
#: Default stated joint tracking tolerance of a grab's hold [rad] (the skill puts it in the record's data).
TRACKING_TOLERANCE_RAD = 1e-2

FIELDS = OutcomeFields(
    predicted=("predicted_arrival_time_difference_s", "predicted_impact_velocities_m_s"),
    measured=("arrival_time_difference_s", "contact_times_s", "impact_velocities_m_s", "held", "max_slip_m",
              "squeeze_force_n", "pad_normal_force_n", "hold_tracking_error_rad", "impact_transient_error_rad",
              "carried_tracking_error_rad"))


@dataclass(frozen=True)
class GrabOutcome:
    """Measured grab: |Δt| of the two first contacts [s], contact times per arm [s], tool speed per arm at
    its first contact [m/s], whether the lift held the parcel, its largest drift from the tools [m]; the
    requested squeeze force [N], each pad's mean normal force while held [N], the largest joint tracking
    error while held in the step, during the impact transient and while a later step carries it [rad]
    (module doc)."""

    arrival_time_difference_s: float | None
    contact_times_s: dict[str, float] = field(default_factory=dict)
    held: bool = False
    max_slip_m: float | None = None
    impact_velocities_m_s: list[float] | None = None
    squeeze_force_n: float | None = None
    pad_normal_force_n: list[float] | None = None
    hold_tracking_error_rad: float | None = None
    impact_transient_error_rad: float | None = None
    carried_tracking_error_rad: float | None = None

    def to_dict(self) -> dict[str, Any]:
        return {k: jsonable(getattr(self, k)) for k in FIELDS.measured}


class GrabMonitor(Monitor):
    """First contact time per arm, then whether the object follows the tools while lifting."""

    def __init__(self, obj: str, arms: tuple[str, ...], t_start: float, squeeze_force_n: float | None = None,
                 settle_s: float = 0.0, t_end: float = math.inf) -> None:
        self.obj = obj
        self.t_end = float(t_end)
        self.arms = tuple(arms)
        self.t_start = t_start
        self.squeeze_force_n = squeeze_force_n
        self.settle_s = float(settle_s)
        self._force_sum = [0.0] * len(self.arms)
        self._force_n = 0
        self._hold_err: float | None = None
        self._transient_err: float | None = None
        self._carried_err: float | None = None
        self.contact_at: dict[str, float] = {}
        self.contact_speed: dict[str, float | None] = {}
        self._hold_from: float | None = None  # (hold_from)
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
            if not self.needs_contacts:
                self._hold_from = max(self.contact_at.values()) + self.settle_s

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
        if self._hold_from is None:  # some pad has not touched yet
            for a in self.arms:
                if a not in self.contact_at and view.tool_contacts(a, self.obj) > 0:
                    self.on_contact(t, a, float(np.linalg.norm(view.arm(a).tool_velocity)))
            if not self.contact_at and self.lift_at is None:
                return
        arm = view.arm
        arms = [arm(a) for a in self.arms]
        if self.contact_at:
            self._sample_hold(t, view, arms)
        if self.lift_at is not None:
            pos, _ = view.object_pose(self.obj)
            contacts, obj = view.tool_contacts, self.obj
            touching = all(contacts(a, obj) > 0 for a in self.arms)
            self.update(t, pos, [v.tool_position for v in arms], touching)

    @property
    def hold_from(self) -> float | None:
        """Start of the hold [s]: ``settle_s`` after the second pad's first contact (None before it; set
        by :meth:`on_contact` when the last pad touches)."""
        return self._hold_from

    def _sample_hold(self, t: float, view: SimView, arms: list[ArmView]) -> None:
        """Pad forces and tracking errors after the first contact (the transient, then the hold); ``arms``:
        the views of ``self.arms``, in order."""
        # max |q − q_ref| over each arm's joints in floats (bit for bit np.abs(...).max() on the finite
        # states the runner checked, at half its cost)
        errs: list[float] = []
        for v in arms:
            if v.q_ref is not None:
                errs += (v.q - v.q_ref).tolist()
        err = max(map(abs, errs)) if errs else None
        start = self._hold_from
        if start is None or t < start:
            if err is not None:
                self._transient_err = max(err, self._transient_err or 0.0)
            return
        if err is not None and t <= self.t_end + 1e-9:
            self._hold_err = max(err, self._hold_err or 0.0)
        elif err is not None:  # a later step moves the parcel (module doc)
            self._carried_err = max(err, self._carried_err or 0.0)
        force, obj, sums = view.tool_normal_force, self.obj, self._force_sum
        for i, a in enumerate(self.arms):  # one sample of each pad's measured normal force [N] while held
            sums[i] += float(force(a, obj))
        self._force_n += 1

    def update(self, t: float, obj_pos: np.ndarray, tool_positions: list[np.ndarray], touching: bool) -> None:
        if self.lift_at is None or self._finished:
            return
        offset = np.asarray(obj_pos, dtype=float) - _mean(tool_positions)
        if self._offset0 is None:
            self._offset0 = offset
        d = offset - self._offset0
        self._slip = max(self._slip, math.sqrt(float(d.dot(d))))
        if not touching:
            self._lost = True
        if t >= self.lift_at + HOLD_CHECK_S:
            self._finished = True

    def result(self) -> GrabOutcome:
        times = [self.contact_at.get(a) for a in self.arms]
        diff = None if any(x is None for x in times) else float(abs(times[0] - times[-1]))  # type: ignore[operator]
        held = self._finished and not self._lost and self._slip <= HOLD_TOLERANCE_M
        speeds = [self.contact_speed.get(a) for a in self.arms]
        forces = None if self._force_n == 0 else [f / self._force_n for f in self._force_sum]
        return GrabOutcome(arrival_time_difference_s=diff, contact_times_s=dict(self.contact_at), held=bool(held),
                           max_slip_m=None if self._offset0 is None else self._slip,
                           impact_velocities_m_s=None if any(v is None for v in speeds)
                           else [float(v) for v in speeds if v is not None],
                           squeeze_force_n=self.squeeze_force_n, pad_normal_force_n=forces,
                           hold_tracking_error_rad=self._hold_err, impact_transient_error_rad=self._transient_err,
                           carried_tracking_error_rad=self._carried_err)


def _mean(points: list[np.ndarray]) -> np.ndarray:
    """The mean of 3-vectors, summed in order (bit for bit np.mean(points, axis=0), without its overhead)."""
    if len(points) == 1:
        return np.array(points[0], dtype=float)
    total = np.add(points[0], points[1], dtype=float)  # (a new array: as the copy and += would)
    for p in points[2:]:
        total += p
    return total / len(points)


def grab_monitor(record: Any, ctx: MonitorContext) -> GrabMonitor:
    """The monitor of a planned grab step (parcel, squeeze force and settle time in ``data``, arms, start and
    end time from the record)."""
    data = record.data
    force = data.get("squeeze_force")
    return GrabMonitor(data["object"], tuple(record.robots), record.t_start_s,
                       None if force is None else float(force), float(data.get("impact_settle_s", 0.0)),
                       float(record.t_end_s))


def judge_grab(step: Any, record: Any, outcome: Outcome | None, tracking: TrackingStats) -> Verdict:
    """Both pads touched within ``GRAB_ARRIVAL_TOLERANCE_S`` of each other, under the impact-speed bound, the
    lift held the parcel, each pad pressed within ``FORCE_TOLERANCE`` of the squeeze force and the arms
    tracked the hold within the step's stated tolerance."""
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
    cap = (record.prediction or {}).get("impact_velocity_cap_m_s")
    for arm, v in zip(record.robots, outcome.impact_velocities_m_s or [], strict=False):
        if cap is not None and v > cap:
            problems.append(f"{arm} hit at {v:.4f} m/s > the impact-speed bound {cap:.4f} m/s")
    if not outcome.held:
        slip = "" if outcome.max_slip_m is None else f" (largest slip {1e3 * outcome.max_slip_m:.1f} mm, " \
                                                    f"allowed {1e3 * HOLD_TOLERANCE_M:.0f} mm)"
        problems.append(f"the parcel was not held for {HOLD_CHECK_S:.0f} s of lifting{slip}")
    else:
        problems += _hold_problems(record, outcome)
    return Verdict.of(problems)


def _hold_problems(record: Any, outcome: GrabOutcome) -> list[str]:
    """The squeeze force and the tracking while held (module doc)."""
    want = outcome.squeeze_force_n
    out = []
    if want is not None:
        if outcome.pad_normal_force_n is None:
            out.append("the pad forces were not measured while held")
        for arm, f in zip(record.robots, outcome.pad_normal_force_n or [], strict=False):
            if abs(f - want) > FORCE_TOLERANCE * want:
                out.append(f"{arm} pad pressed {f:.1f} N on average, not {want:.1f} N within "
                           f"{100 * FORCE_TOLERANCE:.0f} %")
    tol = float((record.data or {}).get("tracking_tolerance_rad", TRACKING_TOLERANCE_RAD))
    err = outcome.hold_tracking_error_rad
    if err is not None and err > tol:
        out.append(f"joint tracking error {err:.4f} rad while held in the grab > its tolerance {tol:g} rad")
    return out


def summarize_grab(o: dict[str, Any], measured: bool) -> str:
    if not measured:
        return (f"Δt {fmt(o.get('predicted_arrival_time_difference_s'))} s, "
                f"v {fmt(o.get('predicted_impact_velocities_m_s'))} m/s")
    return (f"Δt {fmt(o.get('arrival_time_difference_s'))} s, v {fmt(o.get('impact_velocities_m_s'))} m/s, "
            f"held {fmt(o.get('held'))}, F {fmt(o.get('pad_normal_force_n'), 1)} / "
            f"{fmt(o.get('squeeze_force_n'), 1)} N")


__all__ = ["FIELDS", "FORCE_TOLERANCE", "GRAB_ARRIVAL_TOLERANCE_S", "HOLD_CHECK_S", "HOLD_TOLERANCE_M",
           "TRACKING_TOLERANCE_RAD", "GrabMonitor", "GrabOutcome", "grab_monitor", "judge_grab", "summarize_grab"]
