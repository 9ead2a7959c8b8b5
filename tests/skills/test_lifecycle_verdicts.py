"""The reaching skills' via-point verdict (skills/lifecycle.via_point_problems), which decides exit 1 for a
move or pick whose arm could not track the plan."""

from __future__ import annotations

import math

from impactctl.skills.lifecycle import VIA_POINT_TOLERANCE_M, TrackingStats, via_point_problems


def _stats(*, via_point_error_m: float | None, max_error_rad: float = 0.146) -> TrackingStats:
    return TrackingStats(max_position_error_rad=max_error_rad, max_velocity_error_rad_s=0.3,
                         via_point_position_error_m=via_point_error_m, via_point_velocity_error_m_s=None)


def test_a_via_point_missed_by_more_than_the_tolerance_is_a_failure_naming_the_error():
    stats = _stats(via_point_error_m=0.138, max_error_rad=0.146)
    (problem,) = via_point_problems(stats)
    assert "missed its via-point by 0.138 m (> 0.010 m)" in problem
    assert "max joint error 0.146 rad" in problem


def test_a_via_point_within_the_tolerance_or_unmeasured_passes():
    assert via_point_problems(_stats(via_point_error_m=0.5 * VIA_POINT_TOLERANCE_M)) == []
    assert via_point_problems(_stats(via_point_error_m=VIA_POINT_TOLERANCE_M)) == []
    assert via_point_problems(_stats(via_point_error_m=None)) == []
    assert via_point_problems(_stats(via_point_error_m=math.nan)) == []


def test_the_tolerance_is_a_parameter():
    assert via_point_problems(_stats(via_point_error_m=0.004), tolerance_m=0.003) != []
    assert via_point_problems(_stats(via_point_error_m=0.004), tolerance_m=0.005) == []
