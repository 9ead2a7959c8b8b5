"""Execute a planned sequence in the PyBullet world: 1 kHz QP tracking, timed events, measured outcomes.

Per tick (t = k dt): fire the events due (attach, release, contact, lift, impact), read the arms' joint
states, evaluate the references, solve the tracking QP (eq. 23) with the squeeze feed-forward, apply the
torques, record, step the physics, feed the steps' monitors (each skill's own,
:meth:`impactctl.skills.base.Skill.monitor`; those that use the samples, ``Monitor.ignores_samples``), check the
divergence bounds (:mod:`impactctl.sim.outcomes`); every 20 ticks, put idle objects that move in play and
freeze the settled ones (:mod:`impactctl.sim.settling`). After the plan's end the arms hold their final reference for
``settle_time_s``, and longer while a monitor is not done (landing not seen, parcel not settled, lift not
checked), up to ``TAIL_MARGIN_S`` more. A run that leaves the divergence bounds stops at once.

Events (see :mod:`impactctl.sim.world` for the tool models):
* ``attach``: from the start of the attaching step the hand and fingers do not collide with the object
  (the suction cup is at the tool point); at the event, a suction constraint at the planned
  ``tool_T_object`` (:class:`~impactctl.skills.payloads.AttachData`; else the measured relative pose).
  If the planned grasp is farther than
  ``ATTACH_SNAP_M``/``ATTACH_SNAP_RAD`` from the object's real pose (the tool missed), the grasp is made
  where the object is; the step outcome reports ``attach_offset_m``/``attach_offset_rad``. The object's
  mass and inertia are added to the holding arm's dynamics model in the tracker.
* ``release``: ``TimedEvent.time_s`` is the *command* time (shifted earlier by the suction cup's delay); the
  cup lets go ``release_delay_s`` later (:class:`~impactctl.skills.payloads.ReleaseData`). Squeeze forces
  of the releasing arms stop at the command. Monitors see the release when the object really lets go.
* ``contact`` (grab): every arm in the event presses its pad with ``squeeze_force`` along the pad's inward
  normal n (:class:`~impactctl.skills.payloads.ContactData` ``normals``, oriented towards the object, kept
  fixed in the object frame) until the object is released, force-regulated on the measured pad force
  (:mod:`impactctl.sim.squeeze`: feed-forward Jᵀ (F n) and a contact-consistent reference); pads on
  opposite faces carry the object's mass (shared equally, at the pads) in the tracker from here on.
* ``lift``: the object's mass (shared equally) is added to the holding arms' dynamics models (those that
  do not carry it already).
* ``impact``: recorded only (boxing needs no mode switch).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from impactctl.errors import SimulationError
from impactctl.plan_types import SequencePlan, TimedEvent
from impactctl.sim.error_log import ErrorLog
from impactctl.sim.free_motion import free_motion_mask
from impactctl.sim.outcomes import (
    PHYSICS_CHECK_TICKS,
    AttachOffset,
    Divergence,
    DivergenceGuard,
    Recorder,
    SimResult,
    StepResult,
    TrackingStats,
    WorldView,
)
from impactctl.sim.reference import execution_reference
from impactctl.sim.settling import CHECK_EVERY_TICKS as FREEZE_CHECK_TICKS
from impactctl.sim.settling import REST_SPEED_M_S, SettledFreezer
from impactctl.sim.squeeze import SqueezeRegulator, pad_share_pose
from impactctl.sim.tracker import build_tracker, tracked_arms
from impactctl.sim.world import build_world
from impactctl.skills import registry
from impactctl.skills.lifecycle import Monitor, MonitorContext, SimEvent
from impactctl.skills.payloads import AttachData, ContactData, release_delay_s
from impactctl.spatial import pose_matrix, se3_to_matrix

#: Extra simulated time after the plan (beyond settle_time_s) for monitors to finish [s].
TAIL_MARGIN_S = 1.0
#: Largest offset between the planned grasp and the object's real pose that is snapped to the plan at
#: `attach` [m], [rad]; beyond it the suction grasp is made where the object is (and reported).
ATTACH_SNAP_M = 0.005
ATTACH_SNAP_RAD = 0.05
#: Skip OSQP on ticks where q̈_d already meets every constraint (exact; see Tracker.skip_unconstrained).
SKIP_UNCONSTRAINED = True
#: Track the jerk-limited execution reference (impactctl.sim.reference) instead of the plan's own
#: bang-bang accelerations (False: the plan as it is, for comparisons; benchmarks/tracking.py).
EXECUTION_REFERENCE = True


def _as_T(value: Any) -> np.ndarray:
    T = np.asarray(value, dtype=float)
    if T.shape != (4, 4) or not np.isfinite(T).all():
        raise SimulationError(f"tool_T_object {np.asarray(value).tolist()} is not a finite 4x4 matrix")
    return T


class _Run:
    def __init__(self, task: Any, cell: Any, plan: SequencePlan, world: Any,
                 progress: Callable[[float], None] | None, recorder: Recorder | None) -> None:
        self.task, self.cell, self.plan, self.world = task, cell, plan, world
        self.progress, self.recorder = progress, recorder
        self.dt = world.dt
        self.names = list(plan.arm_names)
        self.tracker = build_tracker(tracked_arms(cell, self.names), kp=task.controller.kp, kd=task.controller.kd,
                                     dt=self.dt, braking_fraction=task.planner.acceleration_fraction,
                                     skip_unconstrained=SKIP_UNCONSTRAINED)
        self.sl = {a: self.tracker.arm_slice(a) for a in self.names}
        self.n = self.tracker.n
        bounds = [(self.sl[a].start, self.sl[a].stop) for a in self.names]
        if [b for b, _ in bounds] != [0] + [e for _, e in bounds[:-1]] or bounds[-1][1] != self.n:
            # the world reads and commands the stacked vectors arm after arm (read_state_into, apply_all_torques)
            raise SimulationError(f"the tracker does not stack the arms {self.names} in order: {bounds}")
        self.squeeze = SqueezeRegulator({a: cell.arms[a] for a in self.names}, self.sl, self.dt)  # pads' force loop
        self.holders: dict[str, tuple[str, ...]] = {}  # object -> arms carrying its mass in the tracker
        self.deferred: list[tuple[float, TimedEvent]] = []  # (time, release event) the suction cup lets go at
        self.events = sorted(plan.events, key=lambda e: e.time_s)
        self.ev_i = 0
        # Suction grasps: the cup sits at the tool point, so the hand and fingers must not collide with
        # the object it is about to pick (from the start of the attaching step until the attach).
        starts = {st.index: st.t_start_s for st in plan.steps}
        self.pre_attach = sorted((starts.get(e.step_index, 0.0), a, e.object) for e in self.events
                                 if e.kind == "attach" and e.object is not None for a in e.robots)
        self.pending: set[tuple[str, str]] = set()
        self.next_due = self._next_due()
        self.attach_info: dict[int, AttachOffset] = {}
        self.view = WorldView(world, cell, self.sl)
        ctx = MonitorContext(dt=self.dt, settle_time_s=float(task.sim.settle_time_s))
        self.monitors: dict[int, Monitor] = {}
        for st in plan.steps:
            mon = registry.get(st.skill).monitor(st, ctx)
            if mon is not None:
                self.monitors[st.index] = mon
        self.sampling: list[Monitor] = []  # the monitors sampled after each step (_update_sampling)
        self._update_sampling()
        joint_names = [f"{a} joint {j + 1}" for a in self.names for j in range(self.sl[a].stop - self.sl[a].start)]
        self.guard = DivergenceGuard(world, joint_names, self._step_at)
        self.freezer = SettledFreezer(self.events, self.monitors)
        self._vias()
        for name, obj in plan.initial.objects.items():
            if obj.held_by:
                for arm in obj.held_by:
                    self._add_payload(arm, name, _as_T(obj.tool_T_object[arm]), len(obj.held_by))

    # ------------------------------------------------------------------ setup
    def _vias(self) -> None:
        """Via-points to measure: (time, step, robot, planned tool position, planned tool velocity)."""
        rows = []
        for st in self.plan.steps:
            for v in st.via_points:
                arm = self.cell.arms[v.robot]
                q, qd = np.asarray(v.q, dtype=float), np.asarray(v.qd, dtype=float)
                rows.append((float(v.time_s), st.index, v.robot, arm.fk(q).translation.copy(),
                             (arm.jacobian(q) @ qd)[:3]))
        self.via_rows = sorted(rows, key=lambda r: r[0])
        self.via_i = 0
        self.via_err: dict[int, list[tuple[float, float]]] = {}

    def _step_at(self, t: float) -> int:
        """The step whose time window contains ``t`` [s] (the last one after the plan's end)."""
        started = [st.index for st in self.plan.steps if st.t_start_s <= t + 1e-9]
        return started[-1] if started else self.plan.steps[0].index

    # ------------------------------------------------------------------ helpers
    def _tool_T(self, arm: str, q_arm: np.ndarray) -> np.ndarray:
        return se3_to_matrix(self.cell.arms[arm].fk(q_arm))

    def _object_T(self, obj: str) -> np.ndarray:
        return pose_matrix(*self.world.object_pose(obj))

    def _add_payload(self, arm: str, obj: str, tool_T_object: np.ndarray, share: int) -> None:
        spec = self.task.objects[obj]
        self.tracker.set_payload(arm, spec.mass / share, spec.principal_inertia(), tool_T_object)
        self.holders[obj] = tuple(sorted(set(self.holders.get(obj, ())) | {arm}))

    def _drop_payload(self, obj: str) -> None:
        for arm in self.holders.pop(obj, ()):
            self.tracker.clear_payload(arm)

    def _tell(self, kind: Any, t: float, ev: TimedEvent) -> None:
        """Every monitor sees the event as it happened (time t [s])."""
        seen = SimEvent(kind, t, ev.object, tuple(ev.robots), ev.step_index)
        for m in self.monitors.values():
            m.on_event(seen, self.view)

    # ------------------------------------------------------------------ events
    def _fire(self, t: float, q: np.ndarray) -> None:
        while self.pre_attach and self.pre_attach[0][0] <= t + 1e-9:
            _, arm, obj = self.pre_attach.pop(0)
            self.world.put_in_play(obj)
            self.world.set_tool_collision(arm, obj, False)
            self.pending.add((arm, obj))
        while self.ev_i < len(self.events) and self.events[self.ev_i].time_s <= t + 1e-9:
            ev = self.events[self.ev_i]
            self.ev_i += 1
            if ev.object is not None:
                self.world.put_in_play(ev.object)
            if self.recorder is not None:
                self.recorder.on_event(t, ev)
            handler = {"attach": self._on_attach, "release": self._on_release, "contact": self._on_contact,
                       "lift": self._on_lift}.get(ev.kind)
            if handler is not None:
                handler(t, ev, q)
            if ev.kind != "release":  # a release is seen when the object lets go (_detach)
                self._tell(ev.kind, t, ev)
        for item in [d for d in self.deferred if d[0] <= t + 1e-9]:
            self.deferred.remove(item)
            self._detach(t, item[1])
        self.next_due = self._next_due()
        self._update_sampling()  # (an event may have woken a monitor)

    def _next_due(self) -> float:
        """The earliest time [s] at which :meth:`_fire` has something to do: the next attaching step's start,
        the next event, the next release the suction cup completes."""
        due = [self.pre_attach[0][0]] if self.pre_attach else []
        if self.ev_i < len(self.events):
            due.append(self.events[self.ev_i].time_s)
        return min(due + [d[0] for d in self.deferred], default=math.inf)

    def _on_attach(self, t: float, ev: TimedEvent, q: np.ndarray) -> None:
        obj = ev.object
        assert obj is not None
        T_now = self._object_T(obj)
        planned = ev.data.tool_T_object if isinstance(ev.data, AttachData) else {}
        for arm in ev.robots:
            given = planned.get(arm)
            T_tool = self._tool_T(arm, q[self.sl[arm]])
            measured = np.linalg.inv(T_tool) @ T_now
            rel = _as_T(given) if given is not None else measured
            # The planned grasp differs from where the object really is by the tracking error: a small
            # offset is snapped to the plan, a large one (the tool missed) grasps the object where it is.
            d = np.linalg.inv(T_now) @ (T_tool @ rel)
            off_m = float(np.linalg.norm(d[:3, 3]))
            off_rad = float(np.arccos(np.clip((np.trace(d[:3, :3]) - 1.0) / 2.0, -1.0, 1.0)))
            snap = off_m <= ATTACH_SNAP_M and off_rad <= ATTACH_SNAP_RAD
            if not snap:
                rel = measured
            self.attach_info[ev.step_index] = AttachOffset(off_m, off_rad, "planned" if snap else "measured")
            self.world.attach(arm, obj, T_tool @ rel)
            self.pending.discard((arm, obj))
            self._add_payload(arm, obj, rel, len(ev.robots))

    def _on_release(self, t: float, ev: TimedEvent, q: np.ndarray) -> None:
        delay = release_delay_s(ev.data)
        if delay > 0.5 * self.dt and ev.object is not None and self.world.attached(ev.object):
            self.deferred.append((ev.time_s + float(delay), ev))
        else:
            self._detach(t, ev)

    def _detach(self, t: float, ev: TimedEvent) -> None:
        obj = ev.object
        assert obj is not None
        for arm in ev.robots:
            if self.squeeze.stop(arm):
                # two pads let go by opening: their contact with the parcel is off until they are apart
                # (world.restore_collisions), instead of dragging it by the residual squeeze
                self.world.set_tool_collision(arm, obj, False)
        self.world.release(obj)
        self._drop_payload(obj)
        self._tell("release", t, ev)

    def _on_contact(self, t: float, ev: TimedEvent, q: np.ndarray) -> None:
        obj = ev.object
        assert obj is not None
        data = ev.data if isinstance(ev.data, ContactData) else ContactData(0.0, {})
        T_obj = self._object_T(obj)
        for arm in ev.robots:
            p_tool = self._tool_T(arm, q[self.sl[arm]])[:3, 3]
            inward = T_obj[:3, 3] - p_tool
            given = data.normals.get(arm)
            n = np.asarray(given, dtype=float).reshape(3) if given is not None else inward
            if not (np.isfinite(n).all() and np.linalg.norm(n) > 0):
                raise SimulationError(f"squeeze normal {n.tolist()} of {arm} is not a finite nonzero vector")
            n = n / np.linalg.norm(n)
            if np.dot(n, inward) < 0:
                n = -n  # the pad pushes into the object
            if data.squeeze_force > 0:  # the pads' force loop (sim.squeeze); held from here on
                partner = next((b for b in ev.robots if b != arm), None)
                self.squeeze.start(arm, obj, float(data.squeeze_force), T_obj[:3, :3].T @ n, partner)
                if partner is not None:  # pads on opposite faces hold it: each carries its share at the pad
                    rel = np.linalg.inv(self._tool_T(arm, q[self.sl[arm]])) @ T_obj
                    self._add_payload(arm, obj, pad_share_pose(rel), len(ev.robots))

    def _on_lift(self, t: float, ev: TimedEvent, q: np.ndarray) -> None:
        obj = ev.object
        assert obj is not None
        T_obj = self._object_T(obj)
        for arm in ev.robots:
            if self.squeeze.holds(arm) and obj in self.holders:
                continue  # a squeezing pad carries its share from the contact on
            rel = np.linalg.inv(self._tool_T(arm, q[self.sl[arm]])) @ T_obj
            self._add_payload(arm, obj, rel, len(ev.robots))

    # ------------------------------------------------------------------ one run
    def run(self) -> SimResult:
        plan, world, tracker, dt = self.plan, self.world, self.tracker, self.dt
        names, sl, n = self.names, self.sl, self.n
        end_plan = plan.duration_s
        t_settle = end_plan + float(self.task.sim.settle_time_s)
        t_max = t_settle + TAIL_MARGIN_S
        cap = int(math.ceil(t_max / dt)) + 2
        errors = ErrorLog(cap, n, [sl[a] for a in names])
        # the tick's vectors, stacked as the tracker reads them: [q; q̇; q_ref; q̇_ref; q̈_ref] (views, written in place)
        tick_in = np.zeros(5 * n)
        q, qd, q_ref, qd_ref, qdd_ref = (tick_in[i * n:(i + 1) * n] for i in range(5))
        ref_in = tick_in[2 * n:]  # [q_ref; q̇_ref; q̈_ref]
        self.view.set_reference(q_ref)
        for a in names:
            _, _, qdd0 = plan.reference(a, 0.0)
            qdd_ref[sl[a]] = qdd0
        tracker.reset(np.clip(qdd_ref, -tracker.a_max, tracker.a_max))
        refs = execution_reference(plan, names, tracker.limits, dt, jerk_limited=EXECUTION_REFERENCE)
        stopped: Divergence | None = None
        qp_solves = 0
        k = 0
        pace = bool(self.task.sim.real_time)
        wall0 = time.perf_counter()
        cpu0 = time.process_time()
        # the loop's calls, bound once (the same methods: a tick is ~100 calls, each name lookup counts)
        measured = tick_in[:2 * n]  # [q; q̇], read from PyBullet in one conversion
        read, view, fill, record = world.read_state_into, self.view, refs.fill_stacked, errors.record_stacked
        track, command, physics = tracker.step_stacked, world.apply_all_torques, world.step
        monitor, check, squeeze = self._monitor, self.guard.check, self.squeeze
        half_dt = 0.5 * dt
        t_tail = t_settle - 1e-9  # (the tail may end from here on)
        check_every, freeze_every = PHYSICS_CHECK_TICKS, FREEZE_CHECK_TICKS
        next_via = self.via_rows[0][0] if self.via_rows else math.inf  # (time of self.via_rows[self.via_i])
        while True:
            t = k * dt
            if t > t_tail and (self._monitors_done() or t >= t_max - 1e-9):
                break
            if k >= cap:
                break
            if not read(names, measured) and not np.isfinite(measured).all():
                raise SimulationError(f"tick {k} (t = {t:.3f} s): the simulated joint state is not finite")
            view.set_state(q, qd)
            if self.next_due <= t + 1e-9:  # (the earliest time _fire acts at)
                self._fire(t, q)
            fill(t, ref_in)
            tau_ff = None
            if squeeze.active:  # force-regulated pads: feed-forward and contact-consistent reference
                pressed = squeeze.objects()
                forces = {a: world.tool_normal_force(a, o) for a, o in pressed.items()}
                turns = {o: world.object_rotation(o) for o in set(pressed.values())}
                tau_ff = squeeze.apply(q, q_ref, qd_ref, qdd_ref, forces, turns,
                                       {a: view.tool_jacobian(a) for a in pressed})
            e = record(k, tick_in)  # [q − q_ref; q̇ − q̇_ref], the tracker's eq. 23 errors too
            out = track(k, tick_in, tau_ff, e)
            if out.iterations:
                qp_solves += 1
            command(names, out.tau)
            e_q = e[:n]
            if next_via <= t + half_dt:
                while self.via_i < len(self.via_rows) and self.via_rows[self.via_i][0] <= t + half_dt:
                    self._measure_via(q, qd)
                next_via = self.via_rows[self.via_i][0] if self.via_i < len(self.via_rows) else math.inf
            if self.recorder is not None:
                self._record(t, q, qd, q_ref, qd_ref, qdd_ref, out)
            physics()
            k += 1
            if pace:  # sim.real_time: never ahead of the wall clock
                ahead = k * dt - (time.perf_counter() - wall0)
                if ahead > 0:
                    time.sleep(ahead)
            t_now = k * dt  # (the time the physics step just ended at)
            monitor(t_now)
            stopped = check(t_now, e_q, k % check_every == 0)
            if stopped is not None:
                break
            if world._no_collide and k % 20 == 0:
                world.restore_collisions(keep=self.pending)
            if k % freeze_every == 0:
                world.wake_moving(REST_SPEED_M_S)  # an idle object that moves is read every step from now on
                self.freezer.update(t_now, world, self._busy())
                self._update_sampling()
            if self.progress is not None and k % 100 == 0:
                self.progress(min(1.0, k * dt / max(end_plan, dt)))
        wall = time.perf_counter() - wall0
        self.cpu_time_s = time.process_time() - cpu0
        for m in self.monitors.values():
            m.finish(k * dt, self.view)
        if self.progress is not None:
            self.progress(1.0)
        return self._results(*errors.finish(), k, wall, qp_solves, stopped)

    def _monitor(self, t: float) -> None:
        """Every step's monitor samples the world after the physics step that ended at ``t`` [s] (but those
        that would ignore the sample, :meth:`_update_sampling`)."""
        view = self.view
        for m in self.sampling:
            m.sample(t, view)

    def _update_sampling(self) -> None:
        """The monitors to sample: all but those that ignore the samples (``Monitor.ignores_samples``: until
        an event they see, or for good). Asked after every batch of events (only an event turns a monitor
        back on) and every ``FREEZE_CHECK_TICKS`` ticks (a monitor that has just finished ignores its
        samples anyway); skipped monitors still see every event and the end."""
        self.sampling = [m for m in self.monitors.values() if not m.ignores_samples]

    def _busy(self) -> set[str]:
        """Objects an arm holds, squeezes or is about to grasp, or whose tool collisions are still off."""
        return self.world.tool_objects() | {obj for _, obj in self.pending} | set(self.squeeze.objects().values())

    def _monitors_done(self) -> bool:
        return all(m.done for m in self.monitors.values())

    def _measure_via(self, q: np.ndarray, qd: np.ndarray) -> None:
        t_v, step, robot, p_plan, v_plan = self.via_rows[self.via_i]
        self.via_i += 1
        arm = self.cell.arms[robot]
        s = self.sl[robot]
        p_meas = arm.fk(q[s]).translation
        v_meas = (arm.jacobian(q[s]) @ qd[s])[:3]
        self.via_err.setdefault(step, []).append((float(np.linalg.norm(p_meas - p_plan)),
                                                  float(np.linalg.norm(v_meas - v_plan))))

    def _record(self, t: float, q: np.ndarray, qd: np.ndarray, q_ref: np.ndarray, qd_ref: np.ndarray,
                qdd_ref: np.ndarray, out: Any) -> None:
        assert self.recorder is not None
        sl = self.sl
        states = {a: (q[sl[a]].copy(), qd[sl[a]].copy(), out.qdd[sl[a]].copy(), out.tau[sl[a]].copy())
                  for a in self.names}
        refs = {a: (q_ref[sl[a]].copy(), qd_ref[sl[a]].copy(), qdd_ref[sl[a]].copy()) for a in self.names}
        poses = {name: (*self.world.object_pose(name), *self.world.object_velocity(name))
                 for name in self.world.objects}
        self.recorder.on_tick(t, states, refs, poses)

    def _results(self, e_q: np.ndarray, e_qd: np.ndarray, ticks: int, wall: float, qp_solves: int,
                 stopped: Divergence | None) -> SimResult:
        """Per-step results; ``e_q``, ``e_qd``: |errors| per tick and arm
        (:class:`~impactctl.sim.error_log.ErrorLog`)."""
        dt = self.dt
        steps = []
        joint_free = free_motion_mask(self.plan.events, self.sl, ticks, self.n, dt)
        free = np.stack([joint_free[:, self.sl[a]].all(axis=1) for a in self.names], axis=1)  # per tick and arm
        for st in self.plan.steps:
            if stopped is not None and st.index > stopped.step_index:
                break  # not executed
            i0 = max(int(math.floor(st.t_start_s / dt)), 0)
            i1 = min(int(math.ceil(st.t_end_s / dt)) + 1, ticks)
            cols = [self.names.index(a) for a in st.robots] if st.robots else list(range(len(self.names)))
            eq = float(e_q[i0:i1][:, cols].max()) if i1 > i0 else 0.0
            eqd = float(e_qd[i0:i1][:, cols].max()) if i1 > i0 else 0.0
            vias = self.via_err.get(st.index, [])
            fm = free[i0:i1][:, cols] if i1 > i0 else np.zeros((0, len(cols)), dtype=bool)
            tracking = TrackingStats(eq, eqd, max((v[0] for v in vias), default=None),
                                     max((v[1] for v in vias), default=None),
                                     float(e_q[i0:i1][:, cols][fm].max()) if fm.any() else None,
                                     float(e_qd[i0:i1][:, cols][fm].max()) if fm.any() else None)
            mon = self.monitors.get(st.index)
            steps.append(StepResult(index=st.index, skill=st.skill, robots=tuple(st.robots), tracking=tracking,
                                    measured=None if mon is None else mon.result(),
                                    attach=self.attach_info.get(st.index)))
        return SimResult(steps=steps, simulated_time_s=ticks * dt, wall_time_s=wall, ticks=ticks, qp_solves=qp_solves,
                         cpu_time_s=self.cpu_time_s, stopped=stopped, frozen=tuple(self.freezer.frozen))


def run_sequence(task: Any, cell: Any, plan: SequencePlan, *, gui: bool = False,
                 progress: Callable[[float], None] | None = None, recorder: Recorder | None = None,
                 world_task: Any = None) -> SimResult:
    """Simulate ``plan`` on ``task``'s world with the 1 kHz tracking QP and measure every step.

    Args:
        task: The validated :class:`impactctl.taskfile.TaskFile` (objects, fixtures, controller, sim options).
        cell: The loaded :class:`impactctl.robot.Cell`.
        plan: The :class:`impactctl.plan_types.SequencePlan` to execute.
        gui: Open the PyBullet GUI (also when ``task.sim.gui``).
        progress: Called with the fraction of the plan simulated, every 100 ticks.
        recorder: Optional log (:class:`impactctl.sim.outcomes.Recorder`).
        world_task: The task the simulated world is built from, when it differs from the one the controller
            knows (a Monte Carlo sample's true masses, frictions, restitutions); default ``task``.

    Returns:
        The per-step measurements; ``stopped`` is set when the divergence guard ended the run early.

    Raises:
        TrackingError: The tracking QP became infeasible (names the tick and the constraint).
        SimulationError: A non-finite state or input entered the simulation.
    """
    world = build_world(task if world_task is None else world_task, cell, plan.initial,
                        gui=gui or bool(task.sim.gui), dt=1.0 / task.controller.rate_hz)
    try:
        return _Run(task, cell, plan, world, progress, recorder).run()
    finally:
        world.close()


__all__ = ["ATTACH_SNAP_M", "ATTACH_SNAP_RAD", "TAIL_MARGIN_S", "Recorder", "SimResult", "StepResult", "TrackingStats",
           "run_sequence"]
