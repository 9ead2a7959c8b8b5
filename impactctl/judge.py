"""Judging a simulated run: each step's measured outcome against the tolerances of its step.

The simulation measures; this module decides ``ok`` / ``failed`` per step (exit code 1 when any step
failed) and says by how much a tolerance was missed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from impactctl.report import StepMeasurement

#: Largest tool position error at a move/pick via-point for the step to count as reached [m] (an impact
#: skill's via-point error is not judged: its contact can come early, its outcome is what counts).
VIA_POINT_TOLERANCE_M = 0.01
#: Largest first-contact time difference of the two pads for a grab to count as simultaneous [s].
GRAB_ARRIVAL_TOLERANCE_S = 2e-3


def _finite(x) -> bool:
    return x is not None and all(math.isfinite(float(v)) for v in np.atleast_1d(np.asarray(x, dtype=float)))


def judge_step(step, measured_outcome: dict[str, Any], prediction: dict[str, Any],
               tracking: dict[str, Any] | None = None) -> tuple[str, str]:
    """(status, message) of one step from its task-file step, the measured outcome, the prediction and
    the tracking numbers."""
    skill = step.skill
    problems: list[str] = []
    if skill in ("move", "pick") and tracking is not None:
        err = tracking.get("via_point_position_error_m")
        if _finite(err) and err > VIA_POINT_TOLERANCE_M:
            problems.append(f"the tool missed its via-point by {err:.3f} m (> {VIA_POINT_TOLERANCE_M:.3f} m): "
                            f"the arm could not track the plan (max joint error "
                            f"{tracking.get('max_position_error_rad', float('nan')):.3f} rad)")
    if skill == "toss":
        err = measured_outcome.get("landing_error_m")
        if not _finite(err):
            problems.append("the object never descended through the target height")
        elif err > step.tolerance_m:
            problems.append(f"landing error {err:.3f} m > tolerance {step.tolerance_m:.3f} m")
        v_des = prediction.get("desired_landing_velocity")
        v = measured_outcome.get("landing_velocity")
        if v_des is not None and _finite(v):
            s_des, s = float(np.linalg.norm(v_des)), float(np.linalg.norm(v))
            rel = abs(s - s_des) / max(s_des, 1e-9)
            if rel > step.speed_tolerance:
                problems.append(f"landing speed {s:.3f} m/s is {100 * rel:.1f} % from {s_des:.3f} m/s "
                                f"(tolerance {100 * step.speed_tolerance:.0f} %)")
    elif skill == "box":
        if not measured_outcome.get("tilted"):
            tilt = measured_outcome.get("final_tilt_rad")
            got = f"{tilt:.3f} rad" if _finite(tilt) else "unknown"
            problems.append(f"the parcel did not tilt onto the next face (final tilt {got}, desired "
                            f"{step.tilt:.3f} rad)")
    elif skill == "grab":
        dt = measured_outcome.get("arrival_time_difference_s")
        if not _finite(dt):
            problems.append("both pads did not touch the parcel")
        elif dt > GRAB_ARRIVAL_TOLERANCE_S:
            problems.append(f"arrival time difference {1e3 * dt:.1f} ms > {1e3 * GRAB_ARRIVAL_TOLERANCE_S:.0f} ms")
        if not measured_outcome.get("held"):
            problems.append("the parcel was not held for 1 s of lifting")
    return ("failed", "; ".join(problems)) if problems else ("ok", "")


@dataclass(frozen=True)
class SimulatedRun:
    """The judged run handed to the report: per-step measurements and the simulated time [s]."""

    steps: list[StepMeasurement]
    simulated_time_s: float


def measurements(task, plan, sim_result) -> list[StepMeasurement]:
    """Per-step :class:`StepMeasurement` (tracking, outcome, status) for :func:`impactctl.report.run_report`."""
    records = {s.index: s for s in plan.steps}
    out = []
    for r in sim_result.steps:
        step = task.steps[r.index]
        tracking = r.tracking.to_dict()
        status, message = judge_step(step, r.outcome, records[r.index].prediction, tracking)
        out.append(StepMeasurement(index=r.index, tracking=tracking, outcome=dict(r.outcome),
                                   status=status, message=message))
    return out
