"""The sequencer: chains the skills of a task file into one non-stop plan (docs/architecture.md).

For each step, the step's skill computes its via-points from the world's current state (M2); the
sequencer plans from the arms' current *end state* (which may be moving) through every via-point and on
to the skill's retreat states (M1), so the robots never stop between skills; after a one-arm release the
next step of the same arm flows on from the moving release state when the skill's check of the flying
parcel allows it (:class:`FlowOn`), instead of starting from the braking leg's rest. Arms a step does not use
hold still and are obstacles. While two arms hold one object, joint-space planning would break the grasp,
so those legs are generated in the object's task space (:func:`impactctl.skills.cooperative.carry`).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from impactctl.errors import InfeasibleSkill, PlanningError, StepError, UnreachableTarget
from impactctl.heap import trim_heap
from impactctl.jsonable import to_jsonable
from impactctl.plan_types import Piece, SequencePlan, StepRecord, TimedEvent, ViaPointRecord
from impactctl.planning import BiRRT, PlannerOptions, PlanResult
from impactctl.planning.braking import braking_trajectory
from impactctl.planning.carry import carry
from impactctl.planning.run_up import reuse_run_up
from impactctl.planning.torque import HeldLoad, TorqueExcess, held_loads, limit_excess, slower, torque_excess
from impactctl.planning.validity import accept_leg, leg_collision, require_clear
from impactctl.planning.world_model import PLANNING_MARGIN, clear_checker_cache, planning_checker
from impactctl.robot import Cell
from impactctl.robot.collision import BoxGeometry, CollisionChecker, fixture_geometries
from impactctl.scene import ground_height
from impactctl.skills import registry, toss_ahead
from impactctl.skills.base import ObjectState, Pose, Preference, SkillContext, SkillPlan, ViaPoint, WorldState
from impactctl.skills.payloads import EventData, ReleaseData
from impactctl.skills.pick import suction_grasp
from impactctl.skills.release_motion import release_dispersion, release_on_tick
from impactctl.spatial import pose_to_se3, se3_to_matrix
from impactctl.steering import dimit
from impactctl.steering.trajectory import Segment, Trajectory
from impactctl.taskfile import StepModel, TaskFile
from impactctl.types import JointLimits, JointState

#: Velocity below which an arm counts as at rest [rad/s].
REST_TOL = 1e-9
#: A leg whose inverse-dynamics torques exceed the limits (impactctl.planning.torque) is re-planned with
#: slower accelerations at most this often (the last plan is kept).
TORQUE_REPLANS = 3


@dataclass(frozen=True, kw_only=True)
class StepLegs:
    """One planned step, times relative to its start [s].

    Attributes:
        pieces: The moving arms' trajectory pieces, in order (approach legs, squeezes, retreat).
        events: The step's events (times relative to the step start).
        via_points: Per via-point and arm, the planned state (times relative to the step start).
        lower_bound_s: Sum of the legs' minimum-time lower bounds [s].
        objects_after: The objects once the step is over.
        chosen_prediction: Prediction fields of the via-point candidates the planner picked.
        chosen_data: Skill data of the picked candidates.
    """

    pieces: list[Piece]
    events: list[TimedEvent]
    via_points: list[ViaPointRecord]
    lower_bound_s: float
    objects_after: dict[str, ObjectState]
    chosen_prediction: dict[str, Any]
    chosen_data: dict[str, Any]
    flow: FlowOn | None = None


@dataclass(frozen=True)
class FlowOn:
    """A one-arm release the step ended braking to rest after, which the next step of the same arm may flow on
    from instead (planned from the moving release state, the braking leg dropped).

    Attributes:
        step_index: The releasing step.
        arms: Its (one) arm.
        t_release_s: Task time of the release via-point [s].
        brake: The braking leg after the release (from the release state to rest).
        check: The skill's check of the arm's motion after the release (the flying parcel), None: clear.
        into: The leg into the release (for its landing dispersion).
        held: The objects just before the release.
        step: The releasing step's model.
    """

    step_index: int
    arms: tuple[str, ...]
    t_release_s: float
    brake: Trajectory
    check: Callable[[Trajectory], str | None]
    into: Trajectory
    held: dict[str, ObjectState]
    step: Any

    def after(self, brake_s: float, legs: StepLegs) -> Trajectory:
        """The arm's motion after the release when the next step's ``legs`` start ``brake_s`` [s] into the
        braking leg."""
        return Trajectory.concat(*self.braked(brake_s), *(p.trajectory for p in legs.pieces))

    def braked(self, brake_s: float) -> tuple[Trajectory, ...]:
        """The braking leg's first ``brake_s`` [s] (none at 0: the next step starts at the release)."""
        return (self.brake.sub(0.0, brake_s),) if brake_s > 0.0 else ()


def _planner_options(task: TaskFile) -> PlannerOptions:
    return task.planner.library_options()  # every library option, as the task file's planner section sets it


