"""PyBullet, imported without its banner, and one headless physics client per process.

``import pybullet`` writes ``pybullet build time: ...`` straight to file descriptor 2 from C, which a
Python-level ``sys.stderr`` redirect cannot catch: the import is done once here with descriptors 1 and 2
pointed at ``/dev/null`` (and C stdio flushed before they are restored). Import PyBullet only through
:func:`load`; later imports are cache hits and print nothing.

A DIRECT client costs ~40 MB of buffers whatever the world holds (PyBullet 3.2.7, glibc ``mallinfo2``:
28.9 MB at ``connect``, 9.5 MB more at its first body — the command and stream buffers; a Panda after that
0.9 MB, 40 parcel boxes 0.4 MB, contacts and stepping 0.1 MB). A world therefore takes its client with
:func:`acquire_client` and gives it back with :func:`release_client`: one headless client is kept per
process (emptied by ``resetSimulation``, which deletes the dynamics world and its bodies and builds a new,
empty one), so a process that simulates many runs (a sweep, the fidelity benchmark, a long task after a
warm-up) allocates those buffers once instead of once per run. GUI clients are never kept.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
import threading
from collections.abc import Iterator
from types import ModuleType

__all__ = ["acquire_client", "load", "release_client"]

_lock = threading.Lock()
#: (process id, client id) of the idle headless client kept for the next world; None when there is none.
_idle: tuple[int, int] | None = None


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


def acquire_client(gui: bool = False) -> int:
    """A PyBullet client for a new world: the process's idle headless client (emptied), a new DIRECT one,
    or a new GUI one; a negative id when PyBullet cannot connect. Give it back with :func:`release_client`."""
    global _idle
    p = load()
    if not gui:
        with _lock:
            kept, _idle = _idle, None
        if kept is not None and kept[0] == os.getpid():  # a forked child never shares its parent's client
            p.resetSimulation(physicsClientId=kept[1])
            return kept[1]
    return int(p.connect(p.GUI if gui else p.DIRECT))


def release_client(client: int) -> None:
    """Give back a client from :func:`acquire_client`: the first idle headless one is kept (emptied) for the
    next world, any other is disconnected."""
    global _idle
    p = load()
    keep = False
    with _lock:
        if _idle is None and p.getConnectionInfo(client).get("connectionMethod") == p.DIRECT:
            _idle, keep = (os.getpid(), client), True
    if keep:
        p.resetSimulation(physicsClientId=client)  # the world's bodies and constraints go now, not at reuse
    else:
        p.disconnect(physicsClientId=client)
