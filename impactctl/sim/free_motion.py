"""Which ticks of a run are free motion: an arm that touches nothing but the object its suction cup holds.

The tracking QP's own quality is measured there; a contact (a pad hitting a parcel, two pads squeezing
one, a suction cup snapping onto one) disturbs the arm on purpose and is judged by the skill's outcome
instead. From the plan's events, per arm:

* ``impact`` at t: not free on [t, t + ``CONTACT_RECOVERY_S``] — the velocity jump of an impact (up to
  ~1 rad/s) decays with the tracker's gains (K_s = 400 s⁻², K_d = 40 s⁻¹: (1 + ω t) e^{−ω t}, ω = 20 s⁻¹,
  below 1 % after 0.33 s);
* ``contact`` at t (two pads): not free from t until the object's ``release`` + ``CONTACT_RECOVERY_S``
  (the squeeze, the lift and the carry form a closed chain through the parcel);
* ``attach`` at t (suction): not free on [t, t + ``ATTACH_SETTLE_S``] (the cup's constraint snaps the
  object into the planned grasp, the model gets the payload at once);
* ``release`` of a suction-held object, and carrying it: free (the payload is in the tracker's model).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from impactctl.plan_types import TimedEvent

__all__ = ["ATTACH_SETTLE_S", "CONTACT_RECOVERY_S", "free_motion_mask"]

#: Time after an impact, or after the release that ends a pads' contact, that is not free motion [s].
CONTACT_RECOVERY_S = 0.4
#: Time after a suction attach that is not free motion [s].
ATTACH_SETTLE_S = 0.02


def _window(mask: np.ndarray, cols: np.ndarray, t0: float, t1: float, dt: float) -> None:
    i0 = max(int(math.floor(t0 / dt + 1e-9)), 0)
    i1 = mask.shape[0] if not math.isfinite(t1) else min(int(math.ceil(t1 / dt - 1e-9)) + 1, mask.shape[0])
    if i1 > i0:
        mask[i0:i1, cols[:, None]] = False


def free_motion_mask(events: Sequence[TimedEvent], slices: Mapping[str, slice], ticks: int, n: int,
                     dt: float) -> np.ndarray:
    """(ticks, n) booleans: True where the joint's arm is in free motion (module doc)."""
    mask = np.ones((ticks, n), dtype=bool)
    releases = sorted((e for e in events if e.kind == "release"), key=lambda e: e.time_s)
    for ev in events:
        arms = [a for a in ev.robots if a in slices]
        if not arms:
            continue
        cols = np.concatenate([np.arange(slices[a].start, slices[a].stop) for a in arms])
        if ev.kind == "impact":
            _window(mask, cols, ev.time_s, ev.time_s + CONTACT_RECOVERY_S, dt)
        elif ev.kind == "contact":
            end = next((r.time_s for r in releases if r.object == ev.object and r.time_s >= ev.time_s), math.inf)
            _window(mask, cols, ev.time_s, end + CONTACT_RECOVERY_S, dt)
        elif ev.kind == "attach":
            _window(mask, cols, ev.time_s, ev.time_s + ATTACH_SETTLE_S, dt)
    return mask
