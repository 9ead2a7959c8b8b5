"""Fidelity families of a grab then a two-arm toss into targets of the cooperative workspace, on and off the
symmetry plane."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from fidelity_common import Context, TaskCase

#: Registered families: name -> generator ``(rng, ctx) -> TaskCase``.
FAMILIES: dict[str, Callable[[np.random.Generator, Context], TaskCase]] = {}
