"""The ``move`` skill: reach a joint target ``q`` (stacked over the step's arms) or a tool ``pose``,
optionally arriving with a joint velocity ``qd``. No event; no retreat (the arms stay at the target).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from impactctl.errors import ImpactError, InfeasibleSkill, UnreachableTarget
from impactctl.skills.base import Skill, SkillContext, SkillPlan, StepIssue, StepModel, ViaPoint
from impactctl.skills.cooperative import ObjectTarget
from impactctl.skills.geometry import matrix_to_se3, rpy_to_matrix, transform
from impactctl.skills.lifecycle import Outcome, OutcomeFields, TrackingStats, Verdict, via_point_problems
from impactctl.skills.steps import MoveStep
from impactctl.types import JointState

if TYPE_CHECKING:
    from impactctl.plan_types import StepRecord
    from impactctl.taskfile import TaskFile


def _arm_facts(task: TaskFile, arm: str) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:
    """(joint names, q_min, q_max, v_max) of an arm from the light description (no Pinocchio)."""
    from impactctl.robot.description import erd_robots_dir, urdf_joints

    desc = task.cell_description().arms[arm]
    joints = [j for j in urdf_joints(str(erd_robots_dir() / desc.urdf)) if j[0] not in desc.locked_joints]
    n = len(desc.home)
    lo = np.array([j[2] for j in joints[:n]])
    hi = np.array([j[3] for j in joints[:n]])
    return n, lo, hi, np.asarray(desc.limits.velocity, float)


class MoveSkill(Skill[MoveStep]):
    name = "move"
    summary = "reach a joint target or a tool pose, optionally with a joint velocity"
    Step = MoveStep
    outcome_fields = OutcomeFields()

    def check(self, step: MoveStep, task: TaskFile) -> list[StepIssue]:
        try:
            facts = [_arm_facts(task, a) for a in step.robots_used()]
        except (ImpactError, KeyError, AttributeError, IndexError):
            return []  # unknown arms are reported by the task-file cross-checks
        n = sum(f[0] for f in facts)
        lo = np.concatenate([f[1] for f in facts])
        hi = np.concatenate([f[2] for f in facts])
        vmax = np.concatenate([f[3] for f in facts])
        issues = []
        if step.q is not None:
            q = np.asarray(step.q, float)
            if q.size != n:
                issues.append(StepIssue("q", f"q has {q.size} values, the arms {list(step.robots_used())} "
                                             f"have {n} joints"))
            elif np.any(q < lo) or np.any(q > hi):
                j = int(np.argmax(np.maximum(lo - q, q - hi)))
                issues.append(StepIssue(f"q[{j}]", f"q[{j}] = {q[j]} is outside the joint limits "
                                                   f"[{lo[j]:.4f}, {hi[j]:.4f}] rad"))
        if step.qd is not None:
            qd = np.asarray(step.qd, float)
            if qd.size != n:
                issues.append(StepIssue("qd", f"qd has {qd.size} values, expected {n}"))
            elif np.any(np.abs(qd) > vmax):
                j = int(np.argmax(np.abs(qd) / vmax))
                issues.append(StepIssue(f"qd[{j}]", f"|qd[{j}]| = {abs(qd[j])} exceeds the velocity limit "
                                                    f"{vmax[j]} rad/s"))
        return issues

    def first_goals(self, step: MoveStep, ctx: SkillContext) -> tuple[np.ndarray, ...]:
        """The joint-space target ``q`` (none for a ``pose`` target: its IK branch is the plan's choice)."""
        return () if step.q is None else (np.asarray(step.q, float),)

    def plan(self, step: MoveStep, ctx: SkillContext) -> SkillPlan:
        arms = step.robots_used()
        lim = ctx.cell.limits(list(arms))
        n = lim.dof
        qd = np.zeros(n) if step.qd is None else np.asarray(step.qd, float)
        if qd.shape != (n,) or not np.all(np.isfinite(qd)):
            raise InfeasibleSkill(f"qd must have {n} finite values (arms {list(arms)})", condition="qd")
        if np.any(np.abs(qd) > lim.v_max):
            j = int(np.argmax(np.abs(qd) / lim.v_max))
            raise InfeasibleSkill(f"|qd[{j}]| = {abs(qd[j]):.3f} rad/s exceeds the velocity limit "
                                  f"{lim.v_max[j]} rad/s of {lim.names[j]}", condition="velocity limit")
        if step.q is not None:
            q = np.asarray(step.q, float)
            if q.shape != (n,) or not np.all(np.isfinite(q)):
                raise InfeasibleSkill(f"q must have {n} finite values (arms {list(arms)})", condition="q")
            if np.any(q < lim.q_min) or np.any(q > lim.q_max):
                j = int(np.argmax(np.maximum(lim.q_min - q, q - lim.q_max)))
                raise InfeasibleSkill(f"q[{j}] = {q[j]:.4f} rad is outside the limits [{lim.q_min[j]:.4f}, "
                                      f"{lim.q_max[j]:.4f}] of {lim.names[j]}", condition="position limit")
            qs = [q]
            prediction = {"target_q": q.tolist()}
        else:
            pose = step.pose
            assert pose is not None  # MoveStep's validator requires exactly one of q and pose
            arm = ctx.cell.arms[arms[0]]
            T = transform(rpy_to_matrix(pose.rpy), pose.position)
            qs = arm.ik(matrix_to_se3(T), ctx.rng, n_solutions=ctx.task.planner.ik_solutions,
                        q_seed=ctx.world.robots[arms[0]].q)
            if not qs:
                raise UnreachableTarget(f"arm {arms[0]} has no IK solution for the pose at "
                                        f"{list(pose.position)} rpy {list(pose.rpy)}",
                                        closest=pose.position, hint="move the target into the arm's reach")
            prediction = {"target_pose": T.tolist()}
        cands = tuple(JointState(q, qd) for q in qs)
        twists, points = [], []
        for c in cands:
            tw, pts = [], []
            for a, qa, qda in zip(arms, ctx.cell.split(c.q, list(arms)), ctx.cell.split(c.qd, list(arms)),
                                  strict=True):
                A = ctx.cell.arms[a]
                tw.append(A.twist(qa, qda))
                pts.append(A.fk(qa).translation.copy())
            twists.append(tuple(tw))
            points.append(tuple(pts))
        prediction["target_qd"] = qd.tolist()
        via = ViaPoint(tuple(arms), cands, None, "move", tuple(twists), tuple(points))
        return SkillPlan((via,), {a: None for a in arms}, prediction, {},
                         carry_targets=tuple(carried_object_targets(ctx, arms, cands)))

    # ------------------------------------------------------------------ lifecycle
    def judge(self, step: StepModel, record: StepRecord, outcome: Outcome | None, tracking: TrackingStats) -> Verdict:
        """The tool passed the target within ``VIA_POINT_TOLERANCE_M``."""
        return Verdict.of(via_point_problems(tracking))

    def summarize(self, outcome: dict[str, Any], measured: bool) -> str:
        """A plain reach: its target is in the task file, its error in the tracking columns."""
        return "—"


def carried_object_targets(ctx: SkillContext, arms: tuple[str, ...], cands: tuple[JointState, ...],
                           tol: float = 1e-3) -> list[ObjectTarget]:
    """Object goal states implied by joint targets while the arms hold one object together.

    The sequencer moves such arms by a carry in the object's task space; the goal is the object pose
    FK(q_arm) · tool_T_object (and the twist the target velocity gives it). Every holding arm must agree
    within ``tol`` [m], otherwise the joint target would break the grasp.
    """
    from impactctl.skills.geometry import se3_to_matrix

    held = [o for o in ctx.world.objects.values() if len(o.held_by) > 1 and set(o.held_by) <= set(arms)]
    if not held:
        return []
    obj = held[0]
    out = []
    for c in cands:
        qs = dict(zip(arms, ctx.cell.split(c.q, list(arms)), strict=True))
        qds = dict(zip(arms, ctx.cell.split(c.qd, list(arms)), strict=True))
        poses, twists = [], []
        for a in obj.held_by:
            A = ctx.cell.arms[a]
            T = se3_to_matrix(A.fk(qs[a])) @ np.asarray(obj.tool_T_object[a], float)
            tw = A.twist(qs[a], qds[a])
            poses.append(T)
            twists.append(np.concatenate([tw[:3] + np.cross(tw[3:], T[:3, 3] - A.fk(qs[a]).translation), tw[3:]]))
        gap = max(float(np.abs(P - poses[0]).max()) for P in poses)
        if gap > tol:
            raise InfeasibleSkill(f"the joint target moves the arms holding {obj.name} apart (by {gap:.3g} m): "
                                  "it would break the grasp", condition="grasp",
                                  hint="give a target that keeps the tools' relative pose, e.g. from a carry")
        out.append(ObjectTarget(poses[0], twists[0]))
    return out
