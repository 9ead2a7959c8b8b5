"""Skill outcomes measured in the simulation (DESIGN.md §4), one monitor per step.

Every monitor is fed the simulation's 1 kHz samples by the runner (:meth:`update`) and produces a frozen
result (:meth:`result`), whose ``to_dict`` gives the run report's measured fields:

* toss — *landing* is the instant the object's CoM descends through ``target.position[2]`` (after its
  release); position and velocity are interpolated linearly between the two samples that bracket the
  crossing; ``landing_error_m`` = ‖CoM − target‖ then. A target at the CoM's resting height may never be
  crossed (contact slop keeps the CoM a hair above it): a first touchdown within ``LANDING_SLACK_M`` above
  the target height counts as the landing then (the last descending sample).
* box — ``final_tilt_rad`` is the parcel's rotation about the pivot axis (the twist angle of its relative
  rotation since the start of the step) once it has settled: linear speed < ``SETTLE_SPEED`` and angular
  speed < ``SETTLE_RATE`` for ``SETTLE_HOLD_S``, or ``settle_time_s`` after the impact at the latest;
  ``tilted`` = |final − desired| ≤ the tolerance.
* grab — ``arrival_time_difference_s`` = |t₁ − t₂| of the first PyBullet contact point between each arm's
  hand/finger links and the object; ``held`` = during ``HOLD_CHECK_S`` of lifting the object keeps its
  offset from the midpoint of the two tool points within ``HOLD_TOLERANCE_M`` and both arms still touch it.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

#: Toss: a first touchdown (vertical velocity turning from < 0 to >= 0) this close above the target
#: height also counts as the landing, for targets at the resting height of the CoM [m].
LANDING_SLACK_M = 0.005
#: Box settling: linear speed [m/s], angular speed [rad/s], for this long [s].
SETTLE_SPEED = 0.01
SETTLE_RATE = 0.05
SETTLE_HOLD_S = 0.2
#: Default tolerance on the final tilt when the plan gives none [rad].
TILT_TOLERANCE_RAD = 0.15
#: Grab: lifting time checked [s] and allowed drift of the object relative to the tools [m].
HOLD_CHECK_S = 1.0
HOLD_TOLERANCE_M = 0.02


def _jsonable(d: dict) -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, np.ndarray):
            v = v.tolist()
        elif isinstance(v, (np.floating, np.bool_)):
            v = v.item()
        out[k] = v
    return out


@dataclass(frozen=True)
class TossOutcome:
    """Measured toss outcome: landing CoM position [m], distance to the target [m], CoM velocity [m/s]."""

    landing_position: np.ndarray | None
    landing_error_m: float | None
    landing_velocity: np.ndarray | None
    landing_time_s: float | None
    released_at_s: float | None
    release_position: np.ndarray | None = None
    release_velocity: np.ndarray | None = None

    def to_dict(self) -> dict:
        return _jsonable(asdict(self))


@dataclass(frozen=True)
class BoxOutcome:
    """Measured boxing outcome: final rotation about the pivot axis [rad], success, settling."""

    final_tilt_rad: float | None
    tilted: bool
    settled: bool
    settle_time_s: float | None

    def to_dict(self) -> dict:
        return _jsonable(asdict(self))


@dataclass(frozen=True)
class GrabOutcome:
    """Measured grab outcome: |Δt| of the two first contacts [s], whether the lift held the parcel."""

    arrival_time_difference_s: float | None
    contact_times_s: dict
    held: bool
    max_slip_m: float | None
    impact_velocities_m_s: list | None = None  # tool speed per arm at its first contact [m/s]

    def to_dict(self) -> dict:
        return _jsonable(asdict(self))


def twist_angle(quat_rel, axis) -> float:
    """Rotation angle [rad] of the (x, y, z, w) quaternion about the unit ``axis`` (swing–twist), in (−π, π]."""
    v = np.asarray(quat_rel[:3], dtype=float)
    w = float(quat_rel[3])
    return 2.0 * math.atan2(float(np.dot(v, axis)), w) if (abs(w) + abs(np.dot(v, axis))) > 0 else 0.0


def quat_mul(a, b) -> np.ndarray:
    """Hamilton product of (x, y, z, w) quaternions."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array([aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz])


