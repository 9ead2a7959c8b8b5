"""Settled objects leave the dynamics: a parcel that is done with and at rest is made static.

A long task leaves every tossed parcel in the world; a pile of them in a bin keeps settling (its contacts
are solved every tick and it rarely falls asleep), so without this the cost of a tick grows with the
number of parcels handled so far and the run's time with the square of its number of steps.

An object is **frozen** (:meth:`impactctl.sim.world.SimWorld.freeze`: mass 0, a static body at the pose
where it lies) when all of these hold:

* it is done with: at least one planned event names it, the last of them is past (a release counts
  when the suction cup really lets go, ``release_delay_s`` after the command), no arm holds it, squeezes
  it or is about to grasp it, and no tool–object collision pair of it is still switched off;
* it has been judged: the monitor of every step whose events name it is ``done``;
* it is at rest: speed below ``REST_SPEED_M_S`` and angular speed below ``REST_ANGULAR_RAD_S`` at every
  check (every ``CHECK_EVERY_TICKS`` ticks) for ``REST_S`` (the box monitor's "settled" bounds).

A frozen object stays exactly where it was frozen and still collides: a later parcel landing on it rests
on it, but does not push it. Objects no event names (scenery parcels never handled) stay dynamic; at
rest they sleep until something touches them.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from impactctl.plan_types import TimedEvent
from impactctl.skills.lifecycle import Monitor
from impactctl.skills.payloads import release_delay_s

#: At rest: speed [m/s] and angular speed [rad/s] below these ...
REST_SPEED_M_S = 0.01
REST_ANGULAR_RAD_S = 0.05
#: ... at every check for this long [s].
REST_S = 0.2
#: Ticks between two checks (the objects' velocities are read only then).
CHECK_EVERY_TICKS = 20

__all__ = ["CHECK_EVERY_TICKS", "REST_ANGULAR_RAD_S", "REST_S", "REST_SPEED_M_S", "FrozenObject", "SettledFreezer"]


@dataclass(frozen=True)
class FrozenObject:
    """An object made static at ``time_s`` [s], at ``position`` [m] and ``quaternion`` (x, y, z, w)."""

    name: str
    time_s: float
    position: tuple[float, float, float]
    quaternion: tuple[float, float, float, float]


class SettledFreezer:
    """Decides, every ``CHECK_EVERY_TICKS`` ticks, which handled objects to freeze (module doc)."""

    def __init__(self, events: Sequence[TimedEvent], monitors: Mapping[int, Monitor]) -> None:
        self._monitors = monitors
        self._last: dict[str, float] = {}  # object -> time of its last event [s] (releases: when the cup lets go)
        self._steps: dict[str, set[int]] = {}  # object -> the steps whose events name it
        for ev in events:
            if ev.object is None:
                continue
            t = ev.time_s + (float(release_delay_s(ev.data)) if ev.kind == "release" else 0.0)
            self._last[ev.object] = max(self._last.get(ev.object, -math.inf), t)
            self._steps.setdefault(ev.object, set()).add(ev.step_index)
        self._rest_since: dict[str, float] = {}
        self.frozen: list[FrozenObject] = []

    def update(self, t: float, world: Any, busy: Collection[str]) -> None:
        """Freeze the objects done with, judged and at rest at time ``t`` [s] (call every
        ``CHECK_EVERY_TICKS`` ticks); ``busy``: objects an arm holds, squeezes or is about to grasp."""
        for name in [n for n, last in self._last.items() if last <= t and n not in busy and n in world.objects]:
            if name in world.frozen or not self._judged(name):
                continue
            v, w = world.object_velocity(name)
            if math.hypot(*v) >= REST_SPEED_M_S or math.hypot(*w) >= REST_ANGULAR_RAD_S:
                self._rest_since.pop(name, None)
                continue
            since = self._rest_since.setdefault(name, t)
            if t - since >= REST_S - 1e-9:
                pos, quat = world.object_pose(name)
                world.freeze(name)
                self.frozen.append(FrozenObject(name, t, (float(pos[0]), float(pos[1]), float(pos[2])),
                                                (float(quat[0]), float(quat[1]), float(quat[2]), float(quat[3]))))
                del self._last[name]

    def _judged(self, name: str) -> bool:
        return all(self._monitors[i].done for i in self._steps[name] if i in self._monitors)
