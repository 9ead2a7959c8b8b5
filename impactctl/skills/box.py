"""The ``box`` skill (paper sec. VI): tilt a resting parcel onto its next face with one impulse.

The physics (impact point M, post-impact angular velocity ω+, impact velocity v_M+ and the feasibility
conditions of eqs. 14, 19-22) is :func:`impactctl.skills.boxing.boxing_impulse`. This module turns it into
a via-point: the tool point at M, the tool z-axis along the push direction (the near face's inward
normal), the tool twist [v_M+; 0], one candidate per IK solution whose joint velocity realises the twist.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from impactctl.errors import ImpactError, InfeasibleSkill, UnreachableTarget
from impactctl.skills import box_outcome
from impactctl.skills.base import ObjectState, Pose, Skill, SkillContext, SkillPlan, StepIssue, StepModel, ViaPoint
from impactctl.skills.boxing import BoxingPrediction, boxing_impulse
from impactctl.skills.geometry import matrix_to_se3, rpy_to_matrix, tool_orientations, transform
from impactctl.skills.lifecycle import Monitor, MonitorContext, Outcome, TrackingStats, Verdict
from impactctl.skills.payloads import ImpactData
from impactctl.skills.steps import BoxStep
from impactctl.types import JointState

if TYPE_CHECKING:
    from impactctl.plan_types import StepRecord
    from impactctl.taskfile import ObjectSpec, TaskFile

#: Which step field a violated condition is reported on by ``check``.
_FIELD = {"tilt": "tilt", "eq. 20": "impact_height_ratio", "eq. 19 (thickness)": "impact_height_ratio",
          "eq. 14 (no sliding)": "impact_height_ratio", "eq. 19 (torque)": "impact_height_ratio",
          "tool speed": "energy_margin", "S2 roll-over": "energy_margin", "eq. 22": "object",
          "eq. 14 (unilateral)": "object", "resting": "object", "input": ""}


def predict(step: BoxStep, spec: ObjectSpec, T_world_box: np.ndarray, base_position: ArrayLike,
            tool_speed_limit: float | None
            ) -> BoxingPrediction:
    """The boxing prediction for a step, an object spec (task file) and the parcel's current pose."""
    if step.push_direction is not None:
        push = np.array([*step.push_direction, 0.0])
    else:
        push = T_world_box[:3, 3] - np.asarray(base_position, float)
        push[2] = 0.0
        if np.linalg.norm(push) < 1e-6:
            raise InfeasibleSkill("the parcel is right above the arm's base: give push_direction",
                                  condition="input")
    return boxing_impulse(np.asarray(spec.size, float), T_world_box, spec.mass,
                          np.asarray(spec.principal_inertia(), float), spec.friction, spec.restitution, push,
                          step.impact_height_ratio, step.energy_margin, step.tilt,
                          tool_speed_limit=tool_speed_limit)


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
        try:
            pred = predict(step, spec, T, base, vmax)
        except InfeasibleSkill as err:
            return issues + [StepIssue(_FIELD.get(err.condition or "", ""), str(err))]
        for c in pred.violations():
            issues.append(StepIssue(_FIELD.get(c.name, ""), f"{c.name}: {c.message}"))
        return issues

    def plan(self, step: BoxStep, ctx: SkillContext) -> SkillPlan:
        arm = ctx.cell.arms[step.robot]
        obj = ctx.world.objects[step.object]
        if obj.held_by or not obj.resting:
            raise InfeasibleSkill(f"{step.object} is not resting on the table (held by {list(obj.held_by)})",
                                  condition="resting", hint="box a parcel lying on the table")
        spec = ctx.task.objects[step.object]
        T_box = obj.pose.as_matrix()
        pred = predict(step, spec, T_box, arm.base.translation, arm.ee_v_max)
        pred.raise_if_infeasible()
        M, u, v_M = pred.impact_point, pred.push_direction, pred.impact_velocity
        q_now = ctx.world.robots[step.robot].q
        n_max = ctx.task.planner.ik_solutions
        sols = []
        for R in tool_orientations(u, [0.0, 0.0, -1.0], 8):
            sols += arm.ik(matrix_to_se3(transform(R, M)), ctx.rng, n_solutions=3, q_seed=q_now)
        if not sols:
            raise UnreachableTarget(f"arm {step.robot} cannot place its tool at M = {np.round(M, 3).tolist()} "
                                    f"pushing along {np.round(u, 3).tolist()}", closest=M.tolist(),
                                    hint="move the parcel into the arm's reach or change push_direction")
        # Tool velocity: the contact point's full post-impact velocity v_M+ (sticking pad) if the arm can
        # produce it; otherwise only its normal component (l w+ along u): with a frictionless pad the
        # impulse is along u (the model's J_t = 0) and the normal velocity alone sets w+ = v_n / l.
        reasons = []
        for model, v_tool in (("sticking", v_M), ("normal", (v_M @ u) * u)):  # noqa: B007 - reported below
            twist = np.concatenate([v_tool, np.zeros(3)])
            cands = []
            for q in sols:
                sol = arm.joint_velocity_for_twist(q, twist)
                if sol.achievable:
                    cands.append(JointState(q, sol.qd))
                else:
                    reasons.append(sol.message)
            if cands:
                break
        else:
            raise UnreachableTarget(f"arm {step.robot} cannot hit {step.object} at M = {np.round(M, 3).tolist()} "
                                    f"with v = {np.round(v_M, 3).tolist()} m/s (nor with its normal component "
                                    f"{v_M @ u:.3f} m/s): {reasons[-1]}", closest=M.tolist(),
                                    hint="move the parcel farther from the arm's base or change push_direction")
        cands.sort(key=lambda c: float(np.linalg.norm(c.q - q_now)))
        cands = cands[:n_max]
        via = ViaPoint((step.robot,), tuple(cands), event="impact", label="impact",
                       tool_twists=tuple((twist,) for _ in cands), tool_positions=tuple((M,) for _ in cands),
                       event_data=ImpactData(impact_point=M, tool_velocity=v_tool))
        safe = arm.home if step.safe_q is None else arm.check_q(step.safe_q, "safe_q")
        if not arm.within_limits(safe):
            raise InfeasibleSkill(f"safe_q = {list(safe)} is outside the joint limits", condition="safe_q")
        Ta = pred.pose_after
        prediction = {"desired_tilt_rad": pred.tilt, "impact_point": M.tolist(), "impact_velocity": v_tool.tolist(),
                      "contact_point_velocity": v_M.tolist(), "tool_velocity_model": model,
                      "omega_plus": pred.omega_plus, "energy_margin": pred.energy_margin, "psi_rad": pred.psi,
                      "predicted_pose_after": Ta.tolist()}
        data = {"object": step.object, "impact_point": M, "push_direction": u, "pivot": pred.pivot, "axis": pred.axis,
                "omega_plus": pred.omega_plus, "impact_velocity": v_tool, "tool_impulse": pred.tool_impulse,
                "conditions": {c.name: c.ok for c in pred.conditions}}
        after = ObjectState(step.object, Pose(Ta[:3, 3], Ta[:3, :3]), resting=True)
        return SkillPlan((via,), {step.robot: JointState(safe)}, prediction, {step.object: after}, data)

    # ------------------------------------------------------------------ lifecycle (box_outcome)
    def monitor(self, record: StepRecord, ctx: MonitorContext) -> Monitor | None:
        return box_outcome.box_monitor(record, ctx)

    def judge(self, step: StepModel, record: StepRecord, outcome: Outcome | None, tracking: TrackingStats) -> Verdict:
        return box_outcome.judge_box(step, record, outcome, tracking)

    def summarize(self, outcome: dict[str, Any], measured: bool) -> str:
        return box_outcome.summarize_box(outcome, measured)
