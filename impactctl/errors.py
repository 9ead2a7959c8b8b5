"""Exception tree of impactctl.

Every exception carries context (what was wrong, where, and how to fix it). The CLI maps them to exit
codes in one place (:mod:`impactctl.cli.app`): bad input is exit code 2, a run that finished but failed
is exit code 1.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass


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
    """No plan could be found, or the planner was misused."""

    exit_code = 1


class UnreachableTarget(ImpactError):
    """A task-space target cannot be reached (e.g. outside the tossing workspace)."""

    def __init__(self, message: str, *, hint: str | None = None, closest: Sequence[float] | None = None):
        self.closest = None if closest is None else [float(x) for x in closest]
        super().__init__(message, hint=hint)


class InfeasibleSkill(ImpactError):
    """A skill's physical feasibility conditions are violated (e.g. a box too thin to tilt)."""

    def __init__(self, message: str, *, hint: str | None = None, condition: str | None = None):
        self.condition = condition
        super().__init__(message, hint=hint)


class TrackingError(ImpactError):
    """The tracking QP became infeasible or returned non-finite values."""

    exit_code = 1

    def __init__(self, message: str, *, hint: str | None = None, tick: int | None = None,
                 constraint: str | None = None):
        self.tick = tick
        self.constraint = constraint
        super().__init__(message, hint=hint)


class SimulationError(ImpactError):
    """The physics simulation failed (non-finite state, engine error)."""

    exit_code = 1


class RecordingError(ImpactError):
    """An MCAP log or report could not be written."""

    exit_code = 1
