"""The simulation's side of measuring: the world view monitors read, the divergence guard, the results.

The skills measure their own outcomes (their :class:`~impactctl.skills.lifecycle.Monitor`); this module
gives them a read-only view of the simulated world (:class:`WorldView`), stops a run whose physics left
stated bounds (:class:`DivergenceGuard`) and holds what a run returns (:class:`SimResult`).

**Divergence bounds** (a run beyond them is not a tracking error to report but a simulation gone wrong:
it stops, the step whose time window contains the instant is failed with the reason, later steps are not
executed):

* ``MAX_TRACKING_ERROR_RAD`` = 0.2 rad on any joint: the runs of ``tasks/*.yaml`` stay below 0.06 rad
  (impacts and squeezes included); 0.2 rad moves the Panda's tool by some 15 cm.
* ``MAX_OBJECT_SPEED_M_S`` = 20 m/s for any object: no throw within the Panda's 1.7 m/s tool speed reaches
  it from any height of the cell (free fall from 20 m).
* ``MAX_CONTACT_FORCE_N`` = 2000 N summed over the contact points of any pair of bodies, for
  ``CONTACT_FORCE_HOLD_S`` = 5 ms on end: a 15 kg parcel resting on a face weighs 150 N, the pads squeeze
  with at most 80 N; an impact (a pad hitting a parcel, a parcel landing in a bin) is a spike of one tick
  (up to 1.4 kN in ``tasks/*.yaml``), while a body driven into another one (penetration) presses for as
  long as it is driven.

The tracking error is checked every tick (it is the arms' own state, already read). The objects' speeds and
the contact forces are checked every ``PHYSICS_CHECK_TICKS`` = 5 ticks (5 ms), the hold of the force bound
included (a force above the bound at two checks on end, 5 ms apart, stops the run): a press that lasts
10 ms or more is always caught and a one-tick impact spike never is, as with a check every tick; a diverged
state is caught at most 4 ms later. These two bounds need the step's contact points and the speed of every
object in play — on most ticks nothing else reads them (no monitor, no squeeze), and the queries cost more
than the rest of the guard.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import pinocchio as pin

from impactctl.plan_types import TimedEvent
from impactctl.sim.settling import FrozenObject
from impactctl.skills.lifecycle import ArmView, Outcome, TrackingStats

#: Divergence bounds (see the module doc).
MAX_TRACKING_ERROR_RAD = 0.2
MAX_OBJECT_SPEED_M_S = 20.0
MAX_CONTACT_FORCE_N = 2000.0
CONTACT_FORCE_HOLD_S = 0.005
#: Ticks between two checks of the object-speed and contact-force bounds (module doc).
PHYSICS_CHECK_TICKS = 5


@dataclass(frozen=True)
class AttachOffset:
    """How far the planned suction grasp was from the object's real pose at ``attach`` [m], [rad], and
    whether the grasp was made where planned (``planned``) or where the object is (``measured``)."""

    attach_offset_m: float
    attach_offset_rad: float
    attached_at: str

    def to_dict(self) -> dict[str, Any]:
        return {"attach_offset_m": self.attach_offset_m, "attach_offset_rad": self.attach_offset_rad,
                "attached_at": self.attached_at}


@dataclass(frozen=True)
class Divergence:
    """Why and when a run was stopped: the step whose window contains ``time_s`` [s], and the reason."""

    step_index: int
    time_s: float
    reason: str

    @property
    def message(self) -> str:
        return f"the simulation diverged at t = {self.time_s:.3f} s and was stopped: {self.reason}"


@dataclass(frozen=True)
class StepResult:
    """Measured results of one step: tracking, the skill monitor's outcome, the attach offset."""

    index: int
    skill: str
    robots: tuple[str, ...]
    tracking: TrackingStats
    measured: Outcome | None = None
    attach: AttachOffset | None = None

    @property
    def outcome(self) -> dict[str, Any]:
        """The measured outcome fields of the report (monitor fields and the attach offset)."""
        out = {} if self.measured is None else dict(self.measured.to_dict())
        if self.attach is not None:
            out.update(self.attach.to_dict())
        return out


