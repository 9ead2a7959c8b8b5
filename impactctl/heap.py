"""Give the C heap's freed pages back to the operating system after a plan.

Planning builds native collision structures (Pinocchio/Coal geometry data and broad-phase managers, growing
with the objects in the world; :mod:`impactctl.planning.world_model` caches a few per plan). The sequencer
frees them when a plan ends, but glibc's allocator keeps freed chunks in its arenas, so the resident set a long
task's simulation runs with would still hold them. ``malloc_trim(0)`` returns those pages; where the C library
has no ``malloc_trim`` (macOS, musl, Windows) this is a no-op.
"""

from __future__ import annotations

import ctypes
import ctypes.util
from functools import lru_cache
from typing import Any

__all__ = ["trim_heap"]


@lru_cache(maxsize=1)
def _malloc_trim() -> Any | None:
    """glibc's ``malloc_trim``, or None where the C library has none."""
    name = ctypes.util.find_library("c")
    if name is None:
        return None
    try:
        return getattr(ctypes.CDLL(name), "malloc_trim", None)
    except OSError:
        return None


def trim_heap() -> bool:
    """Release the C heap's free pages to the operating system; True when the C library did (glibc)."""
    trim = _malloc_trim()
    return bool(trim(0)) if trim is not None else False
