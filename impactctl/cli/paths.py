"""Preconditions on output paths, checked before any work so that a failed command leaves nothing behind."""

from __future__ import annotations

import os
from pathlib import Path

from impactctl.atomic import discard_partial, make_partial
from impactctl.cli.common import fail
from impactctl.errors import RecordingError


def check_output_dir(path: Path, option: str = "--out") -> None:
    """Fail (exit 2) unless ``path`` is a writable directory or can be created as one."""
    if path.exists():
        if not path.is_dir():
            fail(2, f"{option} {path} exists and is not a directory", hint="give a directory path")
        if not os.access(path, os.W_OK | os.X_OK):
            fail(2, f"{option} {path} is not writable")
        return
    _check_parent(path, option)


def check_writable(path: Path | None, option: str) -> None:
    """Fail with exit code 2 unless a file can be created at ``path`` (tried, then removed); None passes.

    Called for every output path before any work, so a bad path never costs a planning run.
    """
    if path is None:
        return
    try:
        discard_partial(make_partial(path))
    except RecordingError as err:
        fail(2, f"{option}: {err.message}", hint=err.hint or "give a path in a writable directory")


def _check_parent(path: Path, option: str) -> None:
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        fail(2, f"{option} {path}: the directory {parent} does not exist", hint=f"mkdir -p {parent}")
    if not os.access(parent, os.W_OK | os.X_OK):
        fail(2, f"{option} {path}: the directory {parent} is not writable")
