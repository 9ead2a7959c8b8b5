"""Atomic file output: write under a temporary name in the target directory, rename on success.

A reader never sees a half-written file under the final name: the data goes to
``.<name>.partial-XXXX`` next to ``path`` and is moved onto ``path`` with :func:`os.replace` (atomic on
POSIX within one file system) only when the writer finished cleanly. On any exception, the temporary
file is deleted and whatever was at ``path`` before is left untouched.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from impactctl.errors import RecordingError


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def make_partial(path: str | Path) -> Path:
    """Create an empty temporary file ``.<name>.partial-XXXX`` next to ``path`` and return its path.

    Raises:
        RecordingError: The directory does not exist or is not writable.
    """
    final = Path(path)
    if final.name in ("", ".", ".."):
        raise RecordingError(f"{path}: not a file name")
    directory = final.parent
    if not directory.is_dir():
        raise RecordingError(f"{final}: directory {directory} does not exist", hint="create it first")
    if final.is_dir():
        raise RecordingError(f"{final} is a directory", hint="give a file name")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{final.name}.partial-", dir=directory)
    except OSError as exc:
        raise RecordingError(f"{final}: cannot create a file in {directory}: {exc.strerror}") from exc
    os.close(fd)
    # mkstemp creates 0600; give the result the permissions an ordinary open() would.
    os.chmod(tmp, 0o666 & ~_umask())
    return Path(tmp)


def commit_partial(tmp: str | Path, path: str | Path) -> None:
    """Move the finished temporary file onto ``path`` (atomic); delete it if that fails."""
    try:
        os.replace(tmp, path)
    except OSError as exc:
        discard_partial(tmp)
        raise RecordingError(f"{path}: cannot move the finished file into place: {exc.strerror}") from exc


def discard_partial(tmp: str | Path) -> None:
    """Delete a temporary file (no error if it is already gone)."""
    try:
        os.unlink(tmp)
    except FileNotFoundError:
        pass


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path to write to; it becomes ``path`` only if the block exits normally.

    Example::

        with atomic_path("plan.json") as tmp:
            tmp.write_text(text)

    Raises:
        RecordingError: The directory does not exist or the final rename failed.
    """
    tmp = make_partial(path)
    try:
        yield tmp
    except BaseException:
        discard_partial(tmp)
        raise
    commit_partial(tmp, path)


def atomic_write_text(path: str | Path, text: str, encoding: str = "utf-8") -> None:
    """Write ``text`` to ``path`` atomically (flushed and fsynced before the rename)."""
    if not isinstance(text, str):
        raise RecordingError(f"{path}: expected text, got {type(text).__name__}")
    with atomic_path(path) as tmp:
        with open(tmp, "w", encoding=encoding) as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
