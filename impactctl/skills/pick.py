"""The ``pick`` skill: suction-attach a resting object by its top face, so one arm can toss several parcels.

Via-points: pre-grasp (tool ``approach_height`` above the top face centre, tool z-axis pointing down onto
the face), contact (tool point at the face centre, at rest; event ``attach``) and lift (back to the
pre-grasp pose, object attached, so the arm clears the table before the next step). The pre-grasp is passed
moving down towards the contact and the lift moving up, away from it (:mod:`impactctl.skills.approach`: the
contact is the only stop); the lift is at rest when the next step does not move this arm alone. The retreat
is None: the next step (typically ``toss``) continues from the lift state, non-stop. The IK branches of the
pre-grasp go to the planner ranked by the way through the pick on to the next step's first states
(:mod:`impactctl.skills.lookahead`: a place's pre-place; a toss with ``objective: cycle`` is planned from each
branch's lift, :mod:`impactctl.skills.toss_ahead`, and the branches ranked by the way through it).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from impactctl.errors import InfeasibleSkill, UnreachableTarget
from impactctl.skills.approach import (
    contact_pairs,
    descending_states,
    straight_pairs,
    straight_via_points,
    valid_states,
)
from impactctl.skills.base import ObjectState, Pose, Skill, SkillContext, SkillPlan, StepIssue, StepModel, WorldState
from impactctl.skills.geometry import face_along, frame_from_z, inverse, matrix_to_se3, rot_z, transform
from impactctl.skills.lifecycle import Outcome, OutcomeFields, TrackingStats, Verdict, fmt, via_point_problems
from impactctl.skills.lookahead import (
    NextStep,
    WayOn,
    WaysOn,
    next_states,
    next_step,
    rank_branches,
    rank_pairs,
    with_nearest,
)
from impactctl.skills.payloads import AttachData
from impactctl.skills.steps import PickStep
from impactctl.spatial import se3_to_matrix
from impactctl.types import JointState

if TYPE_CHECKING:
    from impactctl.plan_types import StepRecord
    from impactctl.taskfile import TaskFile


def suction_grasp(size: ArrayLike) -> np.ndarray:
    """``tool_T_object`` of a suction grasp at the centre of the object's +z face (4x4).

    The tool z-axis points into the object along its -z axis, the tool x-axis is the object's x-axis;
    the object's centre lies ``size[2] / 2`` beyond the tool point.
    """
    s = np.asarray(size, float)
    if s.shape != (3,) or not np.all(np.isfinite(s)) or np.any(s <= 0):
        raise InfeasibleSkill(f"object size {s.tolist()} must be three positive lengths [m]", condition="input")
    return transform(np.diag([1.0, -1.0, -1.0]), [0.0, 0.0, 0.5 * s[2]])


def top_face_grasp(T_world_obj: ArrayLike, size: ArrayLike, yaw: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(world pose of the tool at the top face centre, outward top normal) for a suction pick.

    The top face is the one whose outward normal is closest to world +z; the tool z-axis is its inward
    normal; the tool x-axis is the face's first in-plane box axis, turned by ``yaw`` [rad] about tool z.
    """
    top = face_along(T_world_obj, size, [0.0, 0.0, 1.0])
    R = frame_from_z(-top.normal, top.in_plane[0]) @ rot_z(yaw)
    return transform(R, top.centre), top.normal


