"""The one conversion of impactctl values to plain JSON data (``plan --json``, the run report, plan records).

Policy for non-finite values: JSON has no NaN or infinity, so **every non-finite float (NaN, +inf, -inf)
becomes ``null``** (Python ``None``), at any depth, whether it came as a Python float, a numpy scalar or
an element of a numpy array. A caller that must say so (the run report names each replaced value in the
step's ``message``) passes ``on_non_finite``, which is called with the value's path (``steps[1].outcome.
landing_velocity[2]``) and the value. The output therefore always passes ``json.dumps(allow_nan=False)``.

Everything else:

- ``None``, ``bool``, ``int``, ``str``: unchanged; finite floats unchanged.
- numpy arrays and scalars: ``tolist()`` / ``item()``, then as above.
- mappings: dicts with ``str`` keys; lists, tuples and sets: lists (sets in iteration order).
- pydantic models: ``model_dump(mode="python")``; dataclass instances: a dict of their fields.
- paths and any other object: ``str(obj)``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from pathlib import PurePath
from typing import Any

import numpy as np

#: Called with (path, value) for each non-finite float replaced by None.
NonFiniteHook = Callable[[str, float], None]

__all__ = ["NonFiniteHook", "to_jsonable"]


def to_jsonable(obj: Any, *, path: str = "", on_non_finite: NonFiniteHook | None = None) -> Any:
    """``obj`` as plain JSON data (dict, list, str, int, finite float, bool, None); see the module policy.

    Args:
        obj: Any value.
        path: Path of ``obj`` in its document, for ``on_non_finite`` (``"steps[0].outcome"``).
        on_non_finite: Called as ``on_non_finite(path, value)`` for each NaN/inf replaced by None.
    """
    if obj is None or isinstance(obj, (bool, str)):
        return obj
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist(), path=path, on_non_finite=on_non_finite)
    if isinstance(obj, np.generic):
        return to_jsonable(obj.item(), path=path, on_non_finite=on_non_finite)
    if isinstance(obj, int):
        return int(obj)
    if isinstance(obj, float):
        if math.isfinite(obj):
            return float(obj)
        if on_non_finite is not None:
            on_non_finite(path, obj)
        return None
    if isinstance(obj, Mapping):
        return {str(k): to_jsonable(v, path=f"{path}.{k}" if path else str(k), on_non_finite=on_non_finite)
                for k, v in obj.items()}
    if isinstance(obj, (list, tuple, set, frozenset)):
        return [to_jsonable(v, path=f"{path}[{i}]", on_non_finite=on_non_finite) for i, v in enumerate(obj)]
    if isinstance(obj, PurePath):
        return str(obj)
    if hasattr(obj, "model_dump"):  # pydantic
        return to_jsonable(obj.model_dump(mode="python"), path=path, on_non_finite=on_non_finite)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        fields = {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)}
        return to_jsonable(fields, path=path, on_non_finite=on_non_finite)
    return str(obj)
