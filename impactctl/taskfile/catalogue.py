"""The skills as the task-file checker sees them: a step model and a ``check`` per skill name.

Skills are plugins of the entry-point group ``impactctl.skills``; the checker loads the same classes as
:mod:`impactctl.skills.registry` but needs only the step contract (:class:`SkillChecks`), so the
task-file package does not import the skills package (which imports the step contract from here).
"""

from __future__ import annotations

from functools import lru_cache
from importlib.metadata import entry_points
from typing import TYPE_CHECKING, ClassVar, Protocol

from impactctl.errors import ImpactError
from impactctl.taskfile.step import StepIssue, StepModel

if TYPE_CHECKING:
    from impactctl.taskfile.models import TaskFile

__all__ = ["GROUP", "SkillChecks", "skill_checks"]

GROUP = "impactctl.skills"


class SkillChecks(Protocol):
    """What a skill offers the checker: its step model and the physics checks that need no planning."""

    Step: ClassVar[type[StepModel]]

    def check(self, step: StepModel, task: TaskFile) -> list[StepIssue]:
        """Problems of ``step`` in ``task`` (empty when feasible as far as checks without planning tell)."""
        ...


@lru_cache(maxsize=1)
def skill_checks() -> dict[str, type[SkillChecks]]:
    """Every registered skill by name (sorted). A plugin without a ``Step`` model is an error."""
    found: dict[str, type[SkillChecks]] = {}
    for ep in sorted(entry_points(group=GROUP), key=lambda e: e.name):
        cls = ep.load()
        step = getattr(cls, "Step", None)
        if not (isinstance(step, type) and issubclass(step, StepModel) and callable(getattr(cls, "check", None))):
            raise ImpactError(f"entry point {ep.name!r} in group {GROUP!r} has no `Step` model deriving from "
                              f"StepModel and no `check`: {cls!r}",
                              hint="a skill derives from impactctl.skills.base.Skill")
        found[ep.name] = cls
    return found
