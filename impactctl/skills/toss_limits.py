"""What a toss could not do as asked: the binding limit of a release state and the step's warnings.

A release state (eq. 12's optimum) that misses the requested landing velocity or orientation is pinned
against some limit of the NLP's constraints; :func:`binding_limit` names the tightest one, so that a
warning says what to change ("tool speed 1.7 m/s").
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from impactctl.errors import InfeasibleSkill
from impactctl.skills.ballistics import rigid_body_orientation
from impactctl.skills.toss_nlp import Q_MARGIN, QD_FRACTION, ROOM_FRACTION
from impactctl.types import JointLimits, JointState

if TYPE_CHECKING:
    from impactctl.robot.model import Arm
    from impactctl.skills.toss_release import ReleaseCandidate

#: A constraint counts as binding when the state uses at least this fraction of it.
BINDING_FRACTION = 0.98
#: Default orientation weight w2 of eq. 12 when ``target.rpy`` is given and the weight is not set.
DEFAULT_ORIENTATION_WEIGHT = 100.0
#: Predicted landing orientations farther than this from ``target.rpy`` are warned about [rad].
ORIENTATION_WARN_RAD = 0.1

#: Release errors the landing orientation is judged robust against: the parcel's orientation at the release
#: off by ``SIGMA_R`` and its angular velocity by ``SIGMA_W`` (growing with the flight time t):
#: margin = σ_R + σ_w t [rad]. (A late release turns the parcel on with the tool's own angular velocity: no
#: first-order orientation error.) Measured on the fidelity benchmark: predicted vs landed 0.001-0.009 rad
#: for flights of 0.1-0.3 s.
SIGMA_R = 0.005  # [rad]
SIGMA_W = 0.03  # [rad/s]

__all__ = ["DEFAULT_ORIENTATION_WEIGHT", "ORIENTATION_REFUSAL", "ORIENTATION_WARN_RAD", "SIGMA_R", "SIGMA_W",
           "OrientationFilter", "binding_limit", "orientation_error_rad", "orientation_margin_rad"]
#: How a candidate refused by :class:`OrientationFilter` is reported (the start of its refusal).
ORIENTATION_REFUSAL = "landing orientation"


def _joint(lim: JointLimits, k: int) -> str:
    return lim.names[k] if lim.names else f"joint {k + 1}"


def binding_limit(arm: Arm, state: JointState, tool_twist: np.ndarray) -> str:
    """The tightest constraint of a one-arm release state, as a phrase ("tool speed 1.7 m/s")."""
    lim = arm.limits
    q, qd = np.asarray(state.q, float), np.asarray(state.qd, float)
    usage: list[tuple[float, str]] = [
        (float(np.linalg.norm(tool_twist[:3])) / arm.ee_v_max, f"tool speed {arm.ee_v_max:g} m/s"),
        (float(np.linalg.norm(tool_twist[3:])) / arm.ee_w_max, f"tool angular speed {arm.ee_w_max:g} rad/s"),
    ]
    for k in range(q.size):
        vmax = QD_FRACTION * lim.v_max[k]
        usage.append((abs(qd[k]) / vmax, f"{_joint(lim, k)} speed {vmax:.2f} rad/s ({QD_FRACTION:g} of its limit)"))
        room = qd[k] * abs(qd[k]) / (2.0 * ROOM_FRACTION * lim.a_max[k])
        lo, hi = lim.q_min[k] + Q_MARGIN, lim.q_max[k] - Q_MARGIN
        span = 0.5 * (hi - lo)
        mid = 0.5 * (hi + lo)
        reach = max(abs(q[k] + room - mid), abs(q[k] - room - mid)) / span
        what = "braking room" if abs(room) > 1e-6 else "position limit"
        usage.append((reach, f"{_joint(lim, k)} {what} (stops at its position limit)"))
    frac, name = max(usage)
    if frac < BINDING_FRACTION:
        return "no limit is binding: the landing position's weight wins"
    return name


def orientation_error_rad(R_desired: np.ndarray, R: np.ndarray) -> float:
    """Angle of the rotation between two orientations [rad] (the ||e_o|| of eq. 11 is sin of half of it)."""
    c = (float(np.trace(np.asarray(R_desired).T @ np.asarray(R))) - 1.0) / 2.0
    return float(np.arccos(np.clip(c, -1.0, 1.0)))


def orientation_margin_rad(flight_time_s: float) -> float:
    """How far the landing orientation may drift from its prediction under the release errors ``SIGMA_R``
    and ``SIGMA_W`` (σ_R + σ_w t) [rad]: a candidate must land this much inside
    ``orientation_tolerance_rad``."""
    return SIGMA_R + SIGMA_W * float(flight_time_s)


@dataclass
class OrientationFilter:
    """Refuses release candidates whose predicted landing orientation (eq. 10) is not within ``tolerance``
    [rad] of ``R_desired`` by at least :func:`orientation_margin_rad`; remembers the refused ones'
    (error, margin) for :meth:`error`."""

    R_desired: np.ndarray
    tolerance: float
    inertia: np.ndarray
    misses: list[tuple[float, float]] = field(default_factory=list)

    def refusal(self, cand: ReleaseCandidate) -> str | None:
        """None when the candidate lands within the tolerance with the margin, else why not."""
        R = cand.landing_rotation if cand.landing_rotation is not None else rigid_body_orientation(
            cand.object_pose[:3, :3], cand.object_twist[3:], self.inertia, cand.landing.time_s, steps=100).rotation
        err = orientation_error_rad(self.R_desired, R)
        margin = orientation_margin_rad(cand.landing.time_s)
        if err + margin <= self.tolerance:
            return None
        self.misses.append((err, margin))
        return f"{ORIENTATION_REFUSAL} {err:.3f} rad (+ {margin:.3f} rad) from target.rpy"

    def error(self, obj: str) -> InfeasibleSkill:
        """The refusal of a step whose every candidate missed the orientation, naming the best."""
        err, margin = min(self.misses, key=sum)
        return InfeasibleSkill(
            f"no release lands {obj} within orientation_tolerance_rad = {self.tolerance:.3f} rad of target.rpy: "
            f"the best of {len(self.misses)} candidates lands {err:.3f} rad from it, {margin:.3f} rad more under "
            "release errors", hint="give a target.rpy closer to how the parcel flies, a larger "
            "orientation_tolerance_rad, or omit target.rpy", condition="landing orientation", field="target.rpy")
