"""What boxing measures in the simulation and how it is judged (the lifecycle half of the box skill).

``final_tilt_rad`` is the parcel's rotation about the planned pivot axis (the twist angle of its rotation
since the start of the step, swing–twist decomposition) once it has settled: linear speed <
``SETTLE_SPEED`` and angular speed < ``SETTLE_RATE`` for ``SETTLE_HOLD_S``, or ``settle_time_s`` after the
impact at the latest; ``tilted`` = settled and |final − desired| ≤ ``TILT_TOLERANCE_RAD``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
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
)

#: Settling: linear speed [m/s], angular speed [rad/s], for this long [s].
SETTLE_SPEED = 0.01
SETTLE_RATE = 0.05
SETTLE_HOLD_S = 0.2
#: Tolerance on the final tilt [rad].
TILT_TOLERANCE_RAD = 0.15
#: Samples this soon after the impact are not checked for settling (the parcel starts to turn) [s].
IMPACT_GRACE_S = 0.05

FIELDS = OutcomeFields(predicted=("desired_tilt_rad",),
                       measured=("final_tilt_rad", "tilted", "settled", "settle_time_s"))


@dataclass(frozen=True)
class BoxOutcome:
    """Measured boxing: final rotation about the pivot axis [rad], success, settling (time after impact [s])."""

    final_tilt_rad: float | None
    tilted: bool
    settled: bool
    settle_time_s: float | None

    def to_dict(self) -> dict[str, Any]:
        return {"final_tilt_rad": self.final_tilt_rad, "tilted": self.tilted, "settled": self.settled,
                "settle_time_s": self.settle_time_s}


def twist_angle(quat_rel: Any, axis: Any) -> float:
    """Rotation angle [rad] of the (x, y, z, w) quaternion about the unit ``axis`` (swing–twist), in (−π, π]."""
    v = np.asarray(quat_rel[:3], dtype=float)
    w = float(quat_rel[3])
    along = float(np.dot(v, axis))
    return 2.0 * math.atan2(along, w) if (abs(w) + abs(along)) > 0 else 0.0


def quat_mul(a: Any, b: Any) -> np.ndarray:
    """Hamilton product of (x, y, z, w) quaternions."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array([aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz])


def quat_conj(a: Any) -> np.ndarray:
    return np.array([-a[0], -a[1], -a[2], a[3]])


