"""Fidelity families of two-arm grabs of parcels 10-30 cm, up to 2 kg."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from fidelity_common import Context, TaskCase

#: Registered families: name -> generator ``(rng, ctx) -> TaskCase``.
FAMILIES: dict[str, Callable[[np.random.Generator, Context], TaskCase]] = {}