def initial_world(task: TaskFile, cell: Cell) -> WorldState:
    """The world at t = 0: every arm at home and at rest, objects where the task file puts them."""
    robots = {name: JointState(arm.home) for name, arm in cell.arms.items()}
    objects: dict[str, ObjectState] = {}
    for name, spec in task.objects.items():
        if spec.pose is not None:
            T = se3_to_matrix(pose_to_se3(spec.pose))
            objects[name] = ObjectState(name, Pose(T[:3, 3], T[:3, :3]), resting=True)
        elif spec.held_by is not None:  # the task file gives exactly one of pose and held_by
            arm = cell.arms[spec.held_by]
            tool_T_obj = suction_grasp(np.asarray(spec.size))
            T = se3_to_matrix(arm.fk(arm.home)) @ tool_T_obj
            objects[name] = ObjectState(name, Pose(T[:3, 3], T[:3, :3]), held_by=(spec.held_by,),
                                        tool_T_object={spec.held_by: tool_T_obj}, resting=False)
    return WorldState(0.0, robots, objects)


class Sequencer:
    """Plans a whole task file.

    Args:
        task: The validated task file.
        cell: The loaded cell named by the task file.
        seed: Seed of the random generator (IK restarts, sampling); overrides ``task.planner.seed``.
        progress: Optional callback ``progress(step_index, n_steps, label)``.
    """

    def __init__(self, task: TaskFile, cell: Cell, seed: int | None = None,
                 progress: Callable[[int, int, str], None] | None = None) -> None:
        self.task = task
        self.cell = cell
        self.seed = task.planner.seed if seed is None else int(seed)
        self.rng = np.random.default_rng(self.seed)
        self.options = replace(_planner_options(task), seed=self.seed)
        self.progress = progress
        self.fixtures = fixture_geometries(task.fixtures)
        #: Labels of the current step's legs whose search a wall-clock safety cap ended (PlanResult.time_capped).
        self._time_capped_legs: list[str] = []

    def planning_limits(self, arms: Sequence[str]) -> JointLimits:
        """The arms' joint limits with the acceleration bound scaled by ``planner.acceleration_fraction``:
        a minimum-time trajectory rides its limits, and the 1 kHz tracker needs headroom to correct
        errors (the tracker itself enforces the full limits)."""
        lim = self.cell.limits(list(arms))
        return replace(lim, a_max=lim.a_max * self.task.planner.acceleration_fraction)

    # ------------------------------------------------------------------ collision
    def _checker(self, arms: tuple[str, ...], world: WorldState, exclude: set[str],
                 extra: tuple[BoxGeometry, ...] = ()) -> CollisionChecker:
        """Validity checker for planning ``arms``: the simulation's world (:mod:`impactctl.planning.world_model`);
        free objects are obstacles except those the step manipulates (``exclude``: it touches them on purpose),
        and so are the ``extra`` ones (a via-point's ``approach_obstacles``)."""
        return planning_checker(self.cell, arms, world, {n: o.size for n, o in self.task.objects.items()},
                                [*self.fixtures, *extra], ground_height(self.task.fixtures), PLANNING_MARGIN, exclude)

    # ------------------------------------------------------------------ main loop
    def plan(self) -> SequencePlan:
        """Plan every step.

        Raises:
            PlanningError: A step's plan failed; ``err.step_index`` names it, ``err.planned`` holds the
                records of the steps planned before it.
            StepError: A skill refused its step (bad input); ``err.yaml_path`` starts with ``steps[i]``.
        """
        records: list[StepRecord] = []  # filled step by step: on a failure, the steps planned before it
        try:
            return self._plan(records)
        except PlanningError as err:
            raise err.at_step(len(records), records) from None
        except StepError as err:
            raise err.at_step(len(records)) from None
        finally:
            clear_checker_cache()  # the cached checkers serve this plan only (native memory, impactctl.planning)
            toss_ahead.forget()  # and so do the tosses planned ahead for a pick (impactctl.skills.toss_ahead)
            trim_heap()  # and their pages go back to the OS before a long task's simulation (impactctl.heap)

    def _plan(self, records: list[StepRecord]) -> SequencePlan:
        task, cell = self.task, self.cell
        world = initial_world(task, cell)
        initial = world
        pieces: dict[str, list[Piece]] = {n: [] for n in cell.arm_names}
        events: list[TimedEvent] = []
        n_steps = len(task.steps)
        flow: FlowOn | None = None  # the previous step's release this step may flow on from
        for i, step in enumerate(task.steps):
            if self.progress:
                self.progress(i, n_steps, step.skill)
            t_plan0 = time.perf_counter()
            skill = registry.get(step.skill)
            arms = step.robots_used()
            for n in cell.arm_names:
                if n not in arms and np.any(np.abs(world.robots[n].qd) > REST_TOL):
                    raise PlanningError(
                        f"steps[{i}]: arm {n!r} is still moving when step {i} ({step.skill}) starts without it",
                        hint="end the previous step of that arm at rest (a retreat or a move with qd = 0)")

            def step_checker(w: WorldState = world, a: tuple[str, ...] = arms,
                             s: StepModel = step) -> CollisionChecker:
                return self._checker(a, w, set(s.objects_used()))

            ctx = SkillContext(cell, task, world, i, self.rng, checker=step_checker)
            self._time_capped_legs = []
            splan: SkillPlan = skill.plan(step, ctx)
            if flow is not None and flow.arms == arms:  # the previous step released: flow on from it, or stop
                legs, start, brake_s = self._flow_on(i, step, arms, splan, world, flow)
                if brake_s is not None:  # the previous step ends at (or just after) its release
                    world = start
                    self._cut_brake(flow, brake_s, world, legs, pieces, records)
            else:
                legs = self._plan_step(i, step, arms, splan, world)
            flow = legs.flow
            t0 = world.time
            duration = sum(p.trajectory.duration for p in legs.pieces)
            # append this step's pieces for the moving arms, holds for the others
            t = t0
            for p in legs.pieces:
                placed = Piece(t, p.robots, p.trajectory, i, p.phase)
                for arm in p.robots:
                    pieces[arm].append(placed)
                t += p.trajectory.duration
            end_states = self._end_states(legs.pieces, world)
            for n in cell.arm_names:
                if n not in arms and duration > 0:
                    pieces[n].append(Piece(t0, (n,), _hold(world.robots[n], duration), i, "hold"))
            events.extend(replace(e, time_s=e.time_s + t0) for e in legs.events)
            via_rows = [replace(v, time_s=v.time_s + t0) for v in legs.via_points]
            records.append(StepRecord(
                index=i, skill=step.skill, robots=tuple(arms), t_start_s=t0, t_end_s=t0 + duration,
                via_points=via_rows, trajectory_duration_s=duration, lower_bound_s=legs.lower_bound_s,
                planning_time_s=time.perf_counter() - t_plan0,
                prediction={**splan.prediction, **legs.chosen_prediction},
                data=to_jsonable({**splan.data, **legs.chosen_data}),
                warnings=tuple(splan.warnings) + _time_cap_warnings(self._time_capped_legs, self.options)))
            world = WorldState(t0 + duration, end_states, legs.objects_after)
        if self.progress:
            self.progress(n_steps, n_steps, "done")
        total = world.time
        for n in cell.arm_names:  # an arm never used still needs a reference
            if not pieces[n]:
                pieces[n].append(Piece(0.0, (n,), _hold(initial.robots[n], max(total, 1e-3)), 0, "hold"))
        events.sort(key=lambda e: e.time_s)
        return SequencePlan(tuple(cell.arm_names), {n: cell.arms[n].nq for n in cell.arm_names}, pieces,
                            events, records, initial, total)

    # ------------------------------------------------------------------ one step
    def _plan_step(self, i: int, step: Any, arms: tuple[str, ...], splan: SkillPlan, world: WorldState) -> StepLegs:
        """Legs of one step: start → via-points (in order) → retreat. Times are relative to the step start."""
        cell = self.cell
        objects = dict(world.objects)
        manipulated = set(step.objects_used())
        state = JointState.concat(*(world.robots[a] for a in arms))
        legs: list[Piece] = []
        events: list[TimedEvent] = []
        vias: list[ViaPointRecord] = []
        lower_total = 0.0
        t = 0.0
        chosen_prediction: dict = {}
        chosen_data: dict = {}
        sizes = [cell.arms[a].nq for a in arms]
        flow: FlowOn | None = None

        def moved(base: WorldState, at: float, s: JointState, objs: dict[str, ObjectState]) -> WorldState:
            """``base`` with the step's arms in state ``s`` at step time ``at`` [s]."""
            return WorldState(world.time + at, {**base.robots, **dict(zip(arms, s.split(sizes), strict=True))}, objs)

        live = WorldState(world.time, dict(world.robots), objects)
        for k, vp in enumerate(splan.via_points):
            vp_arms = tuple(vp.robots)
            if vp_arms != arms:
                raise PlanningError(f"steps[{i}]: via-point {k} concerns arms {vp_arms}, the step moves {arms}")
            held_by_all = [o for o in objects.values() if len(o.held_by) > 1 and set(o.held_by) <= set(arms)]
            if held_by_all:
                traj, c_index, lower = self._carry(i, k, vp, held_by_all[0], state, splan,
                                                   self._checker(arms, live, manipulated))
            else:
                checker = self._checker(arms, live, manipulated, vp.approach_obstacles)
                res, c_index = self._checked_birrt(i, k, vp, state, arms, checker, self._loads(objects, arms))
                assert res.trajectory is not None  # _birrt raises otherwise
                traj, lower = res.trajectory, res.lower_bound
            if vp.event == "release" and float(np.max(np.abs(state.qd), initial=0.0)) <= REST_TOL:
                wait = _to_tick(world.time + t + traj.duration - vp.event_delay_s)  # release on a control tick
                if wait > 0.0:
                    legs.append(Piece(t, arms, _hold(state, wait), i, "wait"))
                    t += wait
            elif vp.event == "release" and not held_by_all and np.any(vp.candidates[c_index].qd != 0.0):
                # moving start, moving release (a toss): the leg itself a little longer
                traj = self._release_on_tick(world.time + t, traj, vp.candidates[c_index], vp.event_delay_s, arms,
                                             checker, self._loads(objects, arms))
            if vp.candidate_predictions:  # what the skill predicts for the candidate the planner chose
                extra = dict(vp.candidate_predictions[c_index])
                chosen_data.update(extra.pop("data", {}))
                chosen_prediction.update(extra)
            legs.append(Piece(t, arms, traj, i, vp.label or (vp.event or "approach")))
            t += traj.duration
            lower_total += lower
            end = traj.end_state
            for a, s in zip(arms, end.split(sizes), strict=True):
                vias.append(ViaPointRecord(a, t, tuple(s.q.tolist()), tuple(s.qd.tolist()), vp.event))
            if vp.event is not None:
                events.append(TimedEvent(max(t - vp.event_delay_s, 0.0), vp.event, arms,
                                         next(iter(manipulated), None), i, _event_data(vp)))
            state = end
            objects = self._carried(objects, end, arms)
            held = objects  # before the event: a released object's grasp (the release's dispersion)
            objects = self._apply_event(vp, objects, splan, end, arms)
            live = moved(live, t, end, objects)
            if vp.event == "contact":  # pads press into the faces and stop: the squeeze
                stop = self._stop_leg(state, arms)
                legs.append(Piece(t, arms, stop, i, "squeeze"))
                t += stop.duration
                state = stop.end_state
                objects = self._regrasp(objects, state, arms)
                live = moved(live, t, state, objects)
                require_clear(stop, self._checker(arms, live, manipulated), f"steps[{i}]: the squeeze")
            if vp.event in ("release", "impact") and (len(arms) == 1 or vp.after_event) \
                    and k == len(splan.via_points) - 1:  # two arms: when the skill gives their post-release leg
                brake = self._release_brake(state, arms, vp, c_index)  # to rest, then back to safety from rest
                legs.append(Piece(t, arms, brake, i, "brake"))
                if len(arms) == 1:
                    dispersion = release_dispersion(cell.arms[arms[0]], held, step, traj, brake)  # release_motion
                    chosen_prediction.update(dispersion.prediction)
                    chosen_data.update(dispersion.data)
                    check = vp.flow_checks[c_index] if c_index < len(vp.flow_checks) else None
                    if check is not None:  # the next step may flow on from the release instead of braking
                        flow = FlowOn(i, arms, world.time + t, brake, check, traj, held, step)
                t += brake.duration
                state = brake.end_state
                live = moved(live, t, state, objects)
                require_clear(brake, self._checker(arms, live, manipulated),
                              f"steps[{i}]: the braking after the release")
        # objects the step leaves free take the skill's predicted state; held ones were tracked above
        objects = {**objects, **{k: v for k, v in splan.objects_after.items()
                                 if not (k in objects and objects[k].held_by and v.held_by)}}
        objects = self._carried(objects, state, arms)
        # retreat: every arm with a retreat state goes there and ends at rest
        goal_parts = [splan.retreat.get(a) for a in arms]
        if any(g is not None for g in goal_parts):
            if any(g is None for g in goal_parts):
                raise PlanningError(f"steps[{i}]: the skill gives a retreat for some of its arms only")
            goal = JointState.concat(*(g for g in goal_parts if g is not None))
            checker = self._checker(arms, live, manipulated)
            res = self._birrt(i, len(splan.via_points), "retreat", state, [goal], arms, checker,
                              self._loads(objects, arms))
            assert res.trajectory is not None  # _birrt raises otherwise
            legs.append(Piece(t, arms, res.trajectory, i, "retreat"))
            t += res.trajectory.duration
            lower_total += res.lower_bound
            flow = None  # the arms go back to safety: they end at rest
        return StepLegs(pieces=legs, events=events, via_points=vias, lower_bound_s=lower_total, objects_after=objects,
                        chosen_prediction=chosen_prediction, chosen_data=chosen_data, flow=flow)

    def _flow_on(self, i: int, step: Any, arms: tuple[str, ...], splan: SkillPlan, world: WorldState,
                 flow: FlowOn) -> tuple[StepLegs, WorldState, float | None]:
        """The step's legs after the previous step's release, the world they start in and how long the braking
        leg ran before them [s] (None: to rest, ``world``).

        The arm flows on from the moving release state (as through a via-point) or from the braking leg
        ``FLOW_BRAKE_S`` into it, the first of those whose motion after the release the skill's check lets
        through; it stops first when that is quicker: when the flowing first leg is longer than the braking
        leg plus the minimum-time leg from rest (a lower bound), the step is planned from rest too and the
        quicker of the two kept (ends compared: braking + the step's legs).
        """
        limits = self.planning_limits(arms)
        ways = [dimit.steer(JointState(world.robots[arms[0]].q), c, limits) for c in splan.via_points[0].candidates]
        rest_bound = flow.brake.duration + min((w.duration for w in ways if w is not None), default=0.0)
        best: tuple[float, StepLegs, WorldState, float] | None = None
        for brake_s in (b for b in FLOW_BRAKE_S if b < flow.brake.duration):
            at = flow.brake.state_at(brake_s)
            moving = WorldState(flow.t_release_s + brake_s,
                                {**world.robots, flow.arms[0]: JointState(at.q, at.qd)}, world.objects)
            try:
                legs = self._plan_step(i, step, arms, splan, moving)
            except (PlanningError, InfeasibleSkill):  # no leg from this moving state
                continue
            if flow.check(flow.after(brake_s, legs)) is not None:
                continue
            total = brake_s + sum(p.trajectory.duration for p in legs.pieces)
            if best is None or total < best[0]:
                best = (total, legs, moving, brake_s)
            if brake_s + legs.pieces[0].trajectory.duration <= rest_bound:
                break  # stopping first cannot be quicker
        rest = None
        if best is None or best[3] + best[1].pieces[0].trajectory.duration > rest_bound:
            rest = self._plan_step(i, step, arms, splan, world)
        if best is None or (rest is not None and flow.brake.duration + sum(p.trajectory.duration for p in rest.pieces)
                            <= best[0]):
            assert rest is not None
            return rest, world, None
        return best[1], best[2], best[3]

    def _cut_brake(self, flow: FlowOn, brake_s: float, moving: WorldState, legs: StepLegs,
                   pieces: dict[str, list[Piece]], records: list[StepRecord]) -> None:
        """The releasing step ends ``brake_s`` into its braking leg (``moving.time``): the leg (the arm's last
        piece) and the other arms' holds over it are cut there, its record ends there and its landing dispersion
        is that of the motion the arm runs after the release."""
        arm = flow.arms[0]
        last = pieces[arm][-1]
        assert last.phase == "brake" and last.step_index == flow.step_index
        braked = flow.braked(brake_s)
        if braked:
            pieces[arm][-1] = replace(last, trajectory=braked[0])
        else:
            pieces[arm].pop()
        for n, own in pieces.items():
            hold = own[-1] if own and n != arm else None
            if hold is not None and hold.step_index == flow.step_index and hold.phase == "hold":
                own[-1] = replace(hold, trajectory=_hold(moving.robots[n], moving.time - hold.t0_s))
        dispersion = release_dispersion(self.cell.arms[arm], flow.held, flow.step, flow.into,
                                        flow.after(brake_s, legs))
        rec = records[-1]
        records[-1] = replace(rec, t_end_s=moving.time,
                              trajectory_duration_s=rec.trajectory_duration_s - (rec.t_end_s - moving.time),
                              prediction={**rec.prediction, **dispersion.prediction},
                              data={**rec.data, **to_jsonable(dispersion.data)})

    def _carried(self, objects: dict[str, ObjectState], state: JointState, arms: Sequence[str]
                 ) -> dict[str, ObjectState]:
        """Held objects move with their (first) holder: pose = FK(q) · tool_T_object."""
        out = dict(objects)
        qs = dict(zip(arms, state.split([self.cell.arms[a].nq for a in arms]), strict=True))
        for name, obj in objects.items():
            holder = next((a for a in obj.held_by if a in qs), None)
            if holder is not None:
                T = se3_to_matrix(self.cell.arms[holder].fk(qs[holder].q)) @ obj.tool_T_object[holder]
                out[name] = replace(obj, pose=Pose(T[:3, 3], T[:3, :3]))
        return out

    def _end_states(self, legs: list[Piece], world: WorldState) -> dict[str, JointState]:
        robots = dict(world.robots)
        for p in legs:
            parts = p.trajectory.end_state.split([self.cell.arms[a].nq for a in p.robots])
            robots.update(zip(p.robots, parts, strict=True))
        return robots

    def _birrt(self, i: int, k: int, label: str, start: JointState, goals: list[JointState], arms: Sequence[str],
               checker: CollisionChecker, loads: Sequence[HeldLoad] = ()) -> PlanResult:
        def leg(limits: JointLimits) -> PlanResult:
            def plan(edge_resolution_rad: float) -> PlanResult:
                options = replace(self.options, edge_resolution_rad=edge_resolution_rad)
                return BiRRT(limits, checker.is_valid, options).plan(start, goals, self.rng)

            return accept_leg(plan, checker, f"steps[{i}]: the leg to {label}", self.options.edge_resolution_rad)

        robots = [self.cell.arms[a] for a in arms]
        limits = self.planning_limits(arms)
        res = leg(limits)
        excess: TorqueExcess | None = None  # the kept leg's excess over the torque budget
        for attempt in range(TORQUE_REPLANS + 1):  # a leg over the budget: re-planned with slower accelerations
            excess = None if res.trajectory is None else torque_excess(robots, res.trajectory, loads)
            if excess is None or excess.scale <= 0.0 or attempt == TORQUE_REPLANS:
                break  # within the budget, not even holding still fits, or the last re-plan is kept
            retry = leg(limits := slower(limits, excess))
            if not retry.found:
                break
            res = retry
        if res.trajectory is not None:
            limit = limit_excess(robots, res.trajectory, loads, excess)  # still over the budget: over the limits?
            kept = [j for j in range(len(goals)) if j != res.goal_index]
            if limit is not None and kept:
                # the goal it reached asks too much even slower: the leg to another of the via-point's states
                alternative = self._birrt(i, k, label, start, [goals[j] for j in kept], arms, checker, loads)
                assert alternative.goal_index is not None  # _birrt raises otherwise
                return replace(alternative, goal_index=kept[alternative.goal_index])
            self._require_torque(i, label, limit, loads)
        if res.time_capped:
            self._time_capped_legs.append(label)
        if not res.found:
            where = checker.first_collision(start.q) if res.status.name == "START_INVALID" and k == 0 else None
            if where:  # the step starts in collision (the task's initial poses, or objects left there): bad input
                raise InfeasibleSkill(f"{', '.join(arms)} {'starts' if len(arms) == 1 else 'start'} this step in "
                                      f"collision: {where}",
                                      hint="move the fixture or object named away from the arm's pose at the start "
                                           "of the step (home for a first step)", condition="collision-free start")
            detail, hint = _failure_cause(res.status.name, start, goals, checker, self.options)
            raise PlanningError(f"steps[{i}]: no trajectory to {label} for {', '.join(arms)}: "
                                f"{res.status.name}{detail}", hint=hint, status=res.status.name)
        return res

    def _checked_birrt(self, i: int, k: int, vp: ViaPoint, start: JointState, arms: tuple[str, ...],
                       checker: CollisionChecker, loads: Sequence[HeldLoad]) -> tuple[PlanResult, int]:
        """The leg to one of ``vp``'s candidates that passes the skill's check of the candidate reached
        (``ViaPoint.goal_checks``, e.g. a grab's lift from it): a refused candidate is dropped and the leg planned
        again to the others. A candidate refused only by a :class:`~impactctl.skills.base.Preference` is kept when the
        leg reaches none of the others. Returns (the leg, the index of the candidate it reaches)."""
        label = vp.label or vp.event or "via-point"
        kept = list(range(len(vp.candidates)))
        preferred_against: tuple[PlanResult, int] | None = None  # the first leg reached a merely dispreferred one
        refused: str | None = None  # the last refusal: why the candidates the legs reached were dropped
        while True:
            try:
                res = self._birrt(i, k, label, start, [vp.candidates[j] for j in kept], arms, checker, loads)
            except PlanningError as err:
                if preferred_against is not None:
                    return preferred_against
                if refused is None:
                    raise
                raise PlanningError(f"{err.message}; the {label} states it reached before were refused: {refused}",
                                    hint=err.hint, status=err.status) from err
            assert res.goal_index is not None  # _birrt raises otherwise
            c = kept[res.goal_index]
            check = vp.goal_checks[c] if c < len(vp.goal_checks) else None
            refusal = check() if check is not None else None
            if refusal is None:
                return res, c
            if isinstance(refusal, Preference) and preferred_against is None:
                preferred_against = (res, c)
            refused = refusal
            kept.remove(c)
            if not kept:
                if preferred_against is not None:
                    return preferred_against
                raise PlanningError(f"steps[{i}]: every state of {label} the leg reaches is refused: {refusal}",
                                    hint="check the skill's via-points (its candidates and their checks)")

    def _require_torque(self, i: int, label: str, excess: TorqueExcess | None, loads: Sequence[HeldLoad]) -> None:
        """Refuse a leg that, after the slower re-plans, still asks a joint for more than its torque limit (not
        only its budget; ``excess``: where, or None): the tracker would cap the command and leave the plan (one
        world: the planner's dynamics are the simulation's)."""
        if excess is None:
            return
        held = ", ".join(f"{ld.mass:g} kg" for ld in loads) or "nothing"
        raise PlanningError(f"steps[{i}]: the leg to {label} needs {excess.ratio:.2f} x the torque limit of "
                            f"{excess.joint} at t = {excess.time_s:.3f} s (holding {held}), also when planned "
                            f"slower", hint="lighten the parcel (objects.<name>.mass) or hold it closer to the "
                                            "arm's base; the arm cannot carry it along this leg")

    @staticmethod
    def _two_arm_torque_error(i: int, label: str, excess: TorqueExcess, loads: Sequence[HeldLoad]) -> PlanningError:
        """The refusal of a two-arm leg (``label``) that asks a joint for more than its torque limit at every
        candidate state: where (arm/joint, time into the leg), by how much [N m], what the arms hold and squeeze,
        and what to change."""
        shares = ", ".join(f"{ld.arm} {ld.mass:g} kg" for ld in loads) or "nothing"
        squeeze = ", ".join(f"{ld.arm} {float(np.linalg.norm(f)):g} N" for ld in loads
                            if (f := ld.tool_force) is not None) or "none"
        return PlanningError(
            f"steps[{i}]: {label} needs {excess.ratio:.2f} x the torque limit of {excess.joint} at t = "
            f"{excess.time_s:.3f} s into the leg ({excess.torque_nm:.1f} N m, limit {excess.limit_nm:.1f} N m; "
            f"shares held {shares}, pads squeezing {squeeze}) at every candidate state (a carry slowed down where "
            "its accelerations are the cause)",
            hint="a lighter parcel (objects.<name>.mass), a smaller squeeze_force of the grab (its friction must "
                 "still hold the parcel), or a slower, shorter carry (a nearer target, a lower lift_height)")

    def _carry(self, i: int, k: int, vp: ViaPoint, obj: ObjectState, state: JointState, splan: SkillPlan,
               checker: CollisionChecker) -> tuple[Trajectory, int, float]:
        """Dual-arm leg to one of the via-point's candidates, collision-checked at 1 kHz: a carry in the
        object's task space to a state at rest, a run-up (:func:`impactctl.planning.run_up.run_up`) into a
        moving one (a two-arm release). Returns (trajectory, chosen candidate index, lower bound [s])."""
        releases = splan.carry_targets
        if not releases:
            raise PlanningError(f"steps[{i}]: via-point {k} moves an object held by two arms, but the skill "
                                "gives no object state to carry it to")
        last_err = None
        arms = tuple(vp.robots)
        loads = self._loads({obj.name: obj}, arms)  # their shares and the pads' squeeze (planning.torque)
        over: list[tuple[Trajectory, int, float, TorqueExcess]] = []  # the candidates over the torque budget
        for c, goal in enumerate(releases):
            try:
                if np.any(goal.twist != 0.0):
                    run = reuse_run_up(vp.run_ups[c] if c < len(vp.run_ups) else None, self.cell, arms,
                                       obj.tool_T_object, state, vp.candidates[c], self.planning_limits(arms),
                                       rng=self.rng, checker=checker, loads=loads)  # the skill's, when it has one
                    leg, lower, excess = run.trajectory, run.duration, run.torque
                else:
                    res = carry(self.cell, arms, obj.tool_T_object, state, obj, goal, rng=self.rng, checker=checker,
                                loads=loads)
                    leg, lower, excess = res.trajectory, res.lower_bound_s, res.torque
            except (PlanningError, UnreachableTarget) as err:  # try the next candidate
                last_err = err
                continue
            if excess is None:
                return leg, c, lower
            over.append((leg, c, lower, excess))  # over the budget: the next candidate may fit
        if over:  # none within the budget: the first within the limit is kept (as _birrt keeps its last re-plan)
            return self._within_limit(i, f"the two-arm leg to {vp.label or vp.event or 'via-point'}", over, arms,
                                      loads)
        raise PlanningError(f"steps[{i}]: the arms cannot carry {obj.name} to any of the {len(releases)} "
                            f"candidate states of via-point {k}: {last_err}")

    def _within_limit(self, i: int, label: str, over: Sequence[tuple[Trajectory, int, float, TorqueExcess]],
                      arms: tuple[str, ...], loads: Sequence[HeldLoad]) -> tuple[Trajectory, int, float]:
        """The first of the two-arm legs ``over`` (trajectory, candidate, lower bound, excess), all over the
        torque budget, that stays within the torque limits; refused (naming the arm, joint, time and excess of the
        least excess) when each asks a joint for more than its limit, which the tracker would cap."""
        robots = [self.cell.arms[a] for a in arms]
        worst = []
        for leg, c, lower, excess in over:
            limit = limit_excess(robots, leg, loads, excess)
            if limit is None:
                return leg, c, lower
            worst.append(limit)
        raise self._two_arm_torque_error(i, label, min(worst, key=lambda e: e.ratio), loads)

    def _loads(self, objects: dict[str, ObjectState], arms: Sequence[str]) -> list[HeldLoad]:
        """What the arms carry (their share of each held object's mass), for the legs' torque check."""
        out = []
        for name, obj in objects.items():
            spec = self.task.objects.get(name)
            if spec is not None and set(obj.held_by) & set(arms):  # each holder's share, as the simulation's
                shares = held_loads({a: obj.tool_T_object[a] for a in obj.held_by}, spec.mass,
                                    spec.principal_inertia(), spec.size, obj.squeeze_force)
                out += [ld for ld in shares if ld.arm in arms]
        return out

    def _stop_leg(self, state: JointState, arms: Sequence[str]) -> Trajectory:
        """Minimum-time stop from the contact state, continuing along the motion (the pads' squeeze)."""
        limits = self.planning_limits(arms)
        # braking distance per joint at its acceleration limit, then synchronised to the slowest
        goal_q = state.q + state.qd * np.abs(state.qd) / (2.0 * limits.a_max)
        seg = dimit.steer(state, JointState(goal_q), limits, check_position_limits=True)
        if seg is None:
            raise PlanningError("cannot stop after contact within the joint limits")
        return Trajectory((seg,))

    def _release_on_tick(self, t_start: float, traj: Trajectory, release: JointState, delay_s: float,
                         arms: tuple[str, ...], checker: CollisionChecker, loads: Sequence[HeldLoad]) -> Trajectory:
        """The leg ``traj`` (starting moving at task time ``t_start``) into a release, lengthened so that the
        release falls on a control tick (:func:`impactctl.skills.release_motion.release_on_tick`), when the
        longer leg is collision-free at 1 kHz and within the torque budget; else ``traj`` unchanged."""
        wait = _to_tick(t_start + traj.duration - delay_s)
        if wait <= 0.0:
            return traj
        robots = [self.cell.arms[a] for a in arms]

        def accept(leg: Trajectory) -> bool:
            return leg_collision(leg, checker) is None and torque_excess(robots, leg, loads) is None

        return release_on_tick(traj, release, wait, CONTROL_PERIOD_S, self.planning_limits(arms), accept) or traj

    def _release_brake(self, state: JointState, arms: tuple[str, ...], vp: ViaPoint, c_index: int) -> Trajectory:
        """The leg to rest after a one-arm release or impact: the skill's post-event leg of the chosen candidate
        (``vp.after_event``, e.g. a toss's escape out of the parcel's way), else every joint brakes at
        ``planner.acceleration_fraction`` of its acceleration limit (the toss skill keeps that stop inside the
        position limits and checks either leg against the world and the parcel)."""
        leg = vp.after_event[c_index] if c_index < len(vp.after_event or ()) else None
        leg = leg() if callable(leg) else leg  # built for the chosen candidate only (ViaPoint.after_event)
        if leg is not None and np.allclose(leg.start_state.q, state.q, atol=1e-9) \
                and np.allclose(leg.start_state.qd, state.qd, atol=1e-9):
            return leg
        return braking_trajectory(state, self.planning_limits(arms).a_max)

    def _regrasp(self, objects: dict[str, ObjectState], state: JointState, arms: Sequence[str]
                 ) -> dict[str, ObjectState]:
        """After the squeeze, the grasp is where the tools actually are relative to the object."""
        out = dict(objects)
        qs = dict(zip(arms, state.split([self.cell.arms[a].nq for a in arms]), strict=True))
        for name, obj in objects.items():
            if obj.held_by and set(obj.held_by) <= set(arms):
                T_obj = obj.pose.as_matrix()
                grasps = {a: np.linalg.inv(se3_to_matrix(self.cell.arms[a].fk(qs[a].q))) @ T_obj
                          for a in obj.held_by}
                out[name] = replace(obj, tool_T_object=grasps)
        return out

    def _apply_event(self, vp: ViaPoint, objects: dict[str, ObjectState], splan: SkillPlan, end: JointState,
                     arms: Sequence[str]) -> dict[str, ObjectState]:
        """Object bookkeeping when a via-point's event fires (attach/contact: held; release: free)."""
        out = dict(objects)
        qs = dict(zip(arms, end.split([self.cell.arms[a].nq for a in arms]), strict=True))
        if vp.event in ("attach", "contact"):
            for name, after in splan.objects_after.items():
                if after.held_by:
                    out[name] = after
        elif vp.event == "release":
            for name, obj in objects.items():
                if obj.held_by and set(obj.held_by) & set(arms):
                    arm = obj.held_by[0]
                    T = se3_to_matrix(self.cell.arms[arm].fk(qs[arm].q)) @ obj.tool_T_object[arm]
                    out[name] = ObjectState(name, Pose(T[:3, 3], T[:3, :3]), resting=False)
        return out

