"""Exception tree of impactctl.

Every exception carries context as fields (what was wrong, where, and how to fix it). The CLI maps them
to exit codes in one place (:mod:`impactctl.cli.app`): bad input is exit code 2, a planning failure or a
run that finished but failed is exit code 1.

Where a problem is in the task file is a field, never parsed back out of a message: a skill error
(:class:`StepError`) carries ``field`` (set by the skill, e.g. ``"target"``) and ``yaml_path`` (completed
by the sequencer, which knows the step: ``"steps[2].target"``); :mod:`impactctl.pipeline` turns it into a
located :class:`TaskFileError` (``FILE:LINE:COL``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any


class ImpactError(Exception):
    """Base class of every impactctl error.

    Attributes:
        message: What is wrong.
        hint: What would be right, or how to fix it (optional).
        exit_code: Exit code the CLI uses for this error.
    """

    exit_code: int = 2

    def __init__(self, message: str, *, hint: str | None = None) -> None:
        self.message = message
        self.hint = hint
        super().__init__(self.__str__())

    def __str__(self) -> str:
        if self.hint:
            return f"{self.message} ({self.hint})"
        return self.message


@dataclass(frozen=True)
class ErrorLocation:
    """One located problem in an input file: ``FILE:LINE:COL: yaml.path: message``."""

    file: str
    line: int  # 1-based
    column: int  # 1-based
    path: str  # YAML path, e.g. ``steps[2].target``
    message: str

    def __str__(self) -> str:
        where = f"{self.file}:{self.line}:{self.column}"
        return f"{where}: {self.path}: {self.message}" if self.path else f"{where}: {self.message}"


class TaskFileError(ImpactError):
    """A task file (or a robot/cell description) is invalid; carries every located problem."""

    def __init__(self, errors: Sequence[ErrorLocation], *, hint: str | None = None) -> None:
        self.errors = list(errors)
        super().__init__("\n".join(str(e) for e in self.errors), hint=hint)


class RobotModelError(ImpactError):
    """A robot description or model cannot be loaded or is inconsistent."""


class SteeringError(ImpactError):
    """Bad input to a steering function (NaN/inf, non-positive limits, |v| > vmax, wrong shape)."""


class PlanningError(ImpactError):
    """No plan could be found, or the planner was misused.

    Attributes:
        status: The planner's status name when a planning query failed (``TIMEOUT``, ``GOAL_INVALID``,
            ``START_INVALID``, ``NO_GOAL``), else None.
        step_index: Index of the task step whose planning failed (set by the sequencer), else None.
        planned: The records (:class:`impactctl.plan_types.StepRecord`) of the steps planned before the
            failed one, as they were (set by the sequencer); empty when unknown.
    """

    exit_code = 1

    def __init__(self, message: str, *, hint: str | None = None, status: str | None = None) -> None:
        self.status = status
        self.step_index: int | None = None
        self.planned: tuple[Any, ...] = ()
        super().__init__(message, hint=hint)

    def at_step(self, index: int, planned: Sequence[Any]) -> PlanningError:
        """This error, marked as raised while planning step ``index`` after ``planned`` (returns self)."""
        if self.step_index is None:
            self.step_index = int(index)
            self.planned = tuple(planned)
        return self


class StepError(ImpactError):
    """A step of the task file cannot be done as written (bad input, exit code 2).

    Attributes:
        field: The step's field at fault, relative to the step (``"target"``, ``"safe_q"``), or None
            when the step as a whole is at fault. Set where the error is raised (the skill).
        yaml_path: Full YAML path of the problem (``"steps[2].target"``), or None until the sequencer,
            which knows the step index, calls :meth:`at_step`.
    """

    def __init__(self, message: str, *, hint: str | None = None, field: str | None = None) -> None:
        self.field = field
        self.yaml_path: str | None = None
        super().__init__(message, hint=hint)

    def at_step(self, index: int) -> StepError:
        """Complete :attr:`yaml_path` with the step index (``steps[i]`` + ``.field``); returns self."""
        if self.yaml_path is None:
            self.yaml_path = f"steps[{int(index)}]" + (f".{self.field}" if self.field else "")
        return self


class UnreachableTarget(StepError):
    """A task-space target cannot be reached (e.g. outside the tossing workspace).

    Attributes:
        closest: The closest reachable point [m] when the skill knows it, else None.
    """

    def __init__(self, message: str, *, hint: str | None = None, closest: Sequence[float] | None = None,
                 field: str | None = None) -> None:
        self.closest = None if closest is None else [float(x) for x in closest]
        super().__init__(message, hint=hint, field=field)


class InfeasibleSkill(StepError):
    """A skill's physical feasibility conditions are violated (e.g. a box too thin to tilt).

    Attributes:
        condition: The name of the violated condition, when the skill gives one.
    """

    def __init__(self, message: str, *, hint: str | None = None, condition: str | None = None,
                 field: str | None = None) -> None:
        self.condition = condition
        super().__init__(message, hint=hint, field=field)


class TrackingError(ImpactError):
    """The tracking QP became infeasible or returned non-finite values."""

    exit_code = 1

    def __init__(self, message: str, *, hint: str | None = None, tick: int | None = None,
                 constraint: str | None = None) -> None:
        self.tick = tick
        self.constraint = constraint
        super().__init__(message, hint=hint)


class SimulationError(ImpactError):
    """The physics simulation failed (non-finite state, engine error)."""

    exit_code = 1


class RecordingError(ImpactError):
    """An MCAP log or report could not be written."""

    exit_code = 1
