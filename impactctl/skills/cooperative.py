"""Dual-arm carrying for the skills: the carry planner lives in :mod:`impactctl.planning.carry`."""

from __future__ import annotations

from impactctl.planning.carry import CarryLimits, CarryResult, FollowMemo, ObjectTarget, carry

__all__ = ["CarryLimits", "CarryResult", "FollowMemo", "ObjectTarget", "carry"]
