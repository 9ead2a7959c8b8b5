"""What a toss measures in the simulation and how it is judged (the lifecycle half of the toss skill).

*Landing* is the **first descent** of the object's CoM through the target plane z = ``target.position[2]``
after the release: position, velocity and orientation are interpolated between the two 1 kHz samples
that bracket the crossing (linear; orientation by slerp), ``landing_error_m`` = ‖CoM − target‖ then. A
target at the CoM's resting height may never be crossed (contact slop keeps the CoM a hair above it): a
first touchdown (vertical velocity turning from < 0 to ≥ 0) within ``LANDING_SLACK_M`` *above* the plane
counts as the landing (the last descending sample). A touchdown below the plane is not a landing: the
monitor stops there, and the verdict says how far the CoM peaked short of the plane.

Predictions (``predicted_<name>``, from the plan, as ``plan --json`` prints them) and measurements
(``<name>``) are separate fields; a measurement never replaces a prediction. The landing speed is judged
against the speed the plan *predicted* (the planner may not reach a requested ``landing_velocity``;
that is a planning warning, not a run failure), the landing orientation against ``target.rpy`` with
``orientation_tolerance_rad`` when the step gives one.

*Rest*: after the landing the monitor follows the parcel on (its drop to the floor, its slide) until its
speed stays below ``REST_SPEED_M_S`` (and its angular speed below ``REST_ANGULAR_SPEED_RAD_S``) for
``REST_HOLD_S``: ``rest_position`` then, next to the plan's ``predicted_rest_position``
(:mod:`impactctl.skills.toss_rest`), and ``rest_error_m`` between the two.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from impactctl.skills.geometry import matrix_to_rpy, rpy_to_matrix
from impactctl.skills.lifecycle import (
    AfterReleaseMonitor,
    MonitorContext,
    Outcome,
    OutcomeFields,
    SimEvent,
    SimView,
    TrackingStats,
    Verdict,
    finite,
    fmt,
    jsonable,
)
from impactctl.skills.place_outcome import REST_ANGULAR_SPEED_RAD_S, REST_HOLD_S, REST_SPEED_M_S

#: A first touchdown this close *above* the target plane also counts as the landing (targets at the
#: resting height of the CoM) [m].
LANDING_SLACK_M = 0.005

FIELDS = OutcomeFields(
    predicted=("target_position", "desired_landing_velocity", "predicted_release_position",
               "predicted_release_velocity", "predicted_flight_time_s", "predicted_landing_position",
               "predicted_landing_velocity", "predicted_landing_error_m", "predicted_rest_position"),
    measured=("released_at_s", "release_position", "release_velocity", "flight_time_s", "landing_time_s",
              "landing_position", "landing_velocity", "landing_rpy", "landing_error_m",
              "landing_orientation_error_rad", "peak_height_m", "rest_time_s", "rest_position", "rest_error_m"),
)


@dataclass(frozen=True)
class TossOutcome:
    """Measured toss (world frame, SI units; None when not observed).

    Attributes:
        released_at_s: When the object left the tool [s] (simulation time).
        release_position, release_velocity: CoM position [m] and velocity [m/s] then.
        flight_time_s: Landing time − release time [s]; landing_time_s: the landing's simulation time [s].
        landing_position, landing_velocity, landing_rpy: CoM position [m], velocity [m/s] and the object's
            roll-pitch-yaw [rad] at the landing.
        landing_error_m: ‖landing position − target‖ [m].
        landing_orientation_error_rad: Rotation angle between the landed orientation and ``target.rpy``
            [rad] (None without a target orientation).
        peak_height_m: Highest CoM height after the release [m].
        rest_time_s: When the object came to rest after the landing [s] (simulation time; module doc).
        rest_position: Its CoM then [m]; rest_error_m: ‖rest position − predicted_rest_position‖ [m].
    """

    released_at_s: float | None = None
    release_position: np.ndarray | None = None
    release_velocity: np.ndarray | None = None
    flight_time_s: float | None = None
    landing_time_s: float | None = None
    landing_position: np.ndarray | None = None
    landing_velocity: np.ndarray | None = None
    landing_rpy: np.ndarray | None = None
    landing_error_m: float | None = None
    landing_orientation_error_rad: float | None = None
    peak_height_m: float | None = None
    rest_time_s: float | None = None
    rest_position: np.ndarray | None = None
    rest_error_m: float | None = None

    def to_dict(self) -> dict[str, Any]:
        return {k: jsonable(getattr(self, k)) for k in FIELDS.measured}


def rotation_angle(R_a: np.ndarray, R_b: np.ndarray) -> float:
    """Angle [rad] of the rotation taking ``R_a`` to ``R_b`` (in [0, π])."""
    c = (float(np.trace(np.asarray(R_a).T @ np.asarray(R_b))) - 1.0) / 2.0
    return float(np.arccos(np.clip(c, -1.0, 1.0)))


class TossMonitor(AfterReleaseMonitor):
    """Release state, then the first descent of the CoM through the target plane.

    Args:
        obj: The tossed object.
        target_position: Landing target of the CoM [m].
        target_rpy: Target landing orientation [rad], or None.
        step_index: The step whose release starts the flight (None: the object's first release).
        predicted_rest: The plan's ``predicted_rest_position`` [m], or None.
    """

    def __init__(self, obj: str, target_position: Any, target_rpy: Any = None, step_index: int | None = None,
                 predicted_rest: Any = None) -> None:
        self.obj = obj
        self.step_index = step_index
        self.target = np.asarray(target_position, dtype=float)
        self.R_target = None if target_rpy is None else rpy_to_matrix(target_rpy)
        self.released_at: float | None = None
        self._release: tuple[np.ndarray, np.ndarray] | None = None
        self._prev: tuple[float, np.ndarray, np.ndarray, np.ndarray] | None = None
        self._peak = -np.inf
        self._landing: tuple[float, np.ndarray, np.ndarray, np.ndarray] | None = None
        self._gave_up = False  # touched down below the plane: there will be no landing
        self.predicted_rest = None if predicted_rest is None else np.asarray(predicted_rest, dtype=float)
        self._still_since: float | None = None  # after the landing: since when the object has been still
        self._rest: tuple[float, np.ndarray] | None = None

    @property
    def done(self) -> bool:
        """At rest after the landing, or no landing to come (a touchdown below the plane)."""
        return self._rest is not None or self._gave_up

    @property
    def landed(self) -> bool:
        """The landing was seen (the monitor then waits for the rest)."""
        return self._landing is not None

    def on_event(self, event: SimEvent, view: SimView) -> None:
        mine = self.step_index is None or event.step_index == self.step_index
        if event.kind == "release" and event.object == self.obj and mine and self.released_at is None:
            pos, _ = view.object_pose(self.obj)
            vel, _ = view.object_velocity(self.obj)
            self.on_release(event.time_s, pos, vel)

    def on_release(self, t: float, pos: Any, vel: Any) -> None:
        """The object left the tool at time t [s] with CoM position pos [m] and velocity vel [m/s]."""
        self.released_at = t
        self._release = (np.array(pos, dtype=float), np.array(vel, dtype=float))
        self._peak = float(self._release[0][2])

    def sample(self, t: float, view: SimView) -> None:
        if self.released_at is None or self.done:
            return
        pos, quat = view.object_pose(self.obj)
        vel, omega = view.object_velocity(self.obj)
        self.update(t, pos, vel, quat, omega)

    def update(self, t: float, pos: np.ndarray, vel: np.ndarray, quat: np.ndarray | None = None,
               omega: np.ndarray | None = None) -> None:
        """One post-release sample: time [s], CoM position [m], velocity [m/s], orientation (x, y, z, w),
        angular velocity [rad/s] (None: not measured)."""
        if self.released_at is None or self.done:
            return
        pos, vel = np.array(pos, dtype=float), np.array(vel, dtype=float)
        if self._landing is not None:
            self._follow_to_rest(t, pos, vel, omega)
            return
        q = np.array([0.0, 0.0, 0.0, 1.0]) if quat is None else np.array(quat, dtype=float)
        self._peak = max(self._peak, float(pos[2]))
        z_t = float(self.target[2])
        if self._prev is not None:
            t0, p0, v0, q0 = self._prev
            if p0[2] > z_t >= pos[2]:  # descending through the plane: interpolate
                s = (p0[2] - z_t) / (p0[2] - pos[2])
                rot = Slerp([0.0, 1.0], Rotation.from_quat([q0, q]))([s])[0]
                self._landing = (t0 + s * (t - t0), p0 + s * (pos - p0), v0 + s * (vel - v0), rot.as_matrix())
            elif v0[2] < 0.0 <= vel[2]:  # a touchdown
                if z_t <= p0[2] <= z_t + LANDING_SLACK_M:
                    self._landing = (t0, p0, v0, Rotation.from_quat(q0).as_matrix())
                elif p0[2] < z_t:
                    self._gave_up = True
        self._prev = (t, pos, vel, q)

    def _follow_to_rest(self, t: float, pos: np.ndarray, vel: np.ndarray, omega: np.ndarray | None) -> None:
        """After the landing: the object is at rest once still for ``REST_HOLD_S`` (module doc)."""
        spin = 0.0 if omega is None else _norm(omega)
        if _norm(vel) >= REST_SPEED_M_S or spin >= REST_ANGULAR_SPEED_RAD_S:
            self._still_since = None
            return
        if self._still_since is None:
            self._still_since = t
        if t - self._still_since >= REST_HOLD_S - 1e-9:
            self._rest = (t, pos)

    def result(self) -> TossOutcome:
        peak = None if self.released_at is None else float(self._peak)
        rp, rv = self._release if self._release is not None else (None, None)
        if self._landing is None:
            return TossOutcome(self.released_at, rp, rv, peak_height_m=peak)
        t_land, p, v, R = self._landing
        assert self.released_at is not None
        t_rest, p_rest = self._rest if self._rest is not None else (None, None)
        rest_err = None if p_rest is None or self.predicted_rest is None else \
            float(np.linalg.norm(p_rest - self.predicted_rest))
        return TossOutcome(
            released_at_s=self.released_at, release_position=rp, release_velocity=rv,
            flight_time_s=float(t_land - self.released_at), landing_time_s=float(t_land), landing_position=p,
            landing_velocity=v, landing_rpy=matrix_to_rpy(R), landing_error_m=float(np.linalg.norm(p - self.target)),
            landing_orientation_error_rad=None if self.R_target is None else rotation_angle(self.R_target, R),
            peak_height_m=peak, rest_time_s=t_rest, rest_position=p_rest, rest_error_m=rest_err)


def _norm(v: Any) -> float:
    """‖v‖ of a 3-vector: √(v·v), bit for bit ``np.linalg.norm`` (which computes just that) at a third of its
    cost (the monitor's 1 kHz rest test)."""
    x = np.asarray(v, dtype=float)
    return math.sqrt(x.dot(x))


def toss_monitor(record: Any, ctx: MonitorContext) -> TossMonitor | None:
    """The monitor of a planned toss step (object in ``data``, target in the prediction)."""
    target = record.prediction.get("target_position")
    if target is None:
        return None
    return TossMonitor(record.data["object"], target, record.prediction.get("target_rpy"), record.index,
                       record.prediction.get("predicted_rest_position"))


def judge_toss(step: Any, record: Any, outcome: Outcome | None, tracking: TrackingStats) -> Verdict:
    """Landing position within ``tolerance_m``; landing speed within ``speed_tolerance`` of the predicted
    one; landing orientation within ``orientation_tolerance_rad`` of ``target.rpy`` (when given)."""
    if not isinstance(outcome, TossOutcome) or outcome.released_at_s is None:
        return Verdict.of(["the object was never released"])
    z_t = float(step.target.position[2])
    if outcome.landing_error_m is None:
        peak = outcome.peak_height_m
        if peak is not None and peak < z_t:
            return Verdict.of([f"the object never reached the target plane z = {z_t:.3f} m: its CoM peaked at "
                               f"z = {peak:.4f} m, {1e3 * (z_t - peak):.1f} mm short"])
        return Verdict.of([f"the object never descended through the target plane z = {z_t:.3f} m"])
    problems = []
    if outcome.landing_error_m > step.tolerance_m:
        problems.append(f"landing error {outcome.landing_error_m:.3f} m > tolerance {step.tolerance_m:.3f} m")
    v_pred = record.prediction.get("predicted_landing_velocity")
    if finite(v_pred) and finite(outcome.landing_velocity):
        s_pred = float(np.linalg.norm(np.asarray(v_pred, dtype=float)))
        s = float(np.linalg.norm(np.asarray(outcome.landing_velocity, dtype=float)))
        rel = abs(s - s_pred) / max(s_pred, 1e-9)
        if rel > step.speed_tolerance:
            problems.append(f"landing speed {s:.3f} m/s is {100 * rel:.1f} % from the predicted {s_pred:.3f} m/s "
                            f"(tolerance {100 * step.speed_tolerance:.0f} %)")
    err = outcome.landing_orientation_error_rad
    if step.target.rpy is not None and err is not None and err > step.orientation_tolerance_rad:
        problems.append(f"landing orientation {err:.3f} rad from target.rpy > tolerance "
                        f"{step.orientation_tolerance_rad:.3f} rad")
    return Verdict.of(problems)


def summarize_toss(o: dict[str, Any], measured: bool) -> str:
    """Table cell of a toss: landing (measured / predicted / target), error, landing velocity, rest."""
    if not measured:
        return "\n".join([f"land {fmt(o.get('predicted_landing_position'))} / target {fmt(o.get('target_position'))}",
                          f"v {fmt(o.get('predicted_landing_velocity'))}, flight "
                          f"{fmt(o.get('predicted_flight_time_s'))} s"])
    return "\n".join([
        f"land {fmt(o.get('landing_position'))} / pred {fmt(o.get('predicted_landing_position'))} "
        f"/ target {fmt(o.get('target_position'))}",
        f"err {fmt(o.get('landing_error_m'))} m, peak z {fmt(o.get('peak_height_m'))} m",
        f"v {fmt(o.get('landing_velocity'))} / pred {fmt(o.get('predicted_landing_velocity'))}",
        f"rest {fmt(o.get('rest_position'))} / pred {fmt(o.get('predicted_rest_position'))}"])


__all__ = ["FIELDS", "LANDING_SLACK_M", "TossMonitor", "TossOutcome", "judge_toss", "rotation_angle",
           "summarize_toss", "toss_monitor"]
