"""PyBullet, imported without its banner.

``import pybullet`` writes ``pybullet build time: ...`` straight to file descriptor 2 from C, which a
Python-level ``sys.stderr`` redirect cannot catch: the import is done once here with descriptors 1 and 2
pointed at ``/dev/null`` (and C stdio flushed before they are restored). Import PyBullet only through
:func:`load`; later imports are cache hits and print nothing.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
from collections.abc import Iterator
from types import ModuleType

__all__ = ["load", "quiet"]


@contextlib.contextmanager
def _silenced_fds() -> Iterator[None]:
    """Descriptors 1 and 2 on /dev/null inside the block (C-level output included)."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    null = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(null, 1)
        os.dup2(null, 2)
        yield
    finally:
        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None).fflush(None)
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (*saved, null):
            os.close(fd)


@contextlib.contextmanager
def quiet() -> Iterator[None]:
    """A PyBullet call's C-level output (``loadURDF`` with ``URDF_MERGE_FIXED_LINKS`` prints every link it
    merges to descriptor 1) kept off the process's stdout and stderr; as is where they cannot be redirected."""
    with contextlib.ExitStack() as stack:
        with contextlib.suppress(OSError):  # no descriptor to redirect (an embedded interpreter)
            stack.enter_context(_silenced_fds())
        yield


def load() -> ModuleType:
    """The ``pybullet`` module, imported (the first time) with its banner suppressed."""
    if "pybullet" in sys.modules:
        return sys.modules["pybullet"]
    try:
        with _silenced_fds():
            import pybullet
    except OSError:  # no descriptor to redirect (an embedded interpreter): import as is
        import pybullet
    return pybullet
