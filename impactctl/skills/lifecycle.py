"""The measuring half of the skill contract: what the simulation measures for a step and how it is judged.

A skill plans a step (:meth:`impactctl.skills.base.Skill.plan`); after planning, the same skill

1. declares its **outcome fields** (:class:`OutcomeFields`): the predicted ones (in ``plan --json`` and the
   run report) and the measured ones (run report only), and writes the one-line table summary
   (:meth:`~impactctl.skills.base.Skill.summarize`);
2. creates a **monitor** for the step (:meth:`~impactctl.skills.base.Skill.monitor`): the simulation feeds
   it the events that fired (:class:`SimEvent`) and, after every physics step, a read-only view of the
   simulated world (:class:`SimView`), asks :attr:`Monitor.done` (may the run end?) and finally
   :meth:`Monitor.result` (an :class:`Outcome`);
3. **judges** the measured outcome against the step's tolerances (:meth:`~impactctl.skills.base.Skill.judge`)
   into a :class:`Verdict`.

Nothing outside ``impactctl.skills`` knows a skill by its name: the simulation, the judge and the report
only call these methods.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal, Protocol

import numpy as np

Status = Literal["ok", "failed"]
EventKind = Literal["attach", "release", "impact", "contact", "lift"]


@dataclass(frozen=True)
class Verdict:
    """A judged step: ``ok`` or ``failed``, and what failed by how much (empty when ok)."""

    status: Status = "ok"
    message: str = ""

    @staticmethod
    def of(problems: Sequence[str]) -> Verdict:
        """``failed`` with the problems joined by "; ", or ``ok`` when there are none."""
        return Verdict("failed", "; ".join(problems)) if problems else Verdict()


@dataclass(frozen=True)
class OutcomeFields:
    """The outcome fields a skill promises in its reports.

    Attributes:
        predicted: Keys of the plan's prediction shown in ``plan --json`` and the run report (null, with a
            note in the step's message, when the plan did not give one).
        measured: Keys the skill's monitor measures (run report only; null with a note when not measured).
            A measured key never replaces a predicted one: predictions are named ``predicted_<name>``.
    """

    predicted: tuple[str, ...] = ()
    measured: tuple[str, ...] = ()


@dataclass(frozen=True)
class TrackingStats:
    """Tracking quality of one step (its arms, over its time window) [rad, rad/s, m, m/s]; the via-point
    errors are None when the step has no via-point, the free-motion errors (the same maxima over the ticks
    where the arms touch nothing but a suction-held object, :mod:`impactctl.sim.free_motion`) None when
    the step has no such tick."""

    max_position_error_rad: float
    max_velocity_error_rad_s: float
    via_point_position_error_m: float | None
    via_point_velocity_error_m_s: float | None
    free_motion_position_error_rad: float | None = None
    free_motion_velocity_error_rad_s: float | None = None

    def to_dict(self) -> dict[str, float | None]:
        return {"max_position_error_rad": self.max_position_error_rad,
                "max_velocity_error_rad_s": self.max_velocity_error_rad_s,
                "via_point_position_error_m": self.via_point_position_error_m,
                "via_point_velocity_error_m_s": self.via_point_velocity_error_m_s,
                "free_motion_position_error_rad": self.free_motion_position_error_rad,
                "free_motion_velocity_error_rad_s": self.free_motion_velocity_error_rad_s}


#: Largest tool position error at a via-point of a reaching skill (move, pick) for the step to count as
#: reached [m]. An impact skill's via-point error is not judged: its contact can come early; its outcome is
#: what counts.
VIA_POINT_TOLERANCE_M = 0.01


def via_point_problems(tracking: TrackingStats, tolerance_m: float = VIA_POINT_TOLERANCE_M) -> list[str]:
    """The reaching skills' verdict: the tool passed every via-point within ``tolerance_m`` [m]."""
    err = tracking.via_point_position_error_m
    if err is None or not math.isfinite(err) or err <= tolerance_m:
        return []
    return [f"the tool missed its via-point by {err:.3f} m (> {tolerance_m:.3f} m): the arm could not track "
            f"the plan (max joint error {tracking.max_position_error_rad:.3f} rad)"]


@dataclass(frozen=True)
class ArmView:
    """One arm in the simulation: joint state [rad, rad/s], tool point position [m] and velocity [m/s], and
    the joint reference [rad] the tracker was given at that tick (None where unknown)."""

    q: np.ndarray
    qd: np.ndarray
    tool_position: np.ndarray
    tool_velocity: np.ndarray
    q_ref: np.ndarray | None = None


