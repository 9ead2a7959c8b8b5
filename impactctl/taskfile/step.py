"""The step contract every skill imports: the base of a step model, poses, and a step's issues.

A skill plugin defines a pydantic ``Step`` model deriving from :class:`StepModel` (its task-file step)
and reports physics problems found without planning as :class:`StepIssue` values. This module depends
on pydantic only, so that skills, the task-file models and the checker can all import it without a
cycle. ``impactctl.skills.base`` and ``impactctl.skills.steps`` re-export these names.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Literal

from pydantic import BaseModel, ConfigDict

__all__ = ["Holding", "PoseSpec", "StepIssue", "StepModel", "Vec3"]

Vec3 = tuple[float, float, float]

#: What a step does to the object it names (its ``object`` field), see :attr:`StepModel.holding`.
Holding = Literal["attach", "release", "contact"]


class PoseSpec(BaseModel):
    """A pose in the world frame: position [m] and roll-pitch-yaw [rad] (XYZ fixed axes)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    position: Vec3
    rpy: Vec3 = (0.0, 0.0, 0.0)


class StepModel(BaseModel):
    """Base of every step model. Subclasses add their fields and set ``skill: Literal["name"]``.

    Class attributes:
        holding: What the step does to its ``object``, for the checks of who holds what at each step
            (and whose payload carries it): ``attach`` — the step's arms take hold of a free object and
            carry it afterwards; ``release`` — the arms holding it (exactly the step's arms) let it go;
            ``contact`` — the step acts on a free object without holding it; None — no object effect.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    holding: ClassVar[Holding | None] = None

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
class StepIssue:
    """A physics/consistency problem of one step found without planning (reported by ``validate``).

    Attributes:
        field: Field of the step the problem is attached to (e.g. ``target.position``), or "" for the step.
        message: What is wrong and what would be right.
    """

    field: str
    message: str
