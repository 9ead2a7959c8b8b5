"""The task file's ``planner:`` section, generated from the library's planner options.

:class:`impactctl.planning.options.PlannerOptions` (a frozen dataclass) is the one source of the BiRRT's
options, their defaults and their validation. Every field of it becomes a field of the section, with the
same type, default and description (taken from the dataclass docstring), and each value is checked by
the dataclass itself, so an option added to the library appears in task files without a change here.
The section adds what belongs to a task run only: ``seed`` (an integer, default 0, instead of the
library's "recorded only"), ``ik_solutions`` and ``acceleration_fraction``.
"""

from __future__ import annotations

import dataclasses
import inspect
import re
import typing
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationInfo, create_model, field_validator, model_validator

from impactctl.budget import ACCELERATION_SHARE
from impactctl.errors import PlanningError
from impactctl.planning.options import PlannerOptions as LibraryPlannerOptions

__all__ = ["LIBRARY_FIELDS", "PlannerOptions", "TASK_FIELDS", "library_section"]

#: Section fields that are not library options (or that the section defines differently).
TASK_FIELDS = ("seed", "ik_solutions", "acceleration_fraction")


def _attribute_docs(cls: type) -> dict[str, str]:
    """``name: text`` entries of the ``Attributes:`` section of a Google-style class docstring."""
    doc = inspect.cleandoc(cls.__doc__ or "")
    body = doc.split("\nAttributes:\n", 1)[1] if "\nAttributes:\n" in doc else ""
    out: dict[str, str] = {}
    name = None
    for line in body.splitlines():
        entry = re.match(r"^ {4}(\w+): (.*)$", line)
        if entry:
            name, out[entry.group(1)] = entry.group(1), entry.group(2).strip()
        elif line.startswith(" " * 8) and name is not None:
            out[name] += " " + line.strip()
        else:
            break  # the end of the section
    return out


def _library_fields(options: type) -> dict[str, Any]:
    """``create_model`` field definitions: every field of the dataclass ``options`` but the task-only ones."""
    hints = typing.get_type_hints(options)
    docs = _attribute_docs(options)
    fields: dict[str, Any] = {}
    for f in dataclasses.fields(options):
        if f.name in TASK_FIELDS:
            continue
        if f.default is not dataclasses.MISSING:
            default = Field(f.default, description=docs.get(f.name))
        elif f.default_factory is not dataclasses.MISSING:
            default = Field(default_factory=f.default_factory, description=docs.get(f.name))
        else:
            default = Field(description=docs.get(f.name))
        fields[f.name] = (hints[f.name], default)
    return fields


def _planning_message(exc: PlanningError) -> str:
    return exc.message + (f"; {exc.hint}" if exc.hint else "")


def library_section(options: type = LibraryPlannerOptions) -> type[BaseModel]:
    """A frozen pydantic model with every field of the options dataclass ``options`` (name, type, default,
    description) whose values are checked by constructing ``options`` (its errors become field errors)."""
    fields = _library_fields(options)

    def check(cls: type, value: Any, info: ValidationInfo) -> Any:  # noqa: ANN401 — any option type
        try:
            options(**{str(info.field_name): value})
        except PlanningError as exc:
            raise ValueError(_planning_message(exc)) from None
        return value

    validators: dict[str, Any] = {"_library_check": field_validator(*fields)(classmethod(check))} if fields else {}
    return create_model(f"{options.__name__}Section", __config__=ConfigDict(extra="forbid", frozen=True),
                        __validators__=validators, **fields)


_LibrarySection = library_section()
LIBRARY_FIELDS: tuple[str, ...] = tuple(_library_fields(LibraryPlannerOptions))


class PlannerOptions(_LibrarySection):  # type: ignore[misc,valid-type]
    """Options of the kinodynamic BiRRT (paper sec. III): every field of
    :class:`impactctl.planning.options.PlannerOptions` (same names, defaults and checks), plus:

    Attributes:
        seed: Seed of the planner's random generator (same seed ⇒ same plan).
        ik_solutions: Number of IK solutions tried per task-space via-point (1 to 64).
        acceleration_fraction: The one acceleration budget (:mod:`impactctl.budget`): the fraction of
            the joint acceleration limits the planner and the braking leg after a release use, the
            tracker's braking margin assumes, and of the jerk limits the execution reference uses; the
            rest is headroom for the tracking controller (which enforces the full limits).
    """

    seed: int = Field(0, ge=0, description="Seed of the planner's random generator (same seed ⇒ same plan).")
    ik_solutions: int = Field(4, ge=1, le=64, description="Number of IK solutions tried per task-space via-point "
                                                           "(1 to 64).")
    acceleration_fraction: float = Field(ACCELERATION_SHARE, gt=0, le=1, description=(
        "Fraction of the joint acceleration limits that plans use (the planner, the braking leg after a release) "
        "and that the tracker's braking margin assumes, and of the jerk limits the execution reference uses; "
        "the rest is headroom for the tracking controller."))

    @model_validator(mode="after")
    def _consistent(self) -> PlannerOptions:
        """Checks of the library that involve several options."""
        try:
            self.library_options()
        except PlanningError as exc:
            raise ValueError(_planning_message(exc)) from None
        return self

    def library_options(self) -> LibraryPlannerOptions:
        """The planner's options for this section (task-only fields dropped, ``seed`` passed on)."""
        values = {name: getattr(self, name) for name in LIBRARY_FIELDS}
        return LibraryPlannerOptions(**values, seed=self.seed)