def quat_conj(a) -> np.ndarray:
    return np.array([-a[0], -a[1], -a[2], a[3]])


class TossMonitor:
    """Detects the landing crossing of a tossed object (after its release)."""

    def __init__(self, obj: str, target_position) -> None:
        self.obj = obj
        self.target = np.asarray(target_position, dtype=float)
        self.released_at: float | None = None
        self.release_state: tuple[np.ndarray, np.ndarray] | None = None
        self._prev: tuple[float, np.ndarray, np.ndarray] | None = None
        self._result: TossOutcome | None = None

    @property
    def done(self) -> bool:
        return self._result is not None

    def on_release(self, t: float, pos=None, vel=None) -> None:
        """The object left the tool at time t [s], CoM position pos [m] and velocity vel [m/s]."""
        if self.released_at is None:
            self.released_at = t
            if pos is not None and vel is not None:
                self.release_state = (np.asarray(pos, dtype=float).copy(), np.asarray(vel, dtype=float).copy())

    def update(self, t: float, pos: np.ndarray, vel: np.ndarray) -> None:
        if self.released_at is None or self.done:
            return
        z_t = self.target[2]
        if self._prev is not None:
            t0, p0, v0 = self._prev
            rp, rv = self.release_state if self.release_state is not None else (None, None)
            if p0[2] > z_t >= pos[2] and pos[2] < p0[2]:
                s = (p0[2] - z_t) / (p0[2] - pos[2])  # linear interpolation between the bracketing samples
                p = p0 + s * (pos - p0)
                v = v0 + s * (vel - v0)
                self._result = TossOutcome(p, float(np.linalg.norm(p - self.target)), v, t0 + s * (t - t0),
                                           self.released_at, rp, rv)
            elif v0[2] < 0 <= vel[2] and p0[2] <= z_t + LANDING_SLACK_M:
                # touchdown just above the target height (the CoM rests there): land at the last descending
                # sample, where the object still had its flight velocity
                self._result = TossOutcome(p0.copy(), float(np.linalg.norm(p0 - self.target)), v0.copy(), t0,
                                           self.released_at, rp, rv)
        self._prev = (t, pos.copy(), vel.copy())

    def result(self) -> TossOutcome:
        if self._result is not None:
            return self._result
        rp, rv = self.release_state if self.release_state is not None else (None, None)
        return TossOutcome(None, None, None, None, self.released_at, rp, rv)


