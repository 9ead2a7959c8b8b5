"""The wheel ships every subpackage: pyproject.toml lists packages explicitly (robots/ is mapped into the
package), so a subpackage missing from the list would work in the editable install and fail when installed."""

from __future__ import annotations

import tomllib
from pathlib import Path

ROOT = Path(__file__).parents[1]


def test_every_subpackage_is_listed_in_pyproject() -> None:
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / "impactctl").rglob("__init__.py")}
    assert found - listed == set(), "add these to [tool.setuptools] packages"
    assert listed - found == {"impactctl.robots"}  # robots/ is mapped to impactctl.robots