class SimView(Protocol):
    """Read-only view of the simulated world a monitor samples (state after the last physics step)."""

    def object_pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(CoM position [m], orientation quaternion (x, y, z, w)) of an object."""
        ...

    def object_velocity(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(CoM linear velocity [m/s], angular velocity [rad/s]) of an object, world axes."""
        ...

    def tool_contacts(self, arm: str, obj: str) -> int:
        """Number of contact points between the arm's hand/finger links and the object."""
        ...

    def tool_normal_force(self, arm: str, obj: str) -> float:
        """Normal force [N] between the arm's hand/finger links and the object (what a pad's sensor reads)."""
        ...

    def arm(self, name: str) -> ArmView:
        """The arm's state the torques of the last tick were computed from, with its tool point."""
        ...


@dataclass(frozen=True)
class SimEvent:
    """An event as it happened in the simulation (a release: when the suction cup really let go).

    Attributes:
        kind: ``attach``, ``release``, ``impact``, ``contact`` or ``lift``.
        time_s: Simulation time [s].
        object: Object involved, or None.
        robots: Arms involved.
        step_index: The step that planned the event.
    """

    kind: EventKind
    time_s: float
    object: str | None
    robots: tuple[str, ...]
    step_index: int


class Outcome(Protocol):
    """A measured outcome: its report fields as plain JSON data (numbers, lists, bools, None)."""

    def to_dict(self) -> dict[str, Any]: ...


@dataclass(frozen=True)
class MonitorContext:
    """What a monitor may know of the run besides its step: the tick [s] and the settle time [s]."""

    dt: float
    settle_time_s: float


class Monitor(ABC):
    """Measures one step in the simulation. The runner calls, in time order, :meth:`on_event` for every
    event of the run (of any step: a monitor filters what concerns it), :meth:`sample` after every physics
    step of the whole run (a monitor ignores the samples it does not need), :meth:`finish` once at the end,
    then :meth:`result`. After the plan the run goes on (up to a margin) while some monitor is not
    :attr:`done`."""

    @property
    @abstractmethod
    def done(self) -> bool:
        """True when the monitor waits for nothing more (the run may end as far as it is concerned)."""

    @property
    def ignores_samples(self) -> bool:
        """True while :meth:`sample` would ignore every sample until the next event this monitor sees
        (:meth:`on_event`; e.g. a flight not yet released), or for good (its measurement complete): the
        runner then skips sampling it, and asks again after every event it fires and every few ticks. It may
        turn False only in :meth:`on_event`. Default False (sampled after every physics step)."""
        return False

    def on_event(self, event: SimEvent, view: SimView) -> None:  # noqa: B027 - optional hook
        """An event fired (default: ignored). Events fire before the tick's reference is filled in: an arm view
        read here (``view.arm``) carries the previous tick's q_ref for every arm, so read references in
        :meth:`sample`."""

    @abstractmethod
    def sample(self, t: float, view: SimView) -> None:
        """The world at simulation time ``t`` [s]."""

    def finish(self, t: float, view: SimView) -> None:  # noqa: B027 - optional hook
        """The simulation ends at ``t`` [s] (default: nothing to do)."""

    @abstractmethod
    def result(self) -> Outcome:
        """The measured outcome (also when the monitor never finished)."""


class AfterReleaseMonitor(Monitor):
    """A monitor that measures its object from its release on (a toss, a place): :attr:`released_at` [s], None
    until the release event (:meth:`~Monitor.on_event`) sets it; it ignores the samples before it and once
    :attr:`~Monitor.done`."""

    released_at: float | None

    @property
    def ignores_samples(self) -> bool:
        """Not released yet (the release event starts the measurement) or done after it: :meth:`sample` ignores
        the samples."""
        return self.released_at is None or self.done


def jsonable(value: Any) -> Any:
    """Plain JSON data of a measured value: numpy arrays → lists, numpy scalars → Python numbers."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    return value


def finite(x: Any) -> bool:
    """True when ``x`` is a number or an array of numbers, all finite (None → False)."""
    if x is None:
        return False
    try:
        arr = np.atleast_1d(np.asarray(x, dtype=float))
    except (TypeError, ValueError):
        return False
    return arr.size > 0 and all(math.isfinite(float(v)) for v in arr)


def fmt(v: Any, digits: int = 3) -> str:
    """A value for the table: — for None, yes/no, numbers with ``digits`` decimals, vectors in brackets."""
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, float)):
        return f"{v:.{digits}g}" if abs(v) < 1e-3 and v != 0 else f"{v:.{digits}f}"
    if isinstance(v, list):
        return "(" + ", ".join(fmt(x, digits) for x in v) + ")"
    return str(v)


__all__ = ["VIA_POINT_TOLERANCE_M", "AfterReleaseMonitor", "ArmView", "EventKind", "Monitor", "MonitorContext",
           "Outcome", "OutcomeFields", "SimEvent", "SimView", "Status", "TrackingStats", "Verdict", "finite", "fmt",
           "jsonable", "via_point_problems"]
