"""What boxing measures in the simulation and how it is judged (the lifecycle half of the box skill).

The impact: ``contact_duration_s`` is the time from the first to the last physics step in which the
hand/finger pads press on the parcel (normal force > ``PRESS_FORCE_N``), one step counting ``dt``;
``post_impact_angular_velocity_rad_s`` is the parcel's angular velocity about the pivot axis in the first
step after that (right after separation) and ``separation_tilt_rad`` its tilt then. Judged: contact
≤ ``MAX_CONTACT_S`` and the measured ω within ``OMEGA_TOLERANCE`` of the prediction *at the separation
tilt*: ω+ less gravity's work over that tilt, ω(θ)² = ω+² − 2 m g d1 (sin(α1 + θ) − sin α1) / I_O
(eq. 15 integrated; ω+ of eq. 18 is ``predicted_post_impact_angular_velocity_rad_s``).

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
from impactctl.spatial import GRAVITY

#: Settling: linear speed [m/s], angular speed [rad/s], for this long [s].
SETTLE_SPEED = 0.01
SETTLE_RATE = 0.05
SETTLE_HOLD_S = 0.2
#: Tolerance on the final tilt [rad].
TILT_TOLERANCE_RAD = 0.15
#: Samples this soon after the impact are not checked for settling (the parcel starts to turn) [s].
IMPACT_GRACE_S = 0.05
#: A pad presses on the parcel when their contact's normal force exceeds this [N].
PRESS_FORCE_N = 0.05
#: Longest contact of an impulse [s] and the relative tolerance on the post-impact angular velocity.
MAX_CONTACT_S = 0.010
OMEGA_TOLERANCE = 0.10

FIELDS = OutcomeFields(predicted=("desired_tilt_rad", "predicted_post_impact_angular_velocity_rad_s"),
                       measured=("final_tilt_rad", "tilted", "settled", "settle_time_s",
                                 "post_impact_angular_velocity_rad_s", "contact_duration_s", "separation_tilt_rad"))


@dataclass(frozen=True)
class FreeRotation:
    """The parcel's free rotation about the pivot after the impulse (eq. 15): ω+ [rad/s], m [kg], d1 [m],
    α1 [rad], I_O [kg m²], g [m/s²]."""

    omega_plus: float
    mass: float
    d1: float
    alpha1: float
    inertia_pivot: float
    g: float = GRAVITY

    @staticmethod
    def of(pred: Any, mass: float) -> FreeRotation:
        """From a :class:`~impactctl.skills.boxing.BoxingPrediction` and the parcel's mass [kg]."""
        return FreeRotation(float(pred.omega_plus), float(mass), float(pred.d1), float(pred.alpha1),
                            float(pred.inertia_pivot))

    def omega_at(self, theta: float) -> float:
        """ω at tilt θ [rad] (energy: ½ I_O ω² + m g z_G constant); 0 past the point it would stop."""
        lift = self.mass * self.g * self.d1 * (math.sin(self.alpha1 + theta) - math.sin(self.alpha1))
        w2 = self.omega_plus ** 2 - 2.0 * lift / self.inertia_pivot
        return math.sqrt(w2) if w2 > 0 else 0.0