class BoxMonitor(Monitor):
    """The parcel's rotation about the pivot axis once it has settled after the impact.

    Args:
        obj: The boxed parcel. axis: The pivot axis (world), or None (then the total rotation angle).
        desired_tilt: Planned tilt [rad]. tolerance: Allowed |final − desired| [rad].
        settle_time_s: Longest wait after the impact [s]. dt: Sample period [s]. t_start: Step start [s].
        step_index: The step whose ``impact`` event starts the settling.
    """

    def __init__(self, obj: str, axis: Any, desired_tilt: float | None, tolerance: float, settle_time_s: float,
                 dt: float, t_start: float = 0.0, step_index: int = 0) -> None:
        a = None if axis is None else np.asarray(axis, dtype=float)
        self.axis = None if a is None or not np.linalg.norm(a) > 0 else a / np.linalg.norm(a)
        self.obj = obj
        self.desired = desired_tilt
        self.tolerance = tolerance
        self.settle_time_s = settle_time_s
        self.dt = dt
        self.t_start = t_start
        self.step_index = step_index
        self.q0: np.ndarray | None = None
        self.impact_at: float | None = None
        self._still = 0.0
        self._result: BoxOutcome | None = None

    @property
    def done(self) -> bool:
        return self._result is not None

    def on_event(self, event: SimEvent, view: SimView) -> None:
        if event.kind == "impact" and event.step_index == self.step_index:
            self.on_impact(event.time_s)

    def on_impact(self, t: float) -> None:
        if self.impact_at is None:
            self.impact_at = t

    def tilt(self, quat: Any) -> float:
        assert self.q0 is not None
        rel = quat_mul(quat, quat_conj(self.q0))  # world-frame relative rotation since the step start
        if rel[3] < 0:
            rel = -rel
        if self.axis is None:
            return 2.0 * math.atan2(float(np.linalg.norm(rel[:3])), float(rel[3]))
        return twist_angle(rel, self.axis)

    def sample(self, t: float, view: SimView) -> None:
        if self.done or t < self.t_start:
            return
        _, quat = view.object_pose(self.obj)
        v, w = view.object_velocity(self.obj)
        self.update(t, quat, v, w)

    def update(self, t: float, quat: Any, vel: Any, omega: Any) -> None:
        if self.done:
            return
        if self.q0 is None:
            self.q0 = np.asarray(quat, dtype=float).copy()
        if self.impact_at is None or t < self.impact_at + IMPACT_GRACE_S:
            return
        slow = np.linalg.norm(vel) < SETTLE_SPEED and np.linalg.norm(omega) < SETTLE_RATE
        self._still = self._still + self.dt if slow else 0.0
        timeout = t >= self.impact_at + self.settle_time_s
        if self._still >= SETTLE_HOLD_S or timeout:
            self._finish(t, quat, settled=self._still >= SETTLE_HOLD_S)

    def _finish(self, t: float, quat: Any, settled: bool) -> None:
        tilt = self.tilt(quat)
        ok = self.desired is not None and abs(tilt - self.desired) <= self.tolerance
        self._result = BoxOutcome(float(tilt), bool(ok and settled), settled,
                                  None if self.impact_at is None else t - self.impact_at)

    def finish(self, t: float, view: SimView) -> None:
        _, quat = view.object_pose(self.obj)
        self.finalize(t, quat)

    def finalize(self, t: float, quat: Any) -> None:
        """End of the simulation: take the tilt as it is (not settled)."""
        if not self.done and self.q0 is not None:
            self._finish(t, quat, settled=self._still >= SETTLE_HOLD_S)

    def result(self) -> BoxOutcome:
        return self._result if self._result is not None else BoxOutcome(None, False, False, None)


def box_monitor(record: Any, ctx: MonitorContext) -> BoxMonitor:
    """The monitor of a planned box step (parcel and pivot axis in ``data``, tilt in the prediction)."""
    return BoxMonitor(record.data["object"], record.data.get("axis"), record.prediction.get("desired_tilt_rad"),
                      TILT_TOLERANCE_RAD, ctx.settle_time_s, ctx.dt, record.t_start_s, record.index)


def judge_box(step: Any, record: Any, outcome: Outcome | None, tracking: TrackingStats) -> Verdict:
    """The parcel settled on its next face: final tilt within ``TILT_TOLERANCE_RAD`` of the desired one."""
    if not isinstance(outcome, BoxOutcome) or outcome.final_tilt_rad is None:
        return Verdict.of([f"the parcel's tilt was not measured (no impact seen; desired {step.tilt:.3f} rad)"])
    if outcome.tilted:
        return Verdict()
    why = "" if outcome.settled else ", and it had not settled"
    return Verdict.of([f"the parcel did not tilt onto the next face (final tilt {outcome.final_tilt_rad:.3f} rad, "
                       f"desired {step.tilt:.3f} ± {TILT_TOLERANCE_RAD:.2f} rad{why})"])


def summarize_box(o: dict[str, Any], measured: bool) -> str:
    s = f"tilt {fmt(o.get('final_tilt_rad'))} / want {fmt(o.get('desired_tilt_rad'))} rad" if measured \
        else f"tilt {fmt(o.get('desired_tilt_rad'))} rad, impact v {fmt(o.get('impact_velocity'))} m/s"
    return s + (f", tilted {fmt(o.get('tilted'))}" if measured and "tilted" in o else "")


__all__ = ["FIELDS", "TILT_TOLERANCE_RAD", "BoxMonitor", "BoxOutcome", "box_monitor", "judge_box", "quat_conj",
           "quat_mul", "summarize_box", "twist_angle"]
