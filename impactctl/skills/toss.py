"""The `toss` skill (paper sec. IV): throw a held object so that its CoM lands at a target.

The release state (the via-point: joint position **and** velocity) solves eq. 12 by multi-start
(:mod:`toss_release`, :mod:`toss_nlp`); the candidates are then filtered for orientation, collisions of the
arm, the held parcel and its flight (:mod:`toss_clearance`), and braking room. When none lands, the target is
outside the tossing workspace and :class:`UnreachableTarget` names the best landing point.

Two arms (``robots: [a, b]``) hold the object rigidly and release it at one instant: the NLP runs over
the stacked 14-DoF state with the second arm's grasp as equality constraints.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np

from impactctl import scene
from impactctl.errors import InfeasibleSkill, UnreachableTarget
from impactctl.scene import placement_problems
from impactctl.skills import toss_ahead, toss_cycle, toss_nlp, toss_outcome, toss_rest, toss_robust
from impactctl.skills.approach import planning_limits
from impactctl.skills.ballistics import G, ballistic_state
from impactctl.skills.base import ObjectState, Pose, Skill, SkillContext, SkillPlan, StepIssue, StepModel, ViaPoint
from impactctl.skills.cooperative import ObjectTarget
from impactctl.skills.grip import squeezed_grip
from impactctl.skills.lifecycle import Monitor, MonitorContext, Outcome, TrackingStats, Verdict
from impactctl.skills.lookahead import WayOn
from impactctl.skills.release_flow import FreeRelease
from impactctl.skills.steps import TossStep
from impactctl.skills.toss_clearance import ReleaseClearance
from impactctl.skills.toss_limits import (
    DEFAULT_ORIENTATION_WEIGHT,
    ORIENTATION_REFUSAL,
    ORIENTATION_WARN_RAD,
    OrientationFilter,
    binding_limit,
    orientation_error_rad,
)
from impactctl.skills.toss_release import (
    N_RANDOM_STARTS,
    ReleaseCandidate,
    ReleaseSolution,
    ReleaseSolver,
    with_landing_rotation,
)
from impactctl.skills.toss_two_arm import TwoArmClearance
from impactctl.spatial import inverse, matrix_to_rpy, rpy_to_matrix
from impactctl.types import JointState

if TYPE_CHECKING:
    from impactctl.plan_types import StepRecord
    from impactctl.planning.run_up import RunUp
    from impactctl.robot.model import Arm
    from impactctl.steering.trajectory import Trajectory
    from impactctl.taskfile import TaskFile

N_ARC = 50  # samples of the predicted arc (logging)
PANDA_REACH_M = 0.95  # [m] upper bound of the Panda tool point's distance from its shoulder (joint 2)
PANDA_SHOULDER_M = 0.333  # [m] shoulder height above the base
#: The default throw (no landing_velocity; docs/skills.md): tried in order until a candidate is clear —
#: descending >= 30 deg at >= 1 m/s released >= 0.2 m from the target, then steeper (over a rim), then,
#: with a warning, a flatter one.
DEFAULT_THROWS = (toss_nlp.ThrowCriterion(30.0, 1.0, 0.20), toss_nlp.ThrowCriterion(55.0, 1.5, 0.15),
                  toss_nlp.ThrowCriterion(15.0, 0.5, 0.10))


class TossSkill(Skill[TossStep]):
    """Throw a held object so that its CoM lands at ``target`` with ``landing_velocity`` (paper sec. IV).

    A TossSkill instance reuses its previous release states as initial guesses of later solves (the
    registry creates a fresh instance per step, so a plan stays reproducible for a given seed).
    """

    name = "toss"
    summary = "throw a held object to land at a target with a chosen landing velocity (sec. IV, eq. 12)"
    Step = TossStep
    outcome_fields = toss_outcome.FIELDS

    def __init__(self) -> None:
        self._solvers: dict[tuple[int, ...], ReleaseSolver] = {}

    # ------------------------------------------------------------------ validate-time checks
    def check(self, step: TossStep, task: TaskFile) -> list[StepIssue]:
        """Cheap physics checks (no NLP): landing velocity descending and reachable, target within reach."""
        issues: list[StepIssue] = []
        target = np.asarray(step.target.position, dtype=float)
        for msg in placement_problems("the landing target", target, getattr(task, "fixtures", {})):
            issues.append(StepIssue("target.position", msg))
        if step.objective == "cycle" and (step.landing_velocity is not None or len(step.robots_used()) != 1):
            issues.append(StepIssue("objective", "objective: cycle chooses among default throws of one arm: "
                                    "remove landing_velocity or use one robot"))
        if step.weights.position <= 0:
            issues.append(StepIssue("weights.position", "the landing position weight must be > 0 "
                                    "(with 0 the landing point is not controlled)"))
        try:
            desc = task.cell_description()
        except Exception:  # the cell itself is reported by the task-file checks
            return issues
        arms = [desc.arms[a] for a in step.robots_used() if a in desc.arms]
        if not arms:
            return issues
        v_max = min(a.limits.ee_linear_velocity for a in arms)
        w_max = min(a.limits.ee_angular_velocity for a in arms)
        lever = 0.0
        if task is not None and step.object in getattr(task, "objects", {}):
            lever = 0.5 * float(np.linalg.norm(task.objects[step.object].size)) + 0.05
        v_obj = v_max + w_max * lever  # fastest possible CoM release speed [m/s]
        z_release_max = max(a.base.position[2] for a in arms) + PANDA_SHOULDER_M + PANDA_REACH_M + lever
        z_apex = z_release_max + v_obj**2 / (2 * G)
        if target[2] >= z_apex:
            issues.append(StepIssue("target.position", f"landing height z = {target[2]:.3f} m is above the "
                                    f"highest point the object can reach ({z_apex:.2f} m); lower the target"))
            return issues
        # Farthest horizontal throw from a release at z_release_max with speed v_obj (upper bound).
        t_fall = (v_obj + np.sqrt(v_obj**2 + 2 * G * (z_release_max - target[2]))) / G
        reach = PANDA_REACH_M + lever + v_obj * t_fall
        dist = min(float(np.linalg.norm(target[:2] - np.asarray(a.base.position[:2]))) for a in arms)
        if dist > reach:
            issues.append(StepIssue("target.position", f"landing target is {dist:.2f} m from the nearest arm base; "
                                    f"no throw reaches farther than {reach:.2f} m"))
        if step.landing_velocity is not None:
            v = np.asarray(step.landing_velocity, dtype=float)
            if v[2] >= 0:
                issues.append(StepIssue("landing_velocity", f"landing velocity z = {v[2]} m/s must be < 0 "
                                        "(the object lands descending through the target height)"))
            v_land_max = np.sqrt(v_obj**2 + 2 * G * max(z_release_max - target[2], 0.0))
            if np.linalg.norm(v) > v_land_max:
                issues.append(StepIssue("landing_velocity", f"landing speed {np.linalg.norm(v):.2f} m/s exceeds "
                                        f"the fastest possible landing ({v_land_max:.2f} m/s) at this height"))
        return issues

    # ------------------------------------------------------------------ planning
    def _solver(self, arms: Sequence[Arm]) -> ReleaseSolver:
        key = tuple(id(a) for a in arms)
        if key not in self._solvers:
            self._solvers[key] = ReleaseSolver(arms)
        return self._solvers[key]

    def tells_ways(self, step: TossStep) -> bool:
        """Whether the pick before asks this step for its ways on (:func:`impactctl.skills.toss_ahead.asks`)."""
        return toss_ahead.asks(step)

    def ways_on(self, step: TossStep, ctx: SkillContext) -> tuple[WayOn, ...]:
        """The release states and the estimated way on from each, for the pick before to choose its IK branch
        (:mod:`impactctl.skills.toss_ahead`; ``objective: cycle`` only)."""
        return toss_ahead.ways_on(self, step, ctx)

    def plan(self, step: TossStep, ctx: SkillContext) -> SkillPlan:
        known = toss_ahead.planned_ahead(step, ctx)  # planned in this world already, by the pick before (ways_on)
        if known is not None:
            return known
        names = step.robots_used()
        obj = ctx.world.objects.get(step.object)
        if obj is None:
            raise InfeasibleSkill(f"no object {step.object!r} in the world", field="object")
        if set(obj.held_by) != set(names):
            held = ", ".join(obj.held_by) or "nobody"
            raise InfeasibleSkill(f"{step.object} is held by {held}, the toss uses "
                                  f"{', '.join(names)}", hint="pick (or grab) the object with these arms first",
                                  condition="held", field="robots")
        arms = [ctx.cell.arms[n] for n in names]
        spec = ctx.task.objects[step.object]
        inertia = np.asarray(spec.principal_inertia(), dtype=float)
        tool_T_obj = np.asarray(obj.tool_T_object[names[0]], dtype=float)
        grasp2 = None
        if len(names) == 2:
            grasp2 = inverse(np.asarray(obj.tool_T_object[names[1]], dtype=float))  # object_T_tool2
        target = np.asarray(step.target.position, dtype=float)
        v_des = np.zeros(3) if step.landing_velocity is None else np.asarray(step.landing_velocity, dtype=float)
        R_d = None if step.target.rpy is None else rpy_to_matrix(step.target.rpy)
        w_o = step.weights.orientation
        if R_d is not None and "orientation" not in step.weights.model_fields_set:
            w_o = DEFAULT_ORIENTATION_WEIGHT  # target.rpy given: honour it
        w = (step.weights.position, w_o, step.weights.velocity)
        current = [np.asarray(ctx.world.robots[n].q, dtype=float) for n in names]
        clearance = self._clearance(step, ctx, names, obj, spec, inertia, tool_T_obj)
        oriented = None if R_d is None else OrientationFilter(R_d, step.orientation_tolerance_rad, inertia)
        rest: toss_rest.RestCheck | None = toss_rest.rest_check(ctx.task.fixtures, ctx.task.objects,
                                                                ctx.world.objects, step.object)

        def accept(c: ReleaseCandidate) -> str | None:  # target.rpy and the rest first (cheap), then the clearance
            why = None if oriented is None else oriented.refusal(c)
            if why is None and rest is not None:
                c = with_landing_rotation(c, inertia)
                assert c.landing_rotation is not None
                why = rest.refusal(c.landing.position, c.landing.velocity, c.landing_rotation)
            if why is None and clearance is not None:
                why = clearance.refusal(c.state, c.object_pose, c.object_twist, c.landing.time_s)
            return why

        throws: tuple[toss_nlp.ThrowCriterion | None, ...] = (None,)
        if step.landing_velocity is None:
            throws = DEFAULT_THROWS
        refusals: list[str] = []
        best_attempt = None

        def search() -> tuple[ReleaseSolution | None, toss_nlp.ThrowCriterion | None]:
            """The throws in order, more IK branches when all are refused, until one has a candidate."""
            nonlocal best_attempt
            sol, throw = None, None
            for throw in throws:
                for n_random in (N_RANDOM_STARTS, 3 * N_RANDOM_STARTS):
                    sol = self._solver(arms).solve(current, ctx.rng, tool_T_obj, target, v_des, w, inertia, R_d,
                                                   grasp2, n_random=n_random, throw=throw, accept=accept)
                    refusals.extend(sol.refusals)
                    if sol.best_attempt is not None and (best_attempt is None or sol.best_attempt.position_error_m
                                                         < best_attempt.position_error_m):
                        best_attempt = sol.best_attempt
                    if sol.candidates or not sol.refusals:
                        break
                if sol is not None and sol.candidates:
                    break
            return sol, throw

        sol, throw = search()
        unsettled = [r for r in refusals if r.startswith(toss_rest.REFUSAL)]
        rest_warning = None
        if (sol is None or not sol.candidates) and unsettled:  # no release settles it safely: the best unchecked
            rest_warning = f"no release lets {step.object} come to rest safely: {max(unsettled, key=unsettled.count)}"
            rest = None
            refusals.clear()
            sol, throw = search()
        if sol is None or not sol.candidates:
            if oriented is not None and refusals and all(r.startswith(ORIENTATION_REFUSAL) for r in refusals):
                raise oriented.error(step.object)
            if refusals:
                common = max(set(refusals), key=refusals.count)
                raise InfeasibleSkill(
                    f"every release state that lands {step.object} at {np.round(target, 3).tolist()} "
                    f"is refused ({len(refusals)} candidates); most often: {common}",
                    hint="move the target or the obstacle, or give another safe landing_velocity",
                    condition="collision-free release", field="target")
            closest = None if best_attempt is None else best_attempt.landing.position.tolist()
            txt = "none found" if closest is None else "[" + ", ".join(f"{c:.3f}" for c in closest) + "]"
            raise UnreachableTarget(
                f"landing target {np.round(target, 3).tolist()} is outside the tossing "
                f"workspace of {', '.join(names)} (closest reachable: {txt})",
                hint="move the target towards the closest reachable point (`impactctl workspace --toss` "
                     "shows the workspace)", closest=closest, field="target")
        assert sol is not None
        if step.objective == "cycle" and throw is not None and len(names) == 1:  # toss_cycle
            limits = planning_limits(ctx, names)
            sol = toss_cycle.quickest_release(
                lambda t: self._solver(arms).solve(current, ctx.rng, tool_T_obj, target, v_des, w, inertia, R_d,
                                                   grasp2, throw=t, accept=accept,
                                                   turns_deg=toss_cycle.THROW_TURNS_DEG,
                                                   max_candidates=toss_cycle.CANDIDATES_PER_DISTANCE),
                sol, throw, ctx.world.robots[names[0]], limits, toss_cycle.next_goals(ctx, names[0]),
                None if not isinstance(clearance, ReleaseClearance) else
                lambda c, leg: clearance.way_on_clear(c.state, leg),
                None if R_d is not None else FreeRelease(arms[0], tool_T_obj, inertia, accept),
                toss_cycle.offered_after(ctx, names[0], limits))
        if step.robustness is not None:  # the release chosen for robustness (toss_robust)
            sol = toss_robust.robust_release(self._solver(arms), step, ctx, sol, tool_T_obj, inertia, accept, R_d)
        # every candidate (after any re-ordering above) carries the parcel's orientation at landing (its rest)
        sol = replace(sol, candidates=tuple(with_landing_rotation(c, inertia) for c in sol.candidates))
        warnings = self._warnings(step, arms, sol.candidates[0], v_des, R_d, throw) + \
            (() if rest_warning is None else (rest_warning,))
        legs = () if clearance is None else tuple(clearance.leg_after(c.state) for c in sol.candidates)
        run_ups = tuple(clearance.run_up_into(c.state) for c in sol.candidates) \
            if isinstance(clearance, TwoArmClearance) else ()
        # one arm, no robust release (chosen for the braking leg's motion): the next step may flow on from it
        flows = tuple(clearance.flow_check(c.state) for c in sol.candidates) \
            if isinstance(clearance, ReleaseClearance) and step.robustness is None else ()
        return self._skill_plan(step, ctx, names, obj, sol.candidates, target, v_des, R_d, warnings, legs, run_ups,
                                flows)

    @staticmethod
    def _settled(ctx: SkillContext, name: str, c: ReleaseCandidate) -> np.ndarray:
        """Where the parcel comes to rest after the step, for the steps that follow (an obstacle for them) and
        the report: dropped from its landing to the surface underneath (a container's floor, a table, the
        ground) and slid on with its friction, stopped by a container's walls (:mod:`toss_rest`)."""
        assert c.landing_rotation is not None
        rest = toss_rest.rest_check(ctx.task.fixtures, ctx.task.objects, ctx.world.objects, name)
        return rest.predict(c.landing.position, c.landing.velocity, c.landing_rotation).rest

    def _clearance(self, step: TossStep, ctx: SkillContext, names: tuple[str, ...], obj: ObjectState,
                   spec: Any, inertia: np.ndarray, tool_T_obj: np.ndarray) -> ReleaseClearance | TwoArmClearance:
        """The release checks of a toss in the planner's world (ctx.checker) or the task's fixtures (two arms:
        :class:`~impactctl.skills.toss_two_arm.TwoArmClearance`)."""
        from impactctl.robot.collision import fixture_geometries

        arm = ctx.cell.arms[names[0]]
        held = free = None
        if ctx.checker is not None:
            held = ctx.checker()
            free = ctx.checker()
            free.set_attached([])
            scenery = list(held.fixtures) + list(held._free)
        else:  # the same fixture boxes as the planner and the simulation (impactctl.scene)
            scenery = list(fixture_geometries(ctx.task.fixtures))
        if len(names) == 2:  # both arms, stacked (the sequencer's braking leg and run-up of the pair)
            from impactctl.planning.run_up import run_up

            lim = planning_limits(ctx, names)
            start = JointState.concat(*(JointState(ctx.world.robots[n].q, ctx.world.robots[n].qd) for n in names))

            def reached(release: JointState) -> RunUp:  # the sequencer's run-up (planning/run_up.py)
                return run_up(ctx.cell, names, obj.tool_T_object, start, release, lim, rng=ctx.rng)

            grasps = [np.asarray(obj.tool_T_object[n], float) for n in names]
            return TwoArmClearance([ctx.cell.arms[n] for n in names], names, held, free, scenery,
                                   scene.ground_height(ctx.task.fixtures), np.asarray(spec.size, float), inertia,
                                   grasps, lim.a_max, reached, grip=squeezed_grip(obj, spec, grasps[0]))
        a_brake = ctx.task.planner.acceleration_fraction * arm.limits.a_max  # the sequencer's braking leg
        return ReleaseClearance(arm, names[0], held, free, scenery, scene.ground_height(ctx.task.fixtures),
                                np.asarray(spec.size, float), inertia, tool_T_obj, a_brake,
                                float(step.target.position[2]), float(spec.mass))

    def _warnings(self, step: TossStep, arms: list, best: ReleaseCandidate, v_des: np.ndarray,
                  R_d: np.ndarray | None, throw: toss_nlp.ThrowCriterion | None) -> tuple[str, ...]:
        """What the plan does not do as asked (landing velocity, orientation, the throw's criterion)."""
        out = []
        v = best.landing.velocity
        limit = binding_limit(arms[0], JointState(best.state.q[:arms[0].nq], best.state.qd[:arms[0].nq]),
                              best.tool_twists[0])
        if step.landing_velocity is not None:
            if np.linalg.norm(v - v_des) > step.speed_tolerance * max(float(np.linalg.norm(v_des)), 1e-9):
                out.append(f"landing velocity {_fmt(v_des)} out of reach: achievable {_fmt(v)} "
                           f"(binding limit: {limit})")
        elif throw is not None and throw != DEFAULT_THROWS[0] and throw.descent_deg < DEFAULT_THROWS[0].descent_deg:
            angle = np.degrees(np.arctan2(-v[2], np.linalg.norm(v[:2])))
            out.append(f"no collision-free throw descends {DEFAULT_THROWS[0].descent_deg:g} deg at "
                       f"{DEFAULT_THROWS[0].descent_speed:g} m/s: this one lands {angle:.0f} deg below "
                       f"horizontal at {-v[2]:.2f} m/s")
        if R_d is not None and best.landing_rotation is not None:
            err = orientation_error_rad(R_d, best.landing_rotation)
            tol = float(getattr(step, "orientation_tolerance_rad", ORIENTATION_WARN_RAD))
            if err > tol:
                out.append(f"landing orientation {np.degrees(err):.0f} deg from target.rpy (> "
                           f"{np.degrees(tol):.0f} deg; binding limit: {limit})")
        return tuple(out)

    def _skill_plan(self, step: TossStep, ctx: SkillContext, names: tuple[str, ...], obj: ObjectState,
                    cands: Sequence[ReleaseCandidate], target: np.ndarray, v_des: np.ndarray, R_d: np.ndarray | None,
                    warnings: Sequence[str] = (), after_release: tuple[Trajectory | None, ...] = (),
                    run_ups: tuple[RunUp | None, ...] = (),
                    flows: tuple[Callable[[Trajectory], str | None] | None, ...] = ()) -> SkillPlan:
        best = cands[0]

        def predicted(c: ReleaseCandidate) -> dict[str, Any]:
            land = c.landing
            ts = np.linspace(0.0, land.time_s, N_ARC)
            arc, _ = ballistic_state(c.object_pose[:3, 3], c.object_twist[:3], ts)
            d = {
                "predicted_landing_position": land.position.tolist(),
                "predicted_landing_error_m": c.position_error_m,
                "predicted_landing_velocity": land.velocity.tolist(),
                "predicted_flight_time_s": land.time_s,
                "predicted_release_position": c.object_pose[:3, 3].tolist(),
                "predicted_release_velocity": c.object_twist[:3].tolist(),
                "predicted_rest_position": self._settled(ctx, step.object, c).tolist(),
                "data": {"arc_times_s": ts, "arc": arc},
            }
            if R_d is not None:
                d["predicted_landing_rpy"] = matrix_to_rpy(c.landing_rotation).tolist()
            return d

        per_candidate = tuple(predicted(c) for c in cands)
        vp = ViaPoint(robots=tuple(names), candidates=tuple(c.state for c in cands), event="release",
                      label=f"release {step.object}", tool_twists=tuple(c.tool_twists for c in cands),
                      tool_positions=tuple(c.tool_positions for c in cands), event_delay_s=step.release_delay_s,
                      candidate_predictions=per_candidate, after_event=after_release, run_ups=run_ups,
                      flow_checks=flows)
        retreat: dict[str, JointState | None] = {}
        safe = None if step.safe_q is None else np.asarray(step.safe_q, dtype=float)
        offset = 0
        for n in names:
            arm = ctx.cell.arms[n]
            if safe is None:  # one arm: the arm's next step flows on from the release (or its braking leg)
                retreat[n] = None if len(names) == 1 and ctx.used_later(n) else JointState(arm.home.copy())
            else:
                if safe.size not in (arm.nq, arm.nq * len(names)):
                    raise InfeasibleSkill(f"safe_q has {safe.size} values, expected "
                                          f"{arm.nq * len(names)} (stacked over robots)", field="safe_q")
                q_safe = safe if safe.size == arm.nq else safe[offset:offset + arm.nq]
                retreat[n] = JointState(q_safe)
            offset += arm.nq
        best_pred = {k: v for k, v in per_candidate[0].items() if k != "data"}
        prediction = {
            "target_position": target.tolist(),
            "desired_landing_velocity": None if step.landing_velocity is None else v_des.tolist(),
            **best_pred,
            "release_candidates": len(cands),
        }
        if R_d is not None and step.target.rpy is not None:  # R_d is given exactly when target.rpy is
            prediction["target_rpy"] = list(step.target.rpy)
        assert best.landing_rotation is not None  # filled in for every accepted candidate (ReleaseSolver.solve)
        after = ObjectState(obj.name, Pose(self._settled(ctx, obj.name, best), best.landing_rotation.copy()),
                            resting=False)
        data = {
            "object": obj.name,
            "landing_times_s": [c.landing.time_s for c in cands],
            "release_delay_s": step.release_delay_s,
            **per_candidate[0]["data"],
        }
        return SkillPlan(via_points=(vp,), retreat=retreat, prediction=prediction,
                         objects_after={obj.name: after}, data=data, warnings=tuple(warnings),
                         carry_targets=tuple(ObjectTarget(c.object_pose, c.object_twist) for c in cands))

    # ------------------------------------------------------------------ lifecycle (toss_outcome)
    def monitor(self, record: StepRecord, ctx: MonitorContext) -> Monitor | None:
        return toss_outcome.toss_monitor(record, ctx)

    def judge(self, step: StepModel, record: StepRecord, outcome: Outcome | None, tracking: TrackingStats) -> Verdict:
        return toss_outcome.judge_toss(step, record, outcome, tracking)

    def summarize(self, outcome: dict[str, Any], measured: bool) -> str:
        return toss_outcome.summarize_toss(outcome, measured)


def _fmt(v: np.ndarray) -> str:
    return "[" + ", ".join(f"{x:.2f}" for x in np.asarray(v, float)) + "]"
