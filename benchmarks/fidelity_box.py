"""Fidelity families of tilting a box by one impulse (sizes, masses and frictions a user would have)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from fidelity_common import Context, TaskCase

#: Registered families: name -> generator ``(rng, ctx) -> TaskCase``.
FAMILIES: dict[str, Callable[[np.random.Generator, Context], TaskCase]] = {}
