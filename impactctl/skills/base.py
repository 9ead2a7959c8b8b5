"""The skill interface (paper module M2).

A skill turns a task-space impact objective (one task-file step) into joint-space via-points — a joint
position **and velocity** — that the planner (M1) must pass through, predicts the outcome, and names the
retreat (back-to-safety state) that follows. Skills are plugins registered through the entry-point group
``impactctl.skills`` (see :mod:`impactctl.skills.registry`).

Data flow per step (:mod:`impactctl.sequencer`):
``Skill.plan(step, SkillContext) -> SkillPlan``; the sequencer plans from the world's current robot states
through ``SkillPlan.via_points`` (each has alternative candidate states; the cheapest wins) and then to the
retreat states, and updates the world with ``SkillPlan.objects_after``.

After planning, the same skill measures and judges its step (:mod:`impactctl.skills.lifecycle`):
``Skill.monitor(record, MonitorContext) -> Monitor`` is fed by the simulation, ``Skill.judge`` turns the
measured outcome into a :class:`~impactctl.skills.lifecycle.Verdict`, and ``Skill.outcome_fields`` /
``Skill.summarize`` say what the report and the table show.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar, Generic, Literal, TypeVar

import numpy as np

from impactctl.skills.lifecycle import Monitor, MonitorContext, Outcome, OutcomeFields, TrackingStats, Verdict, fmt
from impactctl.skills.payloads import EventData
from impactctl.taskfile.step import StepIssue, StepModel  # the step contract, re-exported for skills
from impactctl.types import JointState

if TYPE_CHECKING:  # heavy imports only for type checkers
    from impactctl.plan_types import StepRecord
    from impactctl.planning.run_up import RunUp
    from impactctl.robot import Cell
    from impactctl.robot.collision import BoxGeometry
    from impactctl.skills.cooperative import ObjectTarget
    from impactctl.steering.trajectory import Trajectory
    from impactctl.taskfile import TaskFile

Event = Literal["attach", "release", "impact", "contact", "lift"]
#: The step model a skill plans (``Skill[TossStep]`` plans ``TossStep`` steps).
StepT = TypeVar("StepT", bound=StepModel)


@dataclass(frozen=True)
class Pose:
    """A rigid pose in the world frame: position [m] and rotation matrix (3x3)."""

    position: np.ndarray
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))

    def as_matrix(self) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3] = self.rotation
        T[:3, 3] = self.position
        return T


@dataclass(frozen=True)
class ObjectState:
    """What the sequencer knows of an object between steps.

    Attributes:
        name: Object name from the task file.
        pose: World pose of the object's CoM frame (box frame at its centre).
        held_by: Arms holding it (empty when free).
        tool_T_object: Per holding arm, the object pose in that arm's tool frame (4x4).
        resting: True when it rests on a support (table, floor) and can be boxed, grabbed or picked.
        squeeze_force: Held by two pads squeezing it (a grab): their internal force [N]; None otherwise.
    """

    name: str
    pose: Pose
    held_by: tuple[str, ...] = ()
    tool_T_object: dict[str, np.ndarray] = field(default_factory=dict)
    resting: bool = True
    squeeze_force: float | None = None


@dataclass(frozen=True)
class WorldState:
    """The world at a step boundary: time [s], each arm's joint state, each object's state."""

    time: float
    robots: dict[str, JointState]
    objects: dict[str, ObjectState]


class Preference(str):
    """A goal check's refusal that only prefers the via-point's other candidates (``ViaPoint.goal_checks``): the
    planner keeps the candidate when its leg reaches none of the others (a grab's lift over the torque budget but
    within the limits, while another contact state lifts within the budget)."""

    __slots__ = ()


@dataclass(frozen=True)
class ViaPoint:
    """A joint-space via-point (position and velocity) for one or several arms.

    Attributes:
        robots: Arms the via-point concerns; states are stacked in this order.
        candidates: Alternative stacked joint states (e.g. several IK solutions), best first.
            The planner treats all of them as goals and keeps the cheapest.
        event: What happens when the via-point is reached (``release``, ``impact``, ...), or None.
        label: Short description for tables and logs.
        tool_twists: Per candidate and arm, the intended tool twist [v (m/s); w (rad/s)] at the
            via-point (for the report's via-point velocity error).
        tool_positions: Per candidate and arm, the intended tool point position [m].
        event_delay_s: The event command is issued this long *before* the via-point time
            (e.g. the suction cup's release delay) [s].
        candidate_predictions: Optional, per candidate, the prediction fields (and ``data`` entries
            under the key ``"data"``) that hold when the planner picks that candidate; the sequencer
            merges the chosen one into the step's prediction.
        event_data: The event's payload for the simulation (attach grasp, squeeze force, ...); a release
            without one gets ``ReleaseData(event_delay_s)``.
        after_event: Optional, per candidate, the leg the arms run right after the event, from the
            candidate state to rest (a toss's post-release leg, checked by the skill), or a function that
            builds it (built only for the candidate the planner picks); empty or None: the planner's plain
            braking leg.
        flow_checks: Optional, per candidate, the check of a motion flowing on from the candidate state without
            stopping (the next step's legs, instead of ``after_event``): why it is refused, or None; empty or a
            None entry: the arms stop after the event.
        run_ups: Optional, per candidate, a two-arm run-up into it from the step's start state that the skill
            planned already (:func:`impactctl.planning.run_up.run_up`, not collision-checked); the planner
            checks and uses it when it was planned for the same leg (:func:`~impactctl.planning.run_up.reuse_run_up`).
        approach_obstacles: Obstacles the leg into this via-point avoids besides the world's (the box skill's
            parcel with its struck face recessed: the step's objects are no obstacles, yet only that face is
            touched on purpose).
        goal_checks: Optional, per candidate, a check the planner runs on the candidate its leg reaches (a
            grab's lift from that contact state, carried only when asked): why the candidate is refused, or
            None; a refused candidate is dropped and the leg planned again to the others (a :class:`Preference`
            only while the leg reaches another).
    """

    robots: tuple[str, ...]
    candidates: tuple[JointState, ...]
    event: Event | None = None
    label: str = ""
    tool_twists: tuple[tuple[np.ndarray, ...], ...] = ()
    tool_positions: tuple[tuple[np.ndarray, ...], ...] = ()
    event_delay_s: float = 0.0
    candidate_predictions: tuple[dict[str, Any], ...] = ()
    event_data: EventData | None = None
    after_event: tuple[Trajectory | Callable[[], Trajectory] | None, ...] = ()
    flow_checks: tuple[Callable[[Trajectory], str | None] | None, ...] = ()
    run_ups: tuple[RunUp | None, ...] = ()
    approach_obstacles: tuple[BoxGeometry, ...] = ()
    goal_checks: tuple[Callable[[], str | None] | None, ...] = ()


@dataclass(frozen=True)
class SkillPlan:
    """What a skill asks of the planner, and what it predicts.

    Attributes:
        via_points: Passed in order without stopping.
        retreat: Per arm, the safe state at rest reached after the last via-point, or None to stop
            the step at the last via-point (the next step continues from there, non-stop).
        prediction: Predicted outcome fields of the run report (JSON-serialisable).
        objects_after: Predicted object states once the step is over (e.g. the parcel tilted,
            held, or landed).
        data: Skill-specific values for the skill's own monitor and for the log (e.g. the predicted arc);
            no other stage reads them.
        warnings: What the skill could not do as asked (e.g. a request clamped to a limit), one line each;
            shown on the step in ``plan --json`` and the run report.
        carry_targets: Object states (pose, twist) a via-point may carry an object held by two arms to,
            best first (the sequencer plans those legs in the object's task space).
    """

    via_points: tuple[ViaPoint, ...]
    retreat: dict[str, JointState | None]
    prediction: dict[str, Any]
    objects_after: dict[str, ObjectState]
    data: dict[str, Any] = field(default_factory=dict)
    warnings: tuple[str, ...] = ()
    carry_targets: tuple[ObjectTarget, ...] = ()


@dataclass(frozen=True)
class SkillContext:
    """Everything a skill may look at to compute its via-points.

    Attributes:
        cell: The loaded robot cell (Pinocchio models).
        task: The validated task file.
        world: The world at the start of the step.
        step_index: Index of the step in ``task.steps``.
        rng: Random generator for IK restarts and initial guesses.
        checker: Builds the validity checker the planner uses for the step's arms in ``world`` (the
            same geometry), or None.
    """

    cell: Cell
    task: TaskFile
    world: WorldState
    step_index: int
    rng: np.random.Generator
    checker: Callable[[], Any] | None = None

    def used_later(self, arm: str) -> bool:
        """True when a later step of the task moves ``arm`` (so a step may leave it where it ends)."""
        return any(arm in step.robots_used() for step in self.task.steps[self.step_index + 1:])


class Skill(ABC, Generic[StepT]):
    """A skill plugin. Subclasses set ``name``, ``summary`` and ``Step`` (their pydantic step model, also the
    type parameter: ``class TossSkill(Skill[TossStep])``), and ``outcome_fields``; they override
    ``monitor``/``judge``/``summarize`` when they measure an outcome."""

    name: ClassVar[str]
    summary: ClassVar[str]
    Step: ClassVar[type[StepModel]]
    outcome_fields: ClassVar[OutcomeFields] = OutcomeFields()

    def check(self, step: StepT, task: TaskFile) -> list[StepIssue]:
        """Physics checks that need no planning (run by ``impactctl validate``). Default: none."""
        return []

    @abstractmethod
    def plan(self, step: StepT, ctx: SkillContext) -> SkillPlan:
        """Compute the step's via-points, retreat and predicted outcome.

        Raises:
            UnreachableTarget: The task-space goal cannot be reached (message names the closest).
            InfeasibleSkill: The skill's physical conditions are violated (message names the condition).
        """

    def first_goals(self, step: StepT, ctx: SkillContext) -> tuple[np.ndarray, ...]:
        """Configurations the step's first leg may go to (e.g. a pick's pre-grasp), for the step before it
        to estimate the way there; default: none known."""
        return ()

    def monitor(self, record: StepRecord, ctx: MonitorContext) -> Monitor | None:
        """The step's outcome monitor for the simulation, or None when it measures nothing but tracking."""
        return None

    def judge(self, step: StepModel, record: StepRecord, outcome: Outcome | None,
              tracking: TrackingStats) -> Verdict:
        """The measured outcome (None without a monitor) and the tracking against the step's tolerances.
        Default: ok (nothing is promised beyond following the plan)."""
        return Verdict()

    def summarize(self, outcome: dict[str, Any], measured: bool) -> str:
        """One table cell: the key outcome numbers (``measured=False``: the prediction only)."""
        fields = self.outcome_fields
        keys = (fields.measured + fields.predicted) if measured else fields.predicted
        if not keys:  # nothing declared: the first few scalar fields
            keys = tuple(k for k, v in outcome.items() if v is None or isinstance(v, (int, float, bool)))[:4]
        shown = [f"{k} {fmt(outcome.get(k))}" for k in keys if k in outcome]
        return ", ".join(shown) or "—"
