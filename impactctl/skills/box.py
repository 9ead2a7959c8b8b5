"""The ``box`` skill (paper sec. VI): tilt a resting parcel onto its next face with one impulse.

The physics (impact point M, post-impact angular velocity ω+, the contact point's velocity v_M+ and the
feasibility conditions of eqs. 14, 19-22) is :func:`impactctl.skills.boxing.boxing_impulse`; the impact
with the real pad and arm is :mod:`impactctl.skills.box_impact`; the impact states (pad orientation, IK
solution, the approach into it, its post-impact leg) are :mod:`impactctl.skills.box_candidates`. This
module chooses push direction and impact height (when the step leaves them out: ``push_choices``,
``HEIGHT_RATIOS`` in turn; the first with a candidate that has a clear run-up and holds the pivot wins) and
turns the candidates into a via-point. The sequencer then runs the candidate's post-impact leg (the pad
leaves the face within one or two physics steps). The pads' friction is the simulated world's
(:data:`impactctl.sim.world.PAD_FRICTION` × μ): one world. A refusal names the stated field that makes the
step infeasible when leaving it out makes it feasible (:func:`_refusal`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from impactctl.errors import ImpactError, InfeasibleSkill, UnreachableTarget
from impactctl.robot.collision import BoxGeometry
from impactctl.skills import box_outcome
from impactctl.skills.base import ObjectState, Pose, Skill, SkillContext, SkillPlan, StepIssue, StepModel, ViaPoint
from impactctl.skills.box_candidates import (
    FALLBACK_GOALS,
    IK_PER_ORIENTATION,
    IK_RETRY_PER_ORIENTATION,
    LATE_SEPARATION_TOL_M,
    SEPARATION_TOL_M,
    Candidate,
    approach_obstacle,
    box_candidates,
    pad_friction,
    pivot_slides,
    rank,
)
from impactctl.skills.boxing import BoxingPrediction, boxing_impulse
from impactctl.skills.geometry import rpy_to_matrix, transform
from impactctl.skills.lifecycle import Monitor, MonitorContext, Outcome, TrackingStats, Verdict
from impactctl.skills.payloads import ImpactData
from impactctl.skills.steps import BoxStep
from impactctl.types import JointState

if TYPE_CHECKING:
    from impactctl.plan_types import StepRecord
    from impactctl.taskfile import ObjectSpec, TaskFile

#: Which step field a violated condition is reported on by ``check``.
_FIELD = {"tilt": "tilt", "eq. 19 (thickness)": "impact_height_ratio",
          "eq. 20": "impact_height_ratio", "eq. 19 (torque)": "impact_height_ratio",
          "tool speed": "energy_margin", "S2 roll-over": "energy_margin", "eq. 22": "object",
          "eq. 14 (unilateral)": "object", "resting": "object", "input": ""}


def push_choices(step: BoxStep, T_world_box: np.ndarray, base_position: ArrayLike) -> list[np.ndarray]:
    """The push directions to try (world, horizontal): the step's, or — left out — the parcel's horizontal
    face normals within ``PUSH_MAX_ANGLE_RAD`` of the direction from the arm's base to the parcel, the most
    aligned first (a push along the parcel's thinner side needs far less speed: eq. 18)."""
    if step.push_direction is not None:
        return [np.array([*step.push_direction, 0.0])]
    radial = np.asarray(T_world_box[:3, 3], float) - np.asarray(base_position, float)
    radial[2] = 0.0
    if np.linalg.norm(radial) < 1e-6:
        raise InfeasibleSkill("the parcel is right above the arm's base: give push_direction", condition="input")
    radial /= np.linalg.norm(radial)
    R = np.asarray(T_world_box[:3, :3], float)
    normals = [sgn * R[:, k] for k in range(3) for sgn in (1.0, -1.0) if abs(R[2, k]) < 0.5]
    ok = [n for n in normals if float(n @ radial) >= np.cos(PUSH_MAX_ANGLE_RAD)]
    ok.sort(key=lambda n: -float(n @ radial))
    return ok or [radial]


def predict(step: BoxStep, spec: ObjectSpec, T_world_box: np.ndarray, base_position: ArrayLike,
            tool_speed_limit: float | None, inertia: np.ndarray | None = None,
            ratio: float | None = None, push: np.ndarray | None = None) -> BoxingPrediction:
    """The boxing prediction for a step, an object spec (task file) and the parcel's current pose; with the
    arm's operational-space inertia at the impact configuration when known (eqs. 16-20, module doc); the
    impact height ratio ``ratio`` (default: the step's, else the first of ``HEIGHT_RATIOS``) and the push
    direction ``push`` (default: the first of :func:`push_choices`)."""
    if ratio is None:
        ratio = HEIGHT_RATIOS[0] if step.impact_height_ratio is None else step.impact_height_ratio
    if push is None:
        push = push_choices(step, T_world_box, base_position)[0]
    return boxing_impulse(np.asarray(spec.size, float), T_world_box, spec.mass,
                          np.asarray(spec.principal_inertia(), float), spec.friction, spec.restitution, push,
                          ratio, step.energy_margin, step.tilt,
                          tool_speed_limit=tool_speed_limit, pad_friction=pad_friction(spec), arm_inertia=inertia)


#: Left out, the push direction is one of the parcel's horizontal face normals at most this far from the
#: direction from the arm's base to the parcel [rad] (the pad then hits a face the arm can see).
PUSH_MAX_ANGLE_RAD = 1.9
#: Impact heights tried, as fractions of the parcel's height, when the step leaves impact_height_ratio out.
HEIGHT_RATIOS = (0.75, 0.85, 0.65, 0.9, 0.55)

@dataclass(frozen=True)
class ImpactSearch:
    """What :func:`search_impacts` found: the prediction and impact height ratio of the (push direction,
    height) chosen, its candidates (empty: none at any), the parcel as the approach's obstacle, every
    rejection's reason, and whether any (push, height) met the conditions of eqs. 14, 19-22 at all."""

    pred: BoxingPrediction
    ratio: float
    candidates: tuple[Candidate, ...]
    obstacle: BoxGeometry | None
    reasons: tuple[str, ...]
    any_feasible: bool


def search_impacts(step: BoxStep, ctx: SkillContext, ik_per_orientation: int = IK_PER_ORIENTATION,
                   full_turn: bool = False, separation_tol: float = SEPARATION_TOL_M) -> ImpactSearch:
    """Push direction and impact height in turn (``push_choices`` × ``HEIGHT_RATIOS``, or the step's): the
    first with a candidate that has a clear straight run-up and holds the pivot; else the first with a clear
    run-up (the pivot may slide); else the first with any candidate (the planner may find a curved run-up).
    ``ik_per_orientation`` IK solutions per pad orientation; ``full_turn``: the sticking approaches' tool turn
    bounded in norm (:func:`impactctl.skills.box_approach.sticking_approach`); ``separation_tol``: how close
    the pad may come to the turning face after the impact [m]."""
    arm = ctx.cell.arms[step.robot]
    spec = ctx.task.objects[step.object]
    T_box = ctx.world.objects[step.object].pose.as_matrix()
    ratios = HEIGHT_RATIOS if step.impact_height_ratio is None else (step.impact_height_ratio,)
    reasons: list[str] = []
    first: ImpactSearch | None = None
    sliding: ImpactSearch | None = None
    fallback: ImpactSearch | None = None
    any_feasible = False
    for push, ratio in ((d, r) for d in push_choices(step, T_box, arm.base.translation) for r in ratios):
        pred = predict(step, spec, T_box, arm.base.translation, arm.ee_v_max, ratio=ratio, push=push)
        if first is None:
            first = ImpactSearch(pred, ratio, (), None, (), False)
        if pred.violations():
            reasons.append(pred.violations()[0].message)
            continue
        any_feasible = True
        obstacle = approach_obstacle(step.object, spec.size, T_box, pred.push_direction)
        found = box_candidates(arm, pred, spec, ctx, reasons, (step.object, obstacle), ik_per_orientation,
                               full_turn, separation_tol)
        clear = tuple(c for c in found if c.clear_run_up)
        if clear and not all(pivot_slides(pred, spec, c.impulse) for c in clear):
            return ImpactSearch(pred, ratio, clear, obstacle, tuple(reasons), True)
        if clear and sliding is None:  # the pivot would slide: a later height or direction may hold it
            sliding = ImpactSearch(pred, ratio, clear, obstacle, (), True)
        if found and fallback is None:  # no straight run-up clear: the planner may still find a curved one
            fallback = ImpactSearch(pred, ratio, tuple(found), obstacle, (), True)
    best = sliding or fallback
    if best is not None:
        return replace(best, reasons=tuple(reasons))
    assert first is not None  # push_choices is never empty
    return replace(first, reasons=tuple(reasons), any_feasible=any_feasible)


def _holds(found: ImpactSearch, spec: ObjectSpec) -> bool:
    """Whether the search found a candidate with a clear straight run-up whose impulse holds the pivot
    (:func:`impactctl.skills.box_candidates.pivot_slides`)."""
    return any(c.clear_run_up and not pivot_slides(found.pred, spec, c.impulse) for c in found.candidates)


#: The step fields a user may state that the skill would otherwise choose, in the order they are relaxed.
CHOSEN_FIELDS = ("push_direction", "impact_height_ratio", "energy_margin")


_LEAST_SPEED = "the least joint speed of a sticking approach is "


def _speed_use(reason: str) -> float:
    """The fraction of the joint velocity limits a ``_LEAST_SPEED`` reason states (the refusal names the
    least of every candidate's, not the last one tried)."""
    return float(reason[len(_LEAST_SPEED):].split()[0])


def _refusal(step: BoxStep, ctx: SkillContext, found: ImpactSearch) -> ImpactError:
    """The refusal of a step without a candidate. When the conditions fail everywhere, the first violated
    one (:meth:`BoxingPrediction.raise_if_infeasible`). Otherwise, when the step states fields the skill
    would choose, each is left out in turn (then all): the error names the first whose default makes the
    step feasible, and what the skill would then do; else it names the object."""
    if not found.any_feasible:
        found.pred.raise_if_infeasible()
    arm = ctx.cell.arms[step.robot]
    T_box = ctx.world.objects[step.object].pose.as_matrix()
    stated = [f for f in CHOSEN_FIELDS if f in step.model_fields_set]
    trials = [[f] for f in stated] + ([stated] if len(stated) > 1 else [])
    culprit, relief = "", ""
    for fields in trials:
        relaxed = step.model_copy(update={f: BoxStep.model_fields[f].default for f in fields})
        alt = search_impacts(relaxed, ctx)
        if alt.candidates:
            culprit = " and ".join(fields)
            relief = (f"leave {culprit} out: the skill then boxes it with one impulse (push "
                      f"{np.round(alt.pred.push_direction[:2], 3).tolist()}, impact height {alt.ratio:g} of "
                      f"its height, ω+ {alt.pred.omega_plus:.2f} rad/s)")
            break
    ratios = HEIGHT_RATIOS if step.impact_height_ratio is None else (step.impact_height_ratio,)
    pushes = "; ".join(str(np.round(d[:2], 3).tolist()) for d in push_choices(step, T_box, arm.base.translation))
    speed = sorted((r for r in found.reasons if r.startswith(_LEAST_SPEED)), key=_speed_use)
    why = speed[0] if speed else (list(found.reasons) or ["no IK solution"])[-1]
    reach = float(np.linalg.norm((T_box[:3, 3] - arm.base.translation)[:2]))
    hint = relief or (f"box a lighter or smaller parcel, or stand it where the arm moves the pad faster along the "
                      f"push (it stands {reach:.2f} m from the arm's base; a quarter turn needs ω+ "
                      f"{found.pred.omega_plus:.2f} rad/s, eq. 17)"
                      + (f"; leaving {' and '.join(stated)} out does not help" if stated else ""))
    return UnreachableTarget(f"arm {step.robot} cannot tilt {step.object} with one impulse at any impact height "
                             f"({', '.join(f'{r:g}' for r in ratios)} of its height), push direction ({pushes}), "
                             f"pad orientation and IK solution: {why}", closest=found.pred.impact_point.tolist(),
                             field=culprit.split(" and ")[0] if culprit else "object", hint=hint)


class BoxSkill(Skill[BoxStep]):
    name = "box"
    summary = "tilt a resting parcel about its far bottom edge with one impulse (paper sec. VI)"
    Step = BoxStep
    outcome_fields = box_outcome.FIELDS

    def check(self, step: BoxStep, task: TaskFile) -> list[StepIssue]:
        """Eqs. 14, 19-22 at the object's task-file pose (skipped when an earlier step moves it)."""
        spec = task.objects.get(step.object)
        if spec is None or spec.pose is None:
            return [] if spec is None else [StepIssue("object", f"{step.object} is held by {spec.held_by} at "
                                                                 "the start; box needs it resting on the table")]
        me = next((i for i, s in enumerate(task.steps) if s is step), None)
        earlier = task.steps[:me] if me is not None else []
        if any(step.object in s.objects_used() for s in earlier):
            return []  # its pose at this step is only known when planning
        try:
            desc = task.cell_description().arms[step.robot]
            base, vmax = desc.base.position, desc.limits.ee_linear_velocity
        except (ImpactError, KeyError, AttributeError):
            base, vmax = (0.0, 0.0, 0.0), None
        issues = []
        if step.safe_q is not None and len(step.safe_q) != 7:
            issues.append(StepIssue("safe_q", f"safe_q has {len(step.safe_q)} values, the arm has 7 joints"))
        T = transform(rpy_to_matrix(spec.pose.rpy), spec.pose.position)
        ratios = HEIGHT_RATIOS if step.impact_height_ratio is None else (step.impact_height_ratio,)
        try:
            preds = [predict(step, spec, T, base, vmax, ratio=r, push=d) for d in push_choices(step, T, base)
                     for r in ratios]
        except InfeasibleSkill as err:
            return issues + [StepIssue(_FIELD.get(err.condition or "", ""), str(err))]
        pred = next((p for p in preds if p.feasible), preds[0])
        for c in pred.violations():
            issues.append(StepIssue(_FIELD.get(c.name, ""), f"{c.name}: {c.message}"))
        return issues

    def plan(self, step: BoxStep, ctx: SkillContext) -> SkillPlan:
        """Push direction and impact height (when not given), pad orientation, IK solution and approach
        chosen so that the arm gives the pad the velocity the sticking impulse needs (:func:`search_impacts`);
        no candidate: the refusal names what to change (:func:`_refusal`)."""
        arm = ctx.cell.arms[step.robot]
        obj = ctx.world.objects[step.object]
        if obj.held_by or not obj.resting:
            raise InfeasibleSkill(f"{step.object} is not resting on the table (held by {list(obj.held_by)})",
                                  condition="resting", hint="box a parcel lying on the table")
        spec = ctx.task.objects[step.object]
        found = search_impacts(step, ctx)
        for tol in (SEPARATION_TOL_M, LATE_SEPARATION_TOL_M):
            if not found.any_feasible or _holds(found, spec):
                break
            # more IK solutions, the tool's turn bounded in norm (other joint speeds), then the pad allowed
            # closer to the face at the end of the impulse's drop; taken only with a clear straight run-up,
            # and where the search had one, only when it also holds the pivot (the pivot slid before)
            retry = search_impacts(step, ctx, IK_RETRY_PER_ORIENTATION, full_turn=True, separation_tol=tol)
            clear = any(c.clear_run_up for c in found.candidates)
            if _holds(retry, spec) or (not clear and any(c.clear_run_up for c in retry.candidates)):
                found = retry
        if not found.candidates:
            raise _refusal(step, ctx, found)
        pred, ratio, cands, chosen = found.pred, found.ratio, list(found.candidates), found.obstacle
        assert chosen is not None  # set with the candidates
        M, u = pred.impact_point, pred.push_direction
        q_now = ctx.world.robots[step.robot].q
        # box_candidates.rank (the search judged candidates in that order, as far as this needs); without a
        # clear straight run-up, the nearest first: the planner's best chance of a curved one
        if all(c.clear_run_up for c in cands):
            cands.sort(key=lambda c: rank(c, q_now))
        else:
            cands.sort(key=lambda c: float(np.linalg.norm(c.state.q - q_now)))
        cands = cands[:ctx.task.planner.ik_solutions * (1 if all(c.clear_run_up for c in cands) else FALLBACK_GOALS)]
        per = tuple({"impact_velocity": c.tool_velocity.tolist(), "speed_factor": c.speed_factor,
                     "impact_pad_point": c.contact.tolist(),
                     "data": {"impact_velocity": c.tool_velocity, "tool_impulse": c.impulse}} for c in cands)
        first = cands[0]
        via = ViaPoint((step.robot,), tuple(c.state for c in cands), event="impact", label="impact",
                       tool_twists=tuple((arm.twist(c.state.q, c.state.qd),) for c in cands),
                       tool_positions=tuple((c.tool_point,) for c in cands), candidate_predictions=per,
                       after_event=tuple(c.leg for c in cands),
                       event_data=ImpactData(impact_point=M, tool_velocity=first.tool_velocity),
                       approach_obstacles=(chosen,))
        safe = arm.home if step.safe_q is None else arm.check_q(step.safe_q, "safe_q")
        if not arm.within_limits(safe):
            raise InfeasibleSkill(f"safe_q = {list(safe)} is outside the joint limits", condition="safe_q")
        Ta = pred.pose_after
        prediction = {"desired_tilt_rad": pred.tilt, "impact_point": M.tolist(),
                      "impact_height_ratio": ratio,
                      "impact_velocity": first.tool_velocity.tolist(), "speed_factor": first.speed_factor,
                      "contact_point_velocity": pred.impact_velocity.tolist(), "omega_plus": pred.omega_plus,
                      "predicted_post_impact_angular_velocity_rad_s": pred.omega_plus,
                      "energy_margin": pred.energy_margin, "psi_rad": pred.psi, "predicted_pose_after": Ta.tolist()}
        data = {"object": step.object, "impact_point": M, "push_direction": u, "pivot": pred.pivot, "axis": pred.axis,
                "omega_plus": pred.omega_plus, "impact_velocity": first.tool_velocity,
                "tool_impulse": first.impulse, "conditions": {c.name: c.ok for c in pred.conditions},
                "rotation": box_outcome.FreeRotation.of(pred, spec.mass)}
        after = ObjectState(step.object, Pose(Ta[:3, 3], Ta[:3, :3]), resting=True)
        return SkillPlan((via,), {step.robot: JointState(safe)}, prediction, {step.object: after}, data)

    # ------------------------------------------------------------------ lifecycle (box_outcome)
    def monitor(self, record: StepRecord, ctx: MonitorContext) -> Monitor | None:
        return box_outcome.box_monitor(record, ctx)

    def judge(self, step: StepModel, record: StepRecord, outcome: Outcome | None, tracking: TrackingStats) -> Verdict:
        return box_outcome.judge_box(step, record, outcome, tracking)

    def summarize(self, outcome: dict[str, Any], measured: bool) -> str:
        return box_outcome.summarize_box(outcome, measured)
