"""Helpers shared by the CLI commands: one failure path, JSON on stdout, a rich console on stderr.

Data goes to stdout (``print_json`` or plain lines via ``out``), progress and logs to ``console``
(stderr). A command fails with :func:`fail` (or by raising any :class:`~impactctl.errors.ImpactError`);
:func:`impactctl.cli.app.main` turns it into ``error: ...`` on stderr and the exit code.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
from pathlib import Path
from typing import Any, NoReturn

from rich.console import Console

from impactctl.errors import ImpactError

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


def to_jsonable(obj: Any) -> Any:
    """Plain JSON values from pydantic models, dataclasses, numpy values, paths; non-finite floats → null."""
    if isinstance(obj, bool) or obj is None or isinstance(obj, (str, int)):
        return obj
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, set, frozenset)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, Path):
        return str(obj)
    if hasattr(obj, "model_dump"):  # pydantic
        return to_jsonable(obj.model_dump(mode="python"))
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return to_jsonable({f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)})
    if hasattr(obj, "tolist"):  # numpy arrays and scalars
        return to_jsonable(obj.tolist())
    return str(obj)


def print_json(obj: Any) -> None:
    """Write one JSON object (and a newline) to stdout."""
    sys.stdout.write(json.dumps(to_jsonable(obj), indent=2, allow_nan=False) + "\n")
    sys.stdout.flush()


def out(line: str = "") -> None:
    """Write one line of data to stdout."""
    sys.stdout.write(line + "\n")
