"""Preconditions on output paths, checked before any work so that a failed command leaves nothing behind."""

from __future__ import annotations

import os
from pathlib import Path

from impactctl.cli.common import fail


def check_output_dir(path: Path, option: str = "--out") -> None:
    """Fail (exit 2) unless ``path`` is a writable directory or can be created as one."""
    if path.exists():
        if not path.is_dir():
            fail(2, f"{option} {path} exists and is not a directory", hint="give a directory path")
        if not os.access(path, os.W_OK | os.X_OK):
            fail(2, f"{option} {path} is not writable")
        return
    _check_parent(path, option)


def check_output_file(path: Path, option: str) -> None:
    """Fail (exit 2) unless ``path`` can be written: not a directory, in an existing writable directory."""
    if path.is_dir():
        fail(2, f"{option} {path} is a directory", hint="give a file path")
    if path.exists() and not os.access(path, os.W_OK):
        fail(2, f"{option} {path} is not writable")
    _check_parent(path, option)


def _check_parent(path: Path, option: str) -> None:
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        fail(2, f"{option} {path}: the directory {parent} does not exist", hint=f"mkdir -p {parent}")
    if not os.access(parent, os.W_OK | os.X_OK):
        fail(2, f"{option} {path}: the directory {parent} is not writable")