@dataclass(frozen=True)
class BoxOutcome:
    """Measured boxing: final rotation about the pivot axis [rad], success, settling (time after impact [s]);
    the impulse: ω about the pivot axis right after separation [rad/s], the pads' contact time [s], the tilt
    at separation [rad] and the ω predicted there [rad/s] (None when no contact was seen)."""

    final_tilt_rad: float | None
    tilted: bool
    settled: bool
    settle_time_s: float | None
    post_impact_angular_velocity_rad_s: float | None = None
    contact_duration_s: float | None = None
    separation_tilt_rad: float | None = None
    predicted_at_separation_rad_s: float | None = None

    def to_dict(self) -> dict[str, Any]:
        return {"final_tilt_rad": self.final_tilt_rad, "tilted": self.tilted, "settled": self.settled,
                "settle_time_s": self.settle_time_s,
                "post_impact_angular_velocity_rad_s": self.post_impact_angular_velocity_rad_s,
                "contact_duration_s": self.contact_duration_s, "separation_tilt_rad": self.separation_tilt_rad}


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
        arm: The hitting arm (its pads' contact is timed), or None. rotation: The predicted free rotation
            (ω at the separation tilt), or None.
    """

    def __init__(self, obj: str, axis: Any, desired_tilt: float | None, tolerance: float, settle_time_s: float,
                 dt: float, t_start: float = 0.0, step_index: int = 0, arm: str | None = None,
                 rotation: FreeRotation | None = None) -> None:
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
        self.arm, self.rotation = arm, rotation
        self.first_press: float | None = None
        self.last_press: float | None = None
        self.omega_after: float | None = None  # ω about the axis in the first step after the last press
        self.tilt_after: float | None = None

    @property
    def done(self) -> bool:
        return self._result is not None

    @property
    def ignores_samples(self) -> bool:
        """Judged (settled or timed out): :meth:`sample` ignores every later sample."""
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
        force = 0.0 if self.arm is None else view.tool_normal_force(self.arm, self.obj)
        if self.q0 is not None and not self._needs_state(t, force):
            self._press(t, force)  # all that update would do with this sample: the parcel's state is not read
            return
        _, quat = view.object_pose(self.obj)
        v, w = view.object_velocity(self.obj)
        self.update(t, quat, v, w, force)

    def _needs_state(self, t: float, pad_force: float) -> bool:
        """Whether :meth:`update` at time ``t`` [s] with this pad force [N] reads the parcel's orientation and
        velocities (the first step after the pads let go, and the settling after the impact's grace time)."""
        if pad_force <= PRESS_FORCE_N and self.last_press is not None and self.omega_after is None:
            return True
        return self.impact_at is not None and t >= self.impact_at + IMPACT_GRACE_S

    def _press(self, t: float, pad_force: float) -> None:
        """The contact's clock: a sample in which the pads press on the parcel (> ``PRESS_FORCE_N``)."""
        if pad_force > PRESS_FORCE_N:
            if self.first_press is None:
                self.first_press = t
            self.last_press, self.omega_after, self.tilt_after = t, None, None

    def update(self, t: float, quat: Any, vel: Any, omega: Any, pad_force: float = 0.0) -> None:
        """One sample: parcel orientation (x, y, z, w), velocity [m/s], angular velocity [rad/s] (world) and
        the pads' normal force on it [N]."""
        if self.done:
            return
        if self.q0 is None:
            self.q0 = np.asarray(quat, dtype=float).copy()
        if pad_force > PRESS_FORCE_N:
            self._press(t, pad_force)
        elif self.last_press is not None and self.omega_after is None:
            w = np.asarray(omega, dtype=float)
            self.omega_after = float(w @ self.axis) if self.axis is not None else float(np.linalg.norm(w))
            self.tilt_after = self.tilt(quat)
        if self.impact_at is None or t < self.impact_at + IMPACT_GRACE_S:
            return
        v, w = np.asarray(vel, dtype=float), np.asarray(omega, dtype=float)
        # ‖v‖, ‖ω‖ as √(x·x): bit for bit np.linalg.norm (which computes just that), at a third of its cost
        slow = math.sqrt(v.dot(v)) < SETTLE_SPEED and math.sqrt(w.dot(w)) < SETTLE_RATE
        self._still = self._still + self.dt if slow else 0.0
        timeout = t >= self.impact_at + self.settle_time_s
        if self._still >= SETTLE_HOLD_S or timeout:
            self._finish(t, quat, settled=self._still >= SETTLE_HOLD_S)

    def _finish(self, t: float, quat: Any, settled: bool) -> None:
        tilt = self.tilt(quat)
        ok = self.desired is not None and abs(tilt - self.desired) <= self.tolerance
        contact = None if self.first_press is None or self.last_press is None \
            else self.last_press - self.first_press + self.dt
        at_sep = None if self.rotation is None or self.tilt_after is None else self.rotation.omega_at(self.tilt_after)
        self._result = BoxOutcome(float(tilt), bool(ok and settled), settled,
                                  None if self.impact_at is None else t - self.impact_at,
                                  self.omega_after, contact, self.tilt_after, at_sep)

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
                      TILT_TOLERANCE_RAD, ctx.settle_time_s, ctx.dt, record.t_start_s, record.index,
                      arm=record.robots[0] if record.robots else None, rotation=_rotation(record.data.get("rotation")))


def _rotation(value: Any) -> FreeRotation | None:
    """The plan's free rotation (a :class:`FreeRotation`, or its fields once the plan went through JSON)."""
    if value is None or isinstance(value, FreeRotation):
        return value
    return FreeRotation(**{k: float(v) for k, v in dict(value).items()})


def judge_box(step: Any, record: Any, outcome: Outcome | None, tracking: TrackingStats) -> Verdict:
    """One impulse: the pads pressed at most ``MAX_CONTACT_S``, the parcel left them with the predicted ω
    (within ``OMEGA_TOLERANCE`` at the separation tilt), and it settled on its next face (final tilt within
    ``TILT_TOLERANCE_RAD`` of the desired one)."""
    if not isinstance(outcome, BoxOutcome) or outcome.final_tilt_rad is None:
        return Verdict.of([f"the parcel's tilt was not measured (no impact seen; desired {step.tilt:.3f} rad)"])
    return Verdict.of(impulse_problems(outcome) + tilt_problems(step, outcome))


def impulse_problems(o: BoxOutcome) -> list[str]:
    """The impact was an impulse with the predicted effect (module doc), or what was not."""
    if o.contact_duration_s is None or o.post_impact_angular_velocity_rad_s is None:
        return ["the pad never pressed on the parcel (no impact measured)" if o.contact_duration_s is None
                else "the pad was still pressing on the parcel when the run ended"]
    out = []
    if o.contact_duration_s > MAX_CONTACT_S + 1e-9:
        out.append(f"the pad pressed on the parcel for {1e3 * o.contact_duration_s:.0f} ms (> "
                   f"{1e3 * MAX_CONTACT_S:.0f} ms): not an impulse, the parcel was shoved")
    want = o.predicted_at_separation_rad_s
    if want is not None and want > 0:
        err = abs(o.post_impact_angular_velocity_rad_s - want) / want
        if err > OMEGA_TOLERANCE:
            out.append(f"post-impact angular velocity {o.post_impact_angular_velocity_rad_s:.3f} rad/s, predicted "
                       f"{want:.3f} rad/s at the separation tilt {o.separation_tilt_rad:.3f} rad "
                       f"({100 * err:.0f} % off > {100 * OMEGA_TOLERANCE:.0f} %)")
    return out


def tilt_problems(step: Any, o: BoxOutcome) -> list[str]:
    """The parcel settled on its next face, or how it did not."""
    if o.tilted:
        return []
    why = "" if o.settled else ", and it had not settled"
    return [f"the parcel did not tilt onto the next face (final tilt {o.final_tilt_rad:.3f} rad, "
            f"desired {step.tilt:.3f} ± {TILT_TOLERANCE_RAD:.2f} rad{why})"]


def summarize_box(o: dict[str, Any], measured: bool) -> str:
    s = f"tilt {fmt(o.get('final_tilt_rad'))} / want {fmt(o.get('desired_tilt_rad'))} rad" if measured \
        else f"tilt {fmt(o.get('desired_tilt_rad'))} rad, impact v {fmt(o.get('impact_velocity'))} m/s"
    predicted = fmt(o.get("predicted_post_impact_angular_velocity_rad_s"))
    s += f", ω+ {fmt(o.get('post_impact_angular_velocity_rad_s'))} / {predicted} rad/s" if measured \
        else f", ω+ {predicted} rad/s"
    s += f", contact {fmt(o.get('contact_duration_s'))} s" if measured else ""
    return s + (f", tilted {fmt(o.get('tilted'))}" if measured and "tilted" in o else "")


__all__ = ["FIELDS", "MAX_CONTACT_S", "OMEGA_TOLERANCE", "PRESS_FORCE_N", "TILT_TOLERANCE_RAD", "BoxMonitor",
           "BoxOutcome", "FreeRotation", "box_monitor", "impulse_problems", "judge_box", "quat_conj", "quat_mul",
           "summarize_box", "tilt_problems", "twist_angle"]