def grasp_poses(step: PickStep, T_world_obj: np.ndarray, size: ArrayLike,
                yaw: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(tool pose at the contact, tool pose at the pre-grasp ``step.approach_height`` above it along the top
    face's normal), 4x4 (:func:`top_face_grasp`)."""
    T_contact, n_top = top_face_grasp(T_world_obj, size, yaw)
    T_pre = T_contact.copy()
    T_pre[:3, 3] += step.approach_height * n_top
    return T_contact, T_pre


#: The starts of the pick's pre-grasp IK that use no random generator: the arm's state, then home.
DETERMINISTIC_STARTS = 2


class PickSkill(Skill[PickStep]):
    name = "pick"
    summary = "suction-attach a resting object by its top face (pre-grasp, contact, lift)"
    Step = PickStep
    #: The simulation adds ``attach_offset_m``/``attach_offset_rad``/``attached_at`` to any attaching step.
    outcome_fields = OutcomeFields(predicted=("contact_point", "approach_height"),
                                   measured=("attach_offset_m", "attach_offset_rad", "attached_at"))

    def check(self, step: PickStep, task: TaskFile) -> list[StepIssue]:
        spec = task.objects.get(step.object)
        if spec is not None and spec.held_by is not None:
            me = next((i for i, s in enumerate(task.steps) if s is step), len(task.steps))
            if not any(step.object in s.objects_used() for s in task.steps[:me]):
                return [StepIssue("object", f"{step.object} is already held by {spec.held_by} at the start")]
        return []

    def first_goals(self, step: PickStep, ctx: SkillContext) -> tuple[np.ndarray, ...]:
        """The pre-grasp configurations of the first tool orientation :meth:`plan` tries (IK from the arm's
        state in ``ctx.world``); none when the object is not resting free."""
        first = self._first_pre_grasps(step, ctx)
        return () if first is None else first[1]

    def first_states(self, step: PickStep, ctx: SkillContext) -> tuple[JointState, ...]:
        """The pre-grasp states (moving down towards the contact) of the first tool orientation, for the step
        before to rank its candidates by the way here (:mod:`impactctl.skills.lookahead`; no collision check)."""
        return self._descending_pre_grasps(step, ctx)

    def offered_first_states(self, step: PickStep, ctx: SkillContext) -> tuple[JointState, ...]:
        """The pre-grasp states (moving down towards the contact) :meth:`plan` offers whatever its random
        restarts find, from the arm's state in ``ctx.world``: its IK's first two starts are that state and home
        (:func:`impactctl.robot.ik.solve_ik`), so a step before can estimate the way here with the states it
        will be offered (:mod:`impactctl.skills.toss_cycle`; no collision check). Offered as they are when the
        step after the pick tells nothing (a landing toss); before a place, or a toss with ``objective: cycle``,
        they are ranked with the others (:mod:`impactctl.skills.lookahead`) and may be cut."""
        return self._descending_pre_grasps(step, ctx, DETERMINISTIC_STARTS)

    def _descending_pre_grasps(self, step: PickStep, ctx: SkillContext, starts: int | None = None
                               ) -> tuple[JointState, ...]:
        """The pre-grasp states (moving down towards the contact) of :meth:`_first_pre_grasps`' solutions."""
        first = self._first_pre_grasps(step, ctx, starts)
        if first is None:
            return ()
        T_contact, pre = first
        arm = ctx.cell.arms[step.robot]
        return tuple(descending_states(arm, straight_pairs(arm, contact_pairs(arm, pre, T_contact, ctx.rng)), ctx))

    @staticmethod
    def _first_pre_grasps(step: PickStep, ctx: SkillContext, starts: int | None = None
                          ) -> tuple[np.ndarray, tuple[np.ndarray, ...]] | None:
        """(the contact pose, the pre-grasp IK solutions from the arm's state in ``ctx.world``) of the first
        tool orientation (``starts``: from the IK's first that many starts only); None when the object is not
        resting free."""
        obj = ctx.world.objects.get(step.object)
        if obj is None or obj.held_by:
            return None
        T_contact, T_pre = grasp_poses(step, obj.pose.as_matrix(), ctx.task.objects[step.object].size)
        arm = ctx.cell.arms[step.robot]
        n = ctx.task.planner.ik_solutions if starts is None else min(starts, ctx.task.planner.ik_solutions)
        restarts = {} if starts is None else {"max_restarts": starts}
        return T_contact, tuple(arm.ik(matrix_to_se3(T_pre), ctx.rng, n_solutions=n,
                                       q_seed=ctx.world.robots[step.robot].q, **restarts))

    def plan(self, step: PickStep, ctx: SkillContext) -> SkillPlan:
        arm = ctx.cell.arms[step.robot]
        obj = ctx.world.objects[step.object]
        if obj.held_by:
            raise InfeasibleSkill(f"{step.object} is held by {list(obj.held_by)}; pick needs it free and resting",
                                  condition="resting")
        spec = ctx.task.objects[step.object]
        T_obj = obj.pose.as_matrix()
        q_now = ctx.world.robots[step.robot].q
        n_max = ctx.task.planner.ik_solutions
        checker = None if ctx.checker is None else ctx.checker()
        blocked: list[str] = []  # what the pre-grasp states of the tried orientations collide with
        for yaw in (0.0, np.pi / 2, np.pi, -np.pi / 2):  # one tool orientation for all candidates
            T_contact, T_pre = grasp_poses(step, T_obj, spec.size, yaw)
            pre = arm.ik(matrix_to_se3(T_pre), ctx.rng, n_solutions=n_max, q_seed=q_now)
            if checker is not None:  # the planner's world: a pre-grasp in collision is no candidate
                ok, hits = valid_states(checker, pre)
                blocked += hits
                pre = [q for q, v in zip(pre, ok, strict=True) if v]
            pairs = straight_pairs(arm, contact_pairs(arm, pre, T_contact, ctx.rng))
            if pairs:
                break
        else:
            if blocked:
                raise InfeasibleSkill(f"every pre-grasp state above {step.object} collides: "
                                      f"{'; '.join(sorted(set(blocked)))}", condition="collision-free grasp",
                                      hint="move the object or the fixture named so that the hand clears it",
                                      field="object")
            raise UnreachableTarget(f"arm {step.robot} cannot reach the top face of {step.object} at "
                                    f"{np.round(T_obj[:3, 3], 3).tolist()} from above", closest=T_obj[:3, 3].tolist(),
                                    hint="place the object within the arm's reach")
        tool_T_obj = inverse(T_contact) @ T_obj
        held = ObjectState(step.object, obj.pose, held_by=(step.robot,), tool_T_object={step.robot: tool_T_obj},
                           resting=False)
        after = next_step(ctx, step.robot)
        if after is not None and isinstance(after.skill, WaysOn) and after.skill.tells_ways(after.step):
            # a cycle toss: its releases depend on the lift
            pairs = rank_branches(arm, step.robot, pairs, ctx, self._ways(step, ctx, after, held))
        else:
            ahead = self._ahead(step, ctx, pairs[0][0], T_pre @ tool_T_obj, held, after)
            pairs = with_nearest(arm, pairs, T_pre, T_contact, ahead, ctx.rng, checker)
            pairs = rank_pairs(arm, step.robot, pairs, ctx, ahead)
        vias = straight_via_points(arm, step.robot, pairs, ctx, T_pre, T_contact, event="attach",
                                   labels=("pre-grasp", "attach"), event_data=AttachData({step.robot: tool_T_obj}))
        prediction = {"contact_point": T_contact[:3, 3].tolist(), "approach_height": step.approach_height,
                      "tool_T_object": tool_T_obj.tolist()}
        data = {"object": step.object, "tool_T_object": {step.robot: tool_T_obj}, "contact_point": T_contact[:3, 3]}
        return SkillPlan(vias, {step.robot: None}, prediction, {step.object: held}, data)

    @staticmethod
    def _ahead(step: PickStep, ctx: SkillContext, q_lift: np.ndarray, T_held: np.ndarray,
               held: ObjectState, after: NextStep | None) -> tuple[JointState, ...]:
        """The next step's (``after``'s) first states in the world this pick leaves: the arm at the lift
        ``q_lift`` (at rest), the object held there (its pose ``T_held``)."""
        lifted = replace(held, pose=Pose(T_held[:3, 3], T_held[:3, :3]))
        world = WorldState(ctx.world.time, {**ctx.world.robots, step.robot: JointState(q_lift)},
                           {**ctx.world.objects, step.object: lifted})
        return next_states(ctx, step.robot, world, after)

    @staticmethod
    def _ways(step: PickStep, ctx: SkillContext, after: NextStep, held: ObjectState
              ) -> Callable[[JointState], tuple[WayOn, ...]]:
        """The next step's (``after``'s) first states and ways on as a function of the pick's moving lift state:
        asked in the world that lift leaves, the object held where the sequencer carries it (FK at the lift ·
        the grasp), each with a generator and a skill instance of its own."""
        arm = ctx.cell.arms[step.robot]
        tool_T_obj = held.tool_T_object[step.robot]

        def ways(lift: JointState) -> tuple[WayOn, ...]:
            T = se3_to_matrix(arm.fk(lift.q)) @ tool_T_obj
            lifted = replace(held, pose=Pose(T[:3, 3], T[:3, :3]))
            world = WorldState(ctx.world.time, {**ctx.world.robots, step.robot: lift},
                               {**ctx.world.objects, step.object: lifted})
            return after.fresh_skill().ways_on(after.step, after.at(world, after.ctx.rng.spawn(1)[0]))

        return ways

    # ------------------------------------------------------------------ lifecycle
    def judge(self, step: StepModel, record: StepRecord, outcome: Outcome | None, tracking: TrackingStats) -> Verdict:
        """The tool passed the pre-grasp, contact and lift via-points within ``VIA_POINT_TOLERANCE_M``."""
        return Verdict.of(via_point_problems(tracking))

    def summarize(self, outcome: dict[str, Any], measured: bool) -> str:
        keys = ("attached_at", "attach_offset_m") if measured else ("contact_point",)
        return ", ".join(f"{k} {fmt(outcome.get(k))}" for k in keys)