@dataclass(frozen=True)
class SimResult:
    """A whole simulated run.

    Attributes:
        steps: One result per executed plan step (those after a divergence are missing).
        simulated_time_s: Simulated time [s] (plan duration + tail, or up to the divergence).
        wall_time_s: Wall-clock time of the tick loop [s].
        ticks: Number of 1 kHz ticks.
        qp_solves: Ticks on which OSQP was called (the others were unconstrained).
        cpu_time_s: CPU time of this process during the tick loop [s].
        stopped: Set when the divergence guard stopped the run.
        frozen: The objects made static once done with, judged and at rest (:mod:`impactctl.sim.settling`),
            in the order they were frozen.
    """

    steps: list[StepResult]
    simulated_time_s: float
    wall_time_s: float
    ticks: int
    qp_solves: int = 0
    cpu_time_s: float = 0.0
    stopped: Divergence | None = None
    frozen: tuple[FrozenObject, ...] = ()

    @property
    def ticks_per_s(self) -> float:
        return self.ticks / self.wall_time_s if self.wall_time_s > 0 else float("inf")

    @property
    def real_time_factor(self) -> float:
        return self.simulated_time_s / self.wall_time_s if self.wall_time_s > 0 else float("inf")


class Recorder(Protocol):
    """What the runner calls on a log (``impactctl.recording.mcap_.McapRecorder`` implements it).

    ``on_tick`` every tick with ``arm_states[arm] = (q, qd, qdd_cmd, tau)``, ``refs[arm] = (q_ref, qd_ref,
    qdd_ref)``, ``object_poses[name] = (position, quat_xyzw, linear velocity, angular velocity)``;
    ``on_event`` per fired :class:`~impactctl.plan_types.TimedEvent`.
    """

    def on_tick(self, t: float, arm_states: Mapping[str, tuple[np.ndarray, ...]],
                refs: Mapping[str, tuple[np.ndarray, ...]], object_poses: Mapping[str, tuple[np.ndarray, ...]]
                ) -> None: ...

    def on_event(self, t: float, event: TimedEvent) -> None: ...


