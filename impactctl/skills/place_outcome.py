"""What a place measures in the simulation and how it is judged (the lifecycle half of the place skill).

After the release (when the suction cup really lets go), the object's CoM is followed until it *rests*:
linear speed below ``REST_SPEED_M_S`` and angular speed below ``REST_ANGULAR_SPEED_RAD_S`` for
``REST_HOLD_S`` without a break. ``rest_position`` / ``rest_rpy`` are the pose then, ``placement_error_m`` =
‖rest position − target‖, ``settle_time_s`` the time from the release to the rest. An object still moving
when the run ends is reported with its last pose and ``rested: false``.

The prediction (``predicted_rest_position``: the target itself, the object straight below its release
point on its support) is a separate field; a measurement never replaces it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from impactctl.skills.geometry import matrix_to_rpy
from impactctl.skills.lifecycle import (
    AfterReleaseMonitor,
    MonitorContext,
    Outcome,
    OutcomeFields,
    SimEvent,
    SimView,
    TrackingStats,
    Verdict,
    fmt,
    jsonable,
    via_point_problems,
)

#: Rest: the object's speed stays below these for REST_HOLD_S [m/s, rad/s, s].
REST_SPEED_M_S = 0.01
REST_ANGULAR_SPEED_RAD_S = 0.1
REST_HOLD_S = 0.1

FIELDS = OutcomeFields(
    predicted=("target_position", "predicted_rest_position", "predicted_release_position", "drop_height_m"),
    measured=("released_at_s", "release_position", "rested", "settle_time_s", "rest_position", "rest_rpy",
              "placement_error_m"),
)


@dataclass(frozen=True)
class PlaceOutcome:
    """Measured place (world frame, SI units; None when not observed).

    Attributes:
        released_at_s: When the object left the tool [s] (simulation time).
        release_position: CoM position then [m].
        rested: The object came to rest before the run ended.
        settle_time_s: From the release to the rest [s].
        rest_position, rest_rpy: CoM position [m] and roll-pitch-yaw [rad] at rest (or at the run's end).
        placement_error_m: ‖rest position − target‖ [m].
    """

    released_at_s: float | None = None
    release_position: np.ndarray | None = None
    rested: bool = False
    settle_time_s: float | None = None
    rest_position: np.ndarray | None = None
    rest_rpy: np.ndarray | None = None
    placement_error_m: float | None = None

    def to_dict(self) -> dict[str, Any]:
        return {k: jsonable(getattr(self, k)) for k in FIELDS.measured}


class PlaceMonitor(AfterReleaseMonitor):
    """The release, then the object's CoM until it rests.

    Args:
        obj: The placed object.
        target_position: Where its CoM should rest [m].
        step_index: The step whose release this is.
    """

    def __init__(self, obj: str, target_position: Any, step_index: int) -> None:
        self.obj = obj
        self.target = np.asarray(target_position, dtype=float)
        self.step_index = step_index
        self.released_at: float | None = None
        self._release_position: np.ndarray | None = None
        self._still_since: float | None = None
        self._last: tuple[float, np.ndarray, np.ndarray] | None = None  # (t, position, quaternion xyzw)
        self._rested_at: float | None = None

    @property
    def done(self) -> bool:
        """At rest after the release."""
        return self._rested_at is not None

    def on_event(self, event: SimEvent, view: SimView) -> None:
        if (event.kind == "release" and event.object == self.obj and event.step_index == self.step_index
                and self.released_at is None):
            pos, _ = view.object_pose(self.obj)
            self.released_at = event.time_s
            self._release_position = np.array(pos, dtype=float)

    def sample(self, t: float, view: SimView) -> None:
        if self.released_at is None or self.done:
            return
        pos, quat = view.object_pose(self.obj)
        v, w = view.object_velocity(self.obj)
        self.update(t, pos, quat, v, w)

    def update(self, t: float, pos: Any, quat: Any, v: Any, w: Any) -> None:
        """One post-release sample: time [s], CoM position [m], orientation (x, y, z, w), velocities."""
        if self.done:
            return
        self._last = (t, np.array(pos, dtype=float), np.array(quat, dtype=float))
        still = (float(np.linalg.norm(v)) < REST_SPEED_M_S and float(np.linalg.norm(w)) < REST_ANGULAR_SPEED_RAD_S)
        if not still:
            self._still_since = None
            return
        if self._still_since is None:
            self._still_since = t
        if t - self._still_since >= REST_HOLD_S - 1e-9:
            self._rested_at = t

    def result(self) -> PlaceOutcome:
        if self.released_at is None:
            return PlaceOutcome()
        if self._last is None:
            return PlaceOutcome(self.released_at, self._release_position)
        from scipy.spatial.transform import Rotation

        _, pos, quat = self._last
        return PlaceOutcome(
            released_at_s=self.released_at, release_position=self._release_position,
            rested=self._rested_at is not None,
            settle_time_s=None if self._rested_at is None else float(self._rested_at - self.released_at),
            rest_position=pos, rest_rpy=matrix_to_rpy(Rotation.from_quat(quat).as_matrix()),
            placement_error_m=float(np.linalg.norm(pos - self.target)))


def place_monitor(record: Any, ctx: MonitorContext) -> PlaceMonitor | None:
    """The monitor of a planned place step (object in ``data``, target in the prediction)."""
    target = record.prediction.get("target_position")
    if target is None:
        return None
    return PlaceMonitor(record.data["object"], target, record.index)


def judge_place(step: Any, record: Any, outcome: Outcome | None, tracking: TrackingStats) -> Verdict:
    """Released, at rest before the run ended, within ``tolerance_m`` of the target; via-points met."""
    problems = via_point_problems(tracking)
    if not isinstance(outcome, PlaceOutcome) or outcome.released_at_s is None:
        return Verdict.of([*problems, "the object was never released"])
    if not outcome.rested:
        problems.append("the object was still moving when the run ended (raise sim.settle_time_s)")
    err = outcome.placement_error_m
    if err is not None and err > step.tolerance_m:
        problems.append(f"rest position {1e3 * err:.1f} mm from the target > tolerance {1e3 * step.tolerance_m:.1f} mm")
    return Verdict.of(problems)


def summarize_place(o: dict[str, Any], measured: bool) -> str:
    """Table cell of a place: rest position (measured / target) and error."""
    if not measured:
        return f"rest {fmt(o.get('predicted_rest_position'))}, drop {fmt(o.get('drop_height_m'))} m"
    return (f"rest {fmt(o.get('rest_position'))} / target {fmt(o.get('target_position'))}\n"
            f"err {fmt(o.get('placement_error_m'))} m, settled in {fmt(o.get('settle_time_s'))} s")


__all__ = ["FIELDS", "REST_ANGULAR_SPEED_RAD_S", "REST_HOLD_S", "REST_SPEED_M_S", "PlaceMonitor", "PlaceOutcome",
           "judge_place", "place_monitor", "summarize_place"]
