"""Helpers shared by the CLI commands: one failure path, JSON on stdout, progress and warnings on stderr.

Data goes to stdout (``print_json`` or plain lines via ``out``), progress, warnings and logs to
``console`` (stderr). Progress is drawn only when stderr is a terminal and ``--quiet`` is not given;
piped, a command writes nothing to stderr but its warnings and errors. A command fails with :func:`fail`
(or by raising any :class:`~impactctl.errors.ImpactError`); :func:`impactctl.cli.app.main` turns it into
``error: ...`` on stderr and the exit code. Output paths are checked with
:func:`impactctl.cli.paths.check_writable` before any work, so a failed command leaves no partial output.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Iterable
from types import TracebackType
from typing import Any, NoReturn

import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TaskID, TextColumn, TimeElapsedColumn

from impactctl.errors import ImpactError
from impactctl.jsonable import to_jsonable

#: Progress bars, tables for humans and logs: stderr, so stdout stays data only.
console = Console(stderr=True, highlight=False)
#: Tables for humans on stdout (a pipe or a CI log gets 150 columns instead of rich's default 80).
table_console = Console(highlight=False, width=None if sys.stdout.isatty() else 150)


class CommandFailed(ImpactError):
    """Raised by :func:`fail`: a command-level failure with its own exit code."""

    def __init__(self, code: int, message: str, *, hint: str | None = None) -> None:
        super().__init__(message, hint=hint)
        self.exit_code = code


def fail(code: int, message: str, hint: str | None = None) -> NoReturn:
    """Stop the command: ``error: message`` (and ``hint: ...``) on stderr, exit with ``code``."""
    raise CommandFailed(code, message, hint=hint)


#: The ``--quiet`` option of the commands that show progress or warnings.
QUIET = typer.Option(False, "--quiet", "-q", help="No progress display and no warnings on stderr (errors only).")


def warn(lines: Iterable[object], quiet: bool = False) -> None:
    """Each item as ``warning: <item>`` on stderr (nothing when ``quiet``)."""
    if quiet:
        return
    for line in lines:
        sys.stderr.write(f"warning: {line}\n")
    sys.stderr.flush()


class ProgressDisplay:
    """A rich progress display on stderr implementing :class:`impactctl.pipeline.Progress`.

    Shown only when stderr is a terminal and not ``quiet``; otherwise every call does nothing. Use it
    as a context manager (the bars disappear when the block ends).
    """

    def __init__(self, quiet: bool = False) -> None:
        self.enabled = console.is_terminal and not quiet
        self._bar: Progress | None = None
        self._plan: TaskID | None = None
        self._sim: TaskID | None = None

    def __enter__(self) -> ProgressDisplay:
        if self.enabled:
            self._bar = Progress(TextColumn("{task.fields[stage]}"), BarColumn(), TextColumn("{task.description}"),
                                 TimeElapsedColumn(), console=console, transient=True)
            self._bar.start()
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if self._bar is not None:
            self._bar.stop()
            self._bar = None

    def planning(self, step: int, n_steps: int, label: str) -> None:
        """Planning step ``step`` of ``n_steps`` (``label``: the skill)."""
        if self._bar is None:
            return
        if self._plan is None:
            self._plan = self._bar.add_task("", total=max(n_steps, 1), stage="planning")
        self._bar.update(self._plan, completed=step,
                         description=f"step {min(step + 1, n_steps)}/{n_steps} {label}")

    def simulating(self, fraction: float) -> None:
        """The fraction of the plan simulated."""
        if self._bar is None:
            return
        if self._sim is None:
            self._sim = self._bar.add_task("", total=1.0, stage="simulating")
        self._bar.update(self._sim, completed=fraction, description=f"{100 * fraction:3.0f} %")


def print_json(obj: Any) -> None:
    """Write one JSON object (and a newline) to stdout."""
    sys.stdout.write(json.dumps(to_jsonable(obj), indent=2, allow_nan=False) + "\n")
    sys.stdout.flush()


def out(line: str = "") -> None:
    """Write one line of data to stdout."""
    sys.stdout.write(line + "\n")
