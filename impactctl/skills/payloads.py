"""Typed payloads the stages hand each other: what an event needs in the simulation, where a carry goes.

A skill puts an event's payload on the via-point that fires it (:attr:`ViaPoint.event_data`); the
sequencer copies it onto the :class:`~impactctl.plan_types.TimedEvent`; the simulation reads its fields.
A misspelt field is an ``AttributeError`` at once, not a silently missing dict key.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class AttachData:
    """``attach``: per holding arm, the planned object pose in its tool frame (4x4)."""

    tool_T_object: Mapping[str, np.ndarray]


@dataclass(frozen=True)
class ContactData:
    """``contact`` (a squeezing grasp): each pad's normal force [N] and, per arm, the pad's inward normal
    (world axes at the contact; oriented into the object) and contact point [m]."""

    squeeze_force: float
    normals: Mapping[str, np.ndarray]
    contact_points: Mapping[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.squeeze_force) and self.squeeze_force >= 0):
            raise ValueError(f"squeeze_force = {self.squeeze_force} N must be finite and >= 0")


@dataclass(frozen=True)
class ReleaseData:
    """``release``: the command is issued this long before the planned release instant [s] (the suction
    cup's delay); the object leaves the tool at the via-point time."""

    release_delay_s: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.release_delay_s) and self.release_delay_s >= 0):
            raise ValueError(f"release_delay_s = {self.release_delay_s} s must be finite and >= 0")


@dataclass(frozen=True)
class ImpactData:
    """``impact``: the planned impact point [m] and tool velocity there [m/s] (recorded, no mode switch)."""

    impact_point: np.ndarray
    tool_velocity: np.ndarray


EventData = AttachData | ContactData | ReleaseData | ImpactData


def release_delay_s(data: EventData | None) -> float:
    """How long after its command a release lets go [s]: the :class:`ReleaseData` delay, 0 without one."""
    return data.release_delay_s if isinstance(data, ReleaseData) else 0.0


__all__ = ["AttachData", "ContactData", "EventData", "ImpactData", "ReleaseData", "release_delay_s"]