def _time_cap_warnings(labels: Sequence[str], options: PlannerOptions) -> tuple[str, ...]:
    """A step warning naming the legs whose search a wall-clock safety cap ended before its iteration
    criteria: such a plan depends on the machine's speed and load, not only on the seed."""
    if not labels:
        return ()
    return (f"the search for the leg{'s' if len(labels) > 1 else ''} to {', '.join(dict.fromkeys(labels))} was "
            f"ended by a wall-clock cap (planner.time_budget_s {options.time_budget_s:g} s / shortcut_time_s "
            f"{options.shortcut_time_s:g} s): this plan depends on the machine's load, not only on the seed; "
            f"raise those caps for a reproducible plan",)


def _failure_cause(status: str, start: JointState, goals: list[JointState], checker: CollisionChecker,
                   options: PlannerOptions) -> tuple[str, str]:
    """(detail for the message, hint) naming the actual cause of a failed planning query."""
    if status == "START_INVALID":
        where = checker.first_collision(start.q)
        return (f" (start collides: {where})" if where else " (start outside the limits)",
                "the previous step ends in collision or outside the limits: change that step")
    if status == "GOAL_INVALID":
        causes = sorted({c for g in goals if (c := checker.first_collision(g.q)) is not None})
        what = "; ".join(causes) if causes else "outside the velocity/acceleration limits"
        return (f" (every goal state of the {len(goals)} is invalid: {what})",
                "move the target (or the fixture) so that the arm and what it holds clear it")
    if status == "TIMEOUT":
        return (f" (after the time budget {options.time_budget_s:g} s / {options.max_iterations} iterations)",
                "raise planner.time_budget_s (or planner.max_iterations), or move the target away from obstacles")
    return "", "check the skill's via-points"


