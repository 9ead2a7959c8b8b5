"""The one JSON converter and its policy: every non-finite float becomes null, and the caller can be told."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from impactctl.jsonable import to_jsonable


@dataclass(frozen=True)
class _Point:
    xyz: np.ndarray
    label: str


def test_numpy_dataclasses_paths_become_plain_json():
    value = {"p": _Point(np.array([1.0, 2.0, 3.0]), "a"), 3: (np.float32(0.5), np.int64(7), np.bool_(True)),
             "where": Path("x/y.yaml"), "s": {1}}
    assert to_jsonable(value) == {"p": {"xyz": [1.0, 2.0, 3.0], "label": "a"}, "3": [0.5, 7, True],
                                  "where": "x/y.yaml", "s": [1]}
    assert type(to_jsonable(np.int64(7))) is int and type(to_jsonable(np.bool_(False))) is bool


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, np.float64("nan"), np.float32("inf")])
def test_every_non_finite_float_is_null(bad):
    out = to_jsonable({"a": [1.0, bad], "b": np.array([[bad, 2.0]])})
    assert out == {"a": [1.0, None], "b": [[None, 2.0]]}
    json.dumps(out, allow_nan=False)


def test_the_hook_is_told_the_path_of_each_replaced_value():
    seen: list[tuple[str, float]] = []
    to_jsonable({"outcome": {"v": np.array([0.0, np.nan]), "t": math.inf}}, path="steps[1]",
                on_non_finite=lambda path, v: seen.append((path, v)))
    assert [p for p, _ in seen] == ["steps[1].outcome.v[1]", "steps[1].outcome.t"]
    assert math.isnan(seen[0][1]) and seen[1][1] == math.inf
