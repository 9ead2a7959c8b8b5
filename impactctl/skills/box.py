"""The ``box`` skill (paper sec. VI): tilt a resting parcel onto its next face with one impulse.

The physics (impact point M, post-impact angular velocity ω+, the contact point's velocity v_M+, the pad's
impulse and the feasibility conditions of eqs. 14, 19-22) is :func:`impactctl.skills.boxing.boxing_impulse`.
This module turns it into a via-point: the tool point at M, the tool z-axis along the push direction (the
near face's inward normal), one candidate per IK solution, each arriving at its own v_tool = v_M+ + Λ⁻¹ J
(Λ: the arm's operational-space inertia there), so that after the plastic, sticking impact pad and face
share v_M+; the sequencer then brakes the arm to rest (the pad leaves the face within one physics step).
The pads' friction is the simulated world's (:data:`impactctl.sim.world.PAD_FRICTION` × μ): one world.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from impactctl.errors import ImpactError, InfeasibleSkill, UnreachableTarget
from impactctl.planning.braking import BRAKE_FRACTION, braking_stop
from impactctl.sim.world import PAD_FRICTION
from impactctl.skills import box_outcome
from impactctl.skills.base import ObjectState, Pose, Skill, SkillContext, SkillPlan, StepIssue, StepModel, ViaPoint
from impactctl.skills.boxing import BoxingPrediction, arm_inertia, boxing_impulse
from impactctl.skills.geometry import matrix_to_se3, rpy_to_matrix, tool_orientations, transform
from impactctl.skills.lifecycle import Monitor, MonitorContext, Outcome, TrackingStats, Verdict
from impactctl.skills.payloads import ImpactData
from impactctl.skills.steps import BoxStep
from impactctl.types import JointState

if TYPE_CHECKING:
    from impactctl.plan_types import StepRecord
    from impactctl.robot.model import Arm
    from impactctl.taskfile import ObjectSpec, TaskFile

#: Which step field a violated condition is reported on by ``check``.
_FIELD = {"tilt": "tilt", "eq. 19 (thickness)": "impact_height_ratio",
          "eq. 20": "impact_height_ratio", "eq. 19 (torque)": "impact_height_ratio",
          "tool speed": "energy_margin", "S2 roll-over": "energy_margin", "eq. 22": "object",
          "eq. 14 (unilateral)": "object", "resting": "object", "input": ""}


def pad_friction(spec: ObjectSpec) -> float:
    """μ_pad: the hand/finger pads' friction on the parcel, as the simulated world combines it (one world:
    :data:`impactctl.sim.world.PAD_FRICTION` times the parcel's friction)."""
    return PAD_FRICTION * spec.friction


def predict(step: BoxStep, spec: ObjectSpec, T_world_box: np.ndarray, base_position: ArrayLike,
            tool_speed_limit: float | None, inertia: np.ndarray | None = None) -> BoxingPrediction:
    """The boxing prediction for a step, an object spec (task file) and the parcel's current pose; with the
    arm's operational-space inertia at the impact configuration when known (eqs. 16-20, module doc)."""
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
                          tool_speed_limit=tool_speed_limit, pad_friction=pad_friction(spec), arm_inertia=inertia)


def tool_point_velocity(arm: Arm, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray | None, str]:
    """A joint velocity within the limits giving the tool the twist [v; 0] at ``q`` (the pad not turning:
    a pad turning while it approaches sweeps over the face before the impact); (None, why) if none."""
    sol = arm.joint_velocity_for_twist(q, np.concatenate([v, np.zeros(3)]))
    return (sol.qd, "") if sol.achievable else (None, sol.message)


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
        M, u = pred.impact_point, pred.push_direction
        q_now = ctx.world.robots[step.robot].q
        n_max = ctx.task.planner.ik_solutions
        sols = []
        for R in tool_orientations(u, [0.0, 0.0, -1.0], 8):
            sols += arm.ik(matrix_to_se3(transform(R, M)), ctx.rng, n_solutions=3, q_seed=q_now)
        if not sols:
            raise UnreachableTarget(f"arm {step.robot} cannot place its tool at M = {np.round(M, 3).tolist()} "
                                    f"pushing along {np.round(u, 3).tolist()}", closest=M.tolist(),
                                    hint="move the parcel into the arm's reach or change push_direction")
        a_brake = BRAKE_FRACTION * arm.limits.a_max
        cands: list[tuple[JointState, BoxingPrediction]] = []
        reasons: list[str] = []
        for q in sols:  # every candidate with its own arm inertia, tool velocity k v_M+ and separation
            p_q = predict(step, spec, T_box, arm.base.translation, arm.ee_v_max,
                          arm_inertia(arm.jacobian(q), arm.mass_matrix(q)))
            bad = p_q.violations()
            if bad:
                reasons.append(bad[0].message)
                continue
            qd, why = tool_point_velocity(arm, q, p_q.tool_velocity)
            if qd is None:
                reasons.append(why)
                continue
            state = JointState(q, qd)
            if not arm.within_limits(braking_stop(state, a_brake)):
                reasons.append("braking to rest after the impact would leave the joint limits")
                continue
            cands.append((state, p_q))
        if not cands:
            raise UnreachableTarget(f"arm {step.robot} cannot hit {step.object} at M = {np.round(M, 3).tolist()} "
                                    f"moving with it at {np.round(pred.tool_velocity, 3).tolist()} m/s "
                                    f"(|v| = {np.linalg.norm(pred.tool_velocity):.3f} m/s, the pad sticking to the "
                                    f"face): {reasons[-1]}", closest=M.tolist(),
                                    hint="move the parcel farther from the arm's base, lower energy_margin or "
                                         "change push_direction")
        cands.sort(key=lambda c: float(np.linalg.norm(c[0].q - q_now)))
        cands = cands[:n_max]
        per = tuple({"impact_velocity": p_q.tool_velocity.tolist(), "speed_factor": p_q.speed_factor,
                     "data": {"impact_velocity": p_q.tool_velocity, "tool_impulse": p_q.tool_impulse}}
                    for _, p_q in cands)
        via = ViaPoint((step.robot,), tuple(c for c, _ in cands), event="impact", label="impact",
                       tool_twists=tuple((arm.twist(c.q, c.qd),) for c, _ in cands),
                       tool_positions=tuple((M,) for _ in cands), candidate_predictions=per,
                       event_data=ImpactData(impact_point=M, tool_velocity=cands[0][1].tool_velocity))
        safe = arm.home if step.safe_q is None else arm.check_q(step.safe_q, "safe_q")
        if not arm.within_limits(safe):
            raise InfeasibleSkill(f"safe_q = {list(safe)} is outside the joint limits", condition="safe_q")
        Ta = pred.pose_after
        first = cands[0][1]
        prediction = {"desired_tilt_rad": pred.tilt, "impact_point": M.tolist(),
                      "impact_velocity": first.tool_velocity.tolist(), "speed_factor": first.speed_factor,
                      "contact_point_velocity": pred.impact_velocity.tolist(), "omega_plus": pred.omega_plus,
                      "predicted_post_impact_angular_velocity_rad_s": pred.omega_plus,
                      "energy_margin": pred.energy_margin, "psi_rad": pred.psi, "predicted_pose_after": Ta.tolist()}
        data = {"object": step.object, "impact_point": M, "push_direction": u, "pivot": pred.pivot, "axis": pred.axis,
                "omega_plus": pred.omega_plus, "impact_velocity": first.tool_velocity,
                "tool_impulse": first.tool_impulse, "conditions": {c.name: c.ok for c in pred.conditions},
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
