"""The skill interface (paper module M2).

A skill turns a task-space impact objective (one task-file step) into joint-space via-points — a joint
position **and velocity** — that the planner (M1) must pass through, predicts the outcome, and names the
retreat (back-to-safety state) that follows. Skills are plugins registered through the entry-point group
``impactctl.skills`` (see :mod:`impactctl.skills.registry`).

Data flow per step (:mod:`impactctl.sequencer`):
``Skill.plan(step, SkillContext) -> SkillPlan``; the sequencer plans from the world's current robot states
through ``SkillPlan.via_points`` (each has alternative candidate states; the cheapest wins) and then to the
retreat states, and updates the world with ``SkillPlan.objects_after``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict

from impactctl.types import JointState

if TYPE_CHECKING:  # heavy imports only for type checkers
    from impactctl.robot import Cell
    from impactctl.taskfile import TaskFile

Event = Literal["attach", "release", "impact", "contact", "lift"]


class StepModel(BaseModel):
    """Base of every step model. Subclasses add their fields and set ``skill: Literal["name"]``."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    skill: str
    label: str | None = None  # optional human-readable name of the step

    def robots_used(self) -> tuple[str, ...]:
        """Names of the arms this step moves (fields ``robot`` or ``robots``)."""
        robots = getattr(self, "robots", None)
        if robots is not None:
            return tuple(robots)
        robot = getattr(self, "robot", None)
        return (robot,) if robot is not None else ()

    def objects_used(self) -> tuple[str, ...]:
        """Names of the objects this step refers to (field ``object``)."""
        obj = getattr(self, "object", None)
        return (obj,) if obj is not None else ()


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
    """

    name: str
    pose: Pose
    held_by: tuple[str, ...] = ()
    tool_T_object: dict[str, np.ndarray] = field(default_factory=dict)
    resting: bool = True


@dataclass(frozen=True)
class WorldState:
    """The world at a step boundary: time [s], each arm's joint state, each object's state."""

    time: float
    robots: dict[str, JointState]
    objects: dict[str, ObjectState]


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
    """

    robots: tuple[str, ...]
    candidates: tuple[JointState, ...]
    event: Event | None = None
    label: str = ""
    tool_twists: tuple[tuple[np.ndarray, ...], ...] = ()
    tool_positions: tuple[tuple[np.ndarray, ...], ...] = ()
    event_delay_s: float = 0.0
    candidate_predictions: tuple[dict[str, Any], ...] = ()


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
        data: Skill-specific values the simulation needs (e.g. impact point, squeeze force).
        warnings: What the skill could not do as asked (e.g. a landing velocity out of reach).
    """

    via_points: tuple[ViaPoint, ...]
    retreat: dict[str, JointState | None]
    prediction: dict[str, Any]
    objects_after: dict[str, ObjectState]
    data: dict[str, Any] = field(default_factory=dict)
    warnings: tuple[str, ...] = ()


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

    cell: "Cell"
    task: "TaskFile"
    world: WorldState
    step_index: int
    rng: np.random.Generator
    checker: Callable[[], Any] | None = None


@dataclass(frozen=True)
class StepIssue:
    """A physics/consistency problem of one step found without planning (reported by ``validate``).

    Attributes:
        field: Field of the step the problem is attached to (e.g. ``target.position``), or "" for the step.
        message: What is wrong and what would be right.
    """

    field: str
    message: str


class Skill(ABC):
    """A skill plugin. Subclasses set ``name``, ``summary`` and ``Step`` (their pydantic step model)."""

    name: ClassVar[str]
    summary: ClassVar[str]
    Step: ClassVar[type[StepModel]]

    def check(self, step: StepModel, task: "TaskFile") -> list[StepIssue]:
        """Physics checks that need no planning (run by ``impactctl validate``). Default: none."""
        return []

    @abstractmethod
    def plan(self, step: StepModel, ctx: SkillContext) -> SkillPlan:
        """Compute the step's via-points, retreat and predicted outcome.

        Raises:
            UnreachableTarget: The task-space goal cannot be reached (message names the closest).
            InfeasibleSkill: The skill's physical conditions are violated (message names the condition).
        """