class BoxMonitor:
    """Measures the parcel's rotation about the pivot axis once it has settled after the impact."""

    def __init__(self, obj: str, axis, desired_tilt: float | None, tolerance: float, settle_time_s: float,
                 dt: float) -> None:
        a = None if axis is None else np.asarray(axis, dtype=float)
        self.axis = None if a is None or not np.linalg.norm(a) > 0 else a / np.linalg.norm(a)
        self.obj = obj
        self.desired = desired_tilt
        self.tolerance = tolerance
        self.settle_time_s = settle_time_s
        self.dt = dt
        self.q0: np.ndarray | None = None
        self.impact_at: float | None = None
        self._still = 0.0
        self._result: BoxOutcome | None = None

    @property
    def done(self) -> bool:
        return self._result is not None

    def on_impact(self, t: float) -> None:
        if self.impact_at is None:
            self.impact_at = t

    def tilt(self, quat) -> float:
        rel = quat_mul(quat, quat_conj(self.q0))  # world-frame relative rotation since the step start
        if rel[3] < 0:
            rel = -rel
        if self.axis is None:
            return 2.0 * math.atan2(float(np.linalg.norm(rel[:3])), float(rel[3]))
        return twist_angle(rel, self.axis)

    def update(self, t: float, quat: np.ndarray, vel: np.ndarray, omega: np.ndarray) -> None:
        if self.done:
            return
        if self.q0 is None:
            self.q0 = np.asarray(quat, dtype=float).copy()
        if self.impact_at is None or t < self.impact_at + 0.05:
            return
        slow = np.linalg.norm(vel) < SETTLE_SPEED and np.linalg.norm(omega) < SETTLE_RATE
        self._still = self._still + self.dt if slow else 0.0
        timeout = t >= self.impact_at + self.settle_time_s
        if self._still >= SETTLE_HOLD_S or timeout:
            self._finish(t, quat, settled=self._still >= SETTLE_HOLD_S)

    def _finish(self, t: float, quat, settled: bool) -> None:
        tilt = self.tilt(quat)
        ok = self.desired is not None and abs(tilt - self.desired) <= self.tolerance
        self._result = BoxOutcome(float(tilt), bool(ok and settled), settled,
                                  None if self.impact_at is None else t - self.impact_at)

    def finalize(self, t: float, quat) -> None:
        """End of the simulation: take the tilt as it is (not settled)."""
        if not self.done and self.q0 is not None:
            self._finish(t, quat, settled=self._still >= SETTLE_HOLD_S)

    def result(self) -> BoxOutcome:
        return self._result if self._result is not None else BoxOutcome(None, False, False, None)


class GrabMonitor:
    """First contact time per arm, then whether the object follows the tools while lifting."""

    def __init__(self, obj: str, arms: tuple[str, ...], t_start: float) -> None:
        self.obj = obj
        self.arms = tuple(arms)
        self.t_start = t_start
        self.contact_at: dict[str, float] = {}
        self.contact_speed: dict[str, float | None] = {}
        self.released_at: float | None = None
        self.lift_at: float | None = None
        self._offset0: np.ndarray | None = None
        self._slip = 0.0
        self._lost = False
        self._finished = False

    @property
    def needs_contacts(self) -> bool:
        return len(self.contact_at) < len(self.arms)

    @property
    def done(self) -> bool:
        return self._finished

    def on_contact(self, t: float, arm: str, speed: float | None = None) -> None:
        """First contact of ``arm`` at time t [s], with its tool speed then [m/s]."""
        if arm not in self.contact_at:
            self.contact_at[arm] = t
            self.contact_speed[arm] = speed

    def on_lift(self, t: float) -> None:
        if self.lift_at is None:
            self.lift_at = t

    def on_release(self, t: float) -> None:
        """The arms let the parcel go (e.g. a two-arm toss) before the hold check ended: the check ends
        here; ``held`` then means held from the lift until the release."""
        if self.lift_at is not None and not self._finished:
            self.released_at = t
            self._finished = True

    def update(self, t: float, obj_pos: np.ndarray, tool_positions: list[np.ndarray], touching: bool) -> None:
        if self.lift_at is None or self._finished:
            return
        offset = obj_pos - np.mean(tool_positions, axis=0)
        if self._offset0 is None:
            self._offset0 = offset
        self._slip = max(self._slip, float(np.linalg.norm(offset - self._offset0)))
        if not touching:
            self._lost = True
        if t >= self.lift_at + HOLD_CHECK_S:
            self._finished = True

    def result(self) -> GrabOutcome:
        times = [self.contact_at.get(a) for a in self.arms]
        diff = None if any(x is None for x in times) else float(abs(times[0] - times[-1]))
        held = self._finished and not self._lost and self._slip <= HOLD_TOLERANCE_M
        speeds = [self.contact_speed.get(a) for a in self.arms]
        return GrabOutcome(diff, dict(self.contact_at), bool(held),
                           None if self._offset0 is None else self._slip,
                           None if any(v is None for v in speeds) else speeds)