def _event_data(vp: ViaPoint) -> EventData | None:
    """The via-point's event payload; a release without one is commanded ``event_delay_s`` early."""
    if vp.event_data is None and vp.event == "release":
        return ReleaseData(vp.event_delay_s)
    return vp.event_data


#: How long the arm brakes after a one-arm release before the next step flows on from its moving state [s],
#: tried in order (:meth:`Sequencer._flow_on`): a leg that turns at once may sweep the tool into the parcel
#: while it leaves the face; braking first lets it get clear.
FLOW_BRAKE_S = (0.0, 0.03, 0.06, 0.1)

#: The tracker's (and the simulation's) control period [s]: a release is commanded at one of its ticks.
CONTROL_PERIOD_S = 1e-3


def _to_tick(t: float) -> float:
    """How long to wait [s] from ``t`` to the next control tick (0 on a tick): a release commanded between two
    ticks happens at the later one, up to a period late — at a toss's 2-3 m/s of landing shift per second of
    delay (``landing_dispersion_m_per_s``) up to 3 mm off the target."""
    k = np.ceil(t / CONTROL_PERIOD_S - 1e-6)
    return max(float(k * CONTROL_PERIOD_S - t), 0.0)


def _hold(state: JointState, duration: float) -> Trajectory:
    """A constant trajectory at ``state`` (at rest) lasting ``duration`` [s]."""
    q = state.q
    coeffs = np.stack([q, np.zeros_like(q), np.zeros_like(q), np.zeros_like(q)], axis=-1)[None]
    return Trajectory((Segment(np.array([0.0, float(duration)]), coeffs),))


def plan_task(task: TaskFile, cell: Cell, seed: int | None = None,
              progress: Callable[[int, int, str], None] | None = None) -> SequencePlan:
    """Plan every step of ``task`` non-stop (see :class:`Sequencer`)."""
    return Sequencer(task, cell, seed, progress).plan()


__all__ = ["Sequencer", "plan_task", "initial_world"]
