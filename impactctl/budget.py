"""The one acceleration budget: the share of the joint limits a plan may use.

Minimum-time plans ride their limits, and the 1 kHz tracking QP needs headroom above the plan to correct
errors (it enforces the full limits). One number, the task file's ``planner.acceleration_fraction``
(default :data:`ACCELERATION_SHARE`), sets that share everywhere:

* the planner's acceleration bound, f · a_max (``Sequencer.planning_limits``; every steer, carry and stop);
* the braking leg after a one-arm release, every joint at f · a_max (:mod:`impactctl.planning.braking`,
  the sequencer runs it and the toss skill checks it);
* the tracker's braking margin near a position limit, q̇ ≤ √(2 f a_max d) (``braking_fraction`` of
  :func:`impactctl.sim.tracker.build_tracker`): a plan that brakes at f · a_max towards a limit is
  followed without braking early;
* the jerk of the execution reference, ≤ f · j_max (:mod:`impactctl.sim.reference`), the rest of the
  jerk limit being the tracker's.
"""

from __future__ import annotations

__all__ = ["ACCELERATION_SHARE"]

#: Default share of the joint acceleration (and jerk) limits that plans use (``planner.acceleration_fraction``).
ACCELERATION_SHARE = 0.9