class WorldView:
    """The :class:`~impactctl.skills.lifecycle.SimView` of a running simulation: objects after the last
    physics step, arms in the state the last torques were computed from (FK evaluated on demand).

    Per tick, the first arm view copies the stacked state (q, q̇ and the reference) once; every arm's view
    is a slice of those copies (the tick's own, never written again), and each arm's kinematics is one
    pass shared by its view and :meth:`tool_jacobian`."""

    def __init__(self, world: Any, cell: Any, slices: dict[str, slice]) -> None:
        self.world, self.cell, self.slices = world, cell, slices
        self._q = np.zeros(0)
        self._qd = np.zeros(0)
        self._arms: dict[str, ArmView] = {}
        self._kin: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self._q_ref: np.ndarray | None = None
        # the tick's copies of (q, q̇, q_ref), made by its first arm view (arm)
        self._copies: tuple[np.ndarray, np.ndarray, np.ndarray | None] | None = None
        # per arm: Pinocchio's (model, data, tool frame, the data's frame placements), bound once (_kinematics)
        self._kin_args = {name: (A.model, A.data, A.tool_frame_id, A.data.oMf) for name, A in cell.arms.items()
                          if name in slices}

    def set_state(self, q: np.ndarray, qd: np.ndarray) -> None:
        self._q, self._qd = q, qd
        if self._arms:  # (most ticks nobody asked: nothing to drop)
            self._arms = {}
            self._copies = None
        if self._kin:
            self._kin = {}

    def set_reference(self, q_ref: np.ndarray) -> None:
        """The (stacked) array the runner writes each tick's tracker reference into [rad]."""
        self._q_ref = q_ref
        self._copies = None

    def object_pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        return self.world.object_pose(name)

    def object_velocity(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        return self.world.object_velocity(name)

    def tool_contacts(self, arm: str, obj: str) -> int:
        return int(self.world.tool_contacts(arm, obj))

    def tool_normal_force(self, arm: str, obj: str) -> float:
        return float(self.world.tool_normal_force(arm, obj))

    def arm(self, name: str) -> ArmView:
        view = self._arms.get(name)
        if view is None:
            copies = self._copies
            if copies is None:  # the tick's own copies of the stacked state, made once for all arms
                q_ref = self._q_ref
                copies = self._copies = (self._q.copy(), self._qd.copy(), None if q_ref is None else q_ref.copy())
            q, qd, q_ref = copies
            s = self.slices[name]
            J, p = self._kinematics(name)
            view = self._arms[name] = _TickArmView(q[s], qd[s], p, J, None if q_ref is None else q_ref[s])
        return view

    def tool_jacobian(self, name: str) -> np.ndarray:
        """Arm ``name``'s tool Jacobian (6 x 7, world-aligned) at the tick's state: the kinematics pass the
        arm's view is built from (the squeeze loop's feed-forward uses it too)."""
        return self._kinematics(name)[0]

    def _kinematics(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(tool Jacobian, tool position) of arm ``name`` at the tick's state, one kinematics pass per tick:
        the frame Jacobian's forward kinematics leaves the tool pose in oMf, the very pose Arm.fk computes
        (q: the arm's part of the stacked state, a view Pinocchio only reads, already checked finite by the
        runner; the position is copied out of the arm's Pinocchio data)."""
        kin = self._kin.get(name)
        if kin is None:
            model, data, frame, placements = self._kin_args[name]
            J = pin.computeFrameJacobian(model, data, self._q[self.slices[name]], frame,
                                         pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
            kin = self._kin[name] = (J, placements[frame].translation.copy())
        return kin


class _TickArmView(ArmView):
    """The :class:`~impactctl.skills.lifecycle.ArmView` of one tick, its tool velocity J q̇ [m/s] computed when
    first read (the grab monitor reads it once, at a pad's first contact; the positions every tick): from
    the tick's own copies of q̇ and of the Jacobian (6 x 7, world-aligned), so it is that tick's whenever it
    is read — the same product as an eager view's."""

    _jacobian: np.ndarray
    _velocity: np.ndarray | None

    def __init__(self, q: np.ndarray, qd: np.ndarray, tool_position: np.ndarray, jacobian: np.ndarray,
                 q_ref: np.ndarray | None) -> None:
        # (a frozen dataclass: the fields are set once, here, in one update of the instance's dict)
        self.__dict__.update(q=q, qd=qd, tool_position=tool_position, q_ref=q_ref, _jacobian=jacobian,
                             _velocity=None)

    @property
    def tool_velocity(self) -> np.ndarray:
        v = self._velocity
        if v is None:
            v = self._jacobian.dot(self.qd)[:3]
            object.__setattr__(self, "_velocity", v)
        return v


class DivergenceGuard:
    """Checks every tick that the simulation stays within the stated physical bounds (module doc)."""

    def __init__(self, world: Any, joint_names: list[str], step_at: Callable[[float], int],
                 max_error_rad: float = MAX_TRACKING_ERROR_RAD, max_speed: float = MAX_OBJECT_SPEED_M_S,
                 max_force: float = MAX_CONTACT_FORCE_N, force_hold_s: float = CONTACT_FORCE_HOLD_S) -> None:
        self.world, self.joint_names, self.step_at = world, joint_names, step_at
        self.max_error_rad, self.max_speed, self.max_force = max_error_rad, max_speed, max_force
        self.force_hold_s = force_hold_s
        self._calm_error2 = (0.99 * max_error_rad) ** 2
        self._pressed_since: float | None = None  # start of the current stretch above max_force [s]

    def check(self, t: float, e_q: np.ndarray, bodies: bool = True) -> Divergence | None:
        """A :class:`Divergence` when a bound is exceeded at time ``t`` [s] (``e_q``: joint errors [rad]);
        ``bodies``: check the objects' speeds and the contact forces too (the runner: every
        ``PHYSICS_CHECK_TICKS`` ticks; the force's hold counts from the first check above the bound)."""
        # (e_q·e_q <= (0.99 bound)² is one call and implies every |e_q| < bound; else the exact test)
        if not e_q.dot(e_q) <= self._calm_error2 and max(map(abs, e_q.tolist()), default=0.0) > self.max_error_rad:
            j = int(np.argmax(np.abs(e_q)))
            return self._stop(t, f"tracking error |e_q| of {self.joint_names[j]} = {abs(float(e_q[j])):.3f} rad "
                                 f"> {self.max_error_rad} rad")
        if not bodies:
            return None
        speed, name = self.world.fastest_object()
        if speed > self.max_speed:
            return self._stop(t, f"{name} moves at {speed:.1f} m/s > {self.max_speed} m/s")
        # no pair of bodies can press harder than all contact points together: the pairs are only summed
        # (and named) when the total exceeds the bound
        if self.world.total_contact_force() <= self.max_force:
            self._pressed_since = None
            return None
        force, a, b = self.world.largest_contact_force()
        if force <= self.max_force:
            self._pressed_since = None
            return None
        if self._pressed_since is None:
            self._pressed_since = t
        if t - self._pressed_since >= self.force_hold_s - 1e-9:
            return self._stop(t, f"contact force between {a} and {b} = {force:.0f} N > {self.max_force:.0f} N "
                                 f"for {1e3 * (t - self._pressed_since):.0f} ms")
        return None

    def _stop(self, t: float, reason: str) -> Divergence:
        return Divergence(self.step_at(t), t, reason)


__all__ = ["CONTACT_FORCE_HOLD_S", "MAX_CONTACT_FORCE_N", "MAX_OBJECT_SPEED_M_S", "MAX_TRACKING_ERROR_RAD",
           "PHYSICS_CHECK_TICKS",
           "AttachOffset", "Divergence", "DivergenceGuard", "Recorder", "SimResult", "StepResult", "TrackingStats",
           "WorldView"]
