"""Skill registry: plugins found through the entry-point group ``impactctl.skills``."""

from __future__ import annotations

from functools import lru_cache
from importlib.metadata import entry_points

from impactctl.errors import ImpactError
from impactctl.skills.base import Skill

GROUP = "impactctl.skills"


class UnknownSkill(ImpactError):
    """A step names a skill that is not registered."""


@lru_cache(maxsize=1)
def available() -> dict[str, type[Skill]]:
    """All registered skills by name (sorted). A plugin that fails to import is an error, not a skip."""
    found: dict[str, type[Skill]] = {}
    for ep in sorted(entry_points(group=GROUP), key=lambda e: e.name):
        cls = ep.load()
        if not (isinstance(cls, type) and issubclass(cls, Skill)):
            raise ImpactError(f"entry point {ep.name!r} in group {GROUP!r} is not a Skill subclass: {cls!r}")
        found[ep.name] = cls
    return found


def get(name: str) -> Skill:
    """An instance of the skill ``name``; unknown names list the available ones."""
    skills = available()
    if name not in skills:
        raise UnknownSkill(f"unknown skill {name!r}", hint=f"available: {', '.join(skills) or 'none'}")
    return skills[name]()
