"""The grab judges its tracking over its own step; a later step that moves the held parcel is reported apart."""

from __future__ import annotations

import numpy as np

from impactctl.skills.grab_outcome import GrabMonitor
from impactctl.skills.lifecycle import ArmView


class View:
    """Both pads touch the parcel; each arm's joint error |q - q_ref| is ``error`` (set per sample)."""

    def __init__(self) -> None:
        self.error = 0.0

    def arm(self, name: str) -> ArmView:
        q_ref = np.zeros(7)
        return ArmView(q_ref + self.error, np.zeros(7), np.zeros(3), np.zeros(3), q_ref)

    def tool_contacts(self, arm: str, obj: str) -> int:
        return 1

    def tool_normal_force(self, arm: str, obj: str) -> float:
        return 20.0

    def object_pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        return np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0])


def test_tracking_after_the_grab_step_is_carried_not_held() -> None:
    mon = GrabMonitor("parcel", ("left", "right"), 0.0, 20.0, settle_s=0.1, t_end=1.0)
    view = View()
    for k in range(0, 1500):
        t = k * 1e-3
        if k == 500:
            mon.on_lift(t)
        view.error = 0.05 if t < 0.1 else (0.004 if t <= 1.0 else 0.012)  # impact, the grab's lift, a run-up
        mon.sample(t, view)
    out = mon.result()
    assert out.impact_transient_error_rad == 0.05
    assert out.hold_tracking_error_rad == 0.004
    assert out.carried_tracking_error_rad == 0.012
    assert out.pad_normal_force_n == [20.0, 20.0]


def test_a_hold_that_ends_within_the_step_reports_no_carried_error() -> None:
    mon = GrabMonitor("parcel", ("left", "right"), 0.0, 20.0, settle_s=0.1, t_end=2.0)
    view = View()
    for k in range(0, 1500):
        if k == 500:
            mon.on_lift(k * 1e-3)
        view.error = 0.003
        mon.sample(k * 1e-3, view)
    assert mon.result().carried_tracking_error_rad is None
    assert mon.result().hold_tracking_error_rad == 0.003
