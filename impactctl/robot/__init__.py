"""Robot descriptions, kinematics, IK, symbolic FK and collision checking.

``load_robot``, ``Cell`` and ``Arm`` import Pinocchio lazily, so ``impactctl.robot.description`` (used by
``impactctl validate``) stays light.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from impactctl.robot.cell import Cell, load_robot
    from impactctl.robot.ik import TwistSolution
    from impactctl.robot.model import Arm

__all__ = ["Arm", "Cell", "TwistSolution", "load_robot", "load_description"]

_LAZY = {"Cell": "impactctl.robot.cell", "load_robot": "impactctl.robot.cell", "Arm": "impactctl.robot.model",
         "TwistSolution": "impactctl.robot.ik", "load_description": "impactctl.robot.description"}


def __getattr__(name: str) -> object:
    if name in _LAZY:
        import importlib
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'impactctl.robot' has no attribute {name!r}")
