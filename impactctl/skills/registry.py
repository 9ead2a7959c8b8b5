"""Skill registry: plugins found through the entry-point group ``impactctl.skills``.

A plugin is a :class:`~impactctl.skills.base.Skill` subclass; it plans its steps and, through the same
class, measures, judges and reports them (:mod:`impactctl.skills.lifecycle`). The entry points are read
once per process, by :func:`impactctl.taskfile.catalogue.skill_checks` (the task-file checker needs the step
models without importing the skills); :func:`refresh` re-reads them, e.g. after installing a plugin at run time.
"""

from __future__ import annotations

from functools import lru_cache

from impactctl.errors import ImpactError
from impactctl.skills.base import Skill
from impactctl.skills.lifecycle import OutcomeFields
from impactctl.taskfile.catalogue import GROUP, skill_checks

__all__ = ["GROUP", "UnknownSkill", "available", "get", "refresh"]


class UnknownSkill(ImpactError):
    """A step names a skill that is not registered."""


@lru_cache(maxsize=1)
def available() -> dict[str, type[Skill]]:
    """All registered skills by name (sorted). A plugin that fails to import is an error, not a skip."""
    found: dict[str, type[Skill]] = {}
    for name, cls in skill_checks().items():
        if not (isinstance(cls, type) and issubclass(cls, Skill)):
            raise ImpactError(f"entry point {name!r} in group {GROUP!r} is not a Skill subclass: {cls!r}")
        if not isinstance(cls.outcome_fields, OutcomeFields):
            raise ImpactError(f"skill {name!r} ({cls.__module__}.{cls.__qualname__}): outcome_fields is "
                              f"{cls.outcome_fields!r}, not an OutcomeFields",
                              hint="declare outcome_fields = OutcomeFields(predicted=(...), measured=(...))")
        found[name] = cls
    return found


def refresh() -> None:
    """Forget the skills read so far: the next call reads the entry points again (task-file checker too)."""
    skill_checks.cache_clear()
    available.cache_clear()


def get(name: str) -> Skill:
    """An instance of the skill ``name``; unknown names list the available ones."""
    skills = available()
    if name not in skills:
        raise UnknownSkill(f"unknown skill {name!r}", hint=f"available: {', '.join(skills) or 'none'}")
    return skills[name]()
