"""The ``place`` skill: carry a held object to a target and let go of it at rest (pick and place).

The counterpart of ``toss`` for logistics without impacts: the same planner carries the parcel into its
container and the suction cup releases it at rest, ``drop_height`` above its resting height, so it comes
to rest where it was let go. Via-points: pre-place (tool ``approach_height`` straight above the release
pose), release (at rest; event ``release``) and lift (back to the pre-place pose, empty). As in ``pick``,
the pre-place is passed moving down towards the release and the lift moving up, away from it
(:mod:`impactctl.skills.approach`: the release at rest is the only stop); the lift is at rest when the next
step does not move this arm alone. The retreat is None: the next step (typically ``pick``) continues from
the lift state, non-stop. The IK branches go to the planner ranked by the way through the place on to the
next step's first states (:mod:`impactctl.skills.lookahead`), and a quarter turn whose hand collides is
skipped for the next one.

The release pose keeps the tool axis pointing down and the object level (one box axis vertical, as a
suction pick from the top face holds it), turned about the vertical to ``target.yaw`` — or, without one,
to the quarter turn closest to how the object is held now (the least wrist motion). The target is the
CoM at rest: its height must be the support's height under it plus the object's vertical half extent
(``validate`` says which height to write).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from impactctl import scene
from impactctl.errors import InfeasibleSkill, UnreachableTarget
from impactctl.planning.world_model import PLANNING_MARGIN
from impactctl.skills import place_outcome
from impactctl.skills.approach import (
    contact_pairs,
    descending_states,
    straight_pairs,
    straight_via_points,
    valid_states,
)
from impactctl.skills.base import ObjectState, Pose, Skill, SkillContext, SkillPlan, StepIssue, WorldState
from impactctl.skills.geometry import frame_from_z, inverse, matrix_to_rpy, matrix_to_se3, rot_z, rpy_to_matrix, up_axis
from impactctl.skills.lifecycle import Monitor, MonitorContext, Outcome, TrackingStats, Verdict
from impactctl.skills.lookahead import next_states, rank_pairs
from impactctl.skills.payloads import ReleaseData
from impactctl.skills.steps import PlaceStep
from impactctl.types import JointState

if TYPE_CHECKING:
    from impactctl.plan_types import StepRecord
    from impactctl.skills.base import StepModel
    from impactctl.taskfile import TaskFile

#: The target's height may differ this much from the object's resting height on its support [m].
REST_HEIGHT_TOLERANCE_M = 0.01
DOWN = np.array([0.0, 0.0, -1.0])


def release_rotations(R_tool_object: np.ndarray, R_tool_now: np.ndarray, yaw: float | None) -> list[np.ndarray]:
    """Tool rotations at the release (tool axis down), best first: the object level and turned to ``yaw``
    [rad] (and ``yaw + π``, the same footprint), or the four quarter turns ordered by how far the tool turns
    from ``R_tool_now`` about the vertical. Empty when the grasp cannot hold the object level with the tool
    axis down (the tool axis is not along one of the object's box axes)."""
    base = frame_from_z(DOWN, [1.0, 0.0, 0.0])
    if up_axis(base @ R_tool_object) is None:
        return []
    if yaw is not None:
        yaw0 = float(matrix_to_rpy(base @ R_tool_object)[2])  # the object's yaw when the tool's is 0
        return [rot_z(yaw - yaw0 + k * np.pi) @ base for k in (0, 1)]
    x_now = np.asarray(R_tool_now)[:, 0]
    now = float(np.arctan2(x_now[1], x_now[0]))
    turns = [now + k * np.pi / 2 for k in range(4)]
    return [rot_z(a) @ base for a in sorted(turns, key=lambda a: abs(np.angle(np.exp(1j * (a - now)))))]


@dataclass(frozen=True)
class ReleasePose:
    """Where a place lets go: the (pre-place, release) IK pairs, the tool poses above and at the release (4x4),
    the object's pose at the release (4x4), its CoM at rest [m] and its rotation then."""

    pairs: list[tuple[np.ndarray, np.ndarray]]
    T_pre: np.ndarray
    T_release: np.ndarray
    T_release_obj: np.ndarray
    rest: np.ndarray
    R_obj: np.ndarray


class PlaceSkill(Skill[PlaceStep]):
    name = "place"
    summary = "carry a held object to a target and let go of it at rest (pre-place, release, lift)"
    Step = PlaceStep
    outcome_fields = place_outcome.FIELDS

    def check(self, step: PlaceStep, task: TaskFile) -> list[StepIssue]:
        spec = task.objects.get(step.object)
        if spec is None:
            return []  # unknown objects are reported by the task-file cross-checks
        target = np.asarray(step.target.position, dtype=float)
        R0 = rpy_to_matrix(spec.pose.rpy) if spec.pose is not None else np.eye(3)
        half = scene.vertical_half_extent(R0, spec.size)  # a pick from the top face keeps the object's vertical axis
        issues = [StepIssue("target.position", msg)
                  for msg in scene.placement_problems("place target", target, task.fixtures, depth=half)]
        if issues:
            return issues
        want = scene.rest_height(target, half, task.fixtures)
        if abs(target[2] - want) > REST_HEIGHT_TOLERANCE_M:
            issues.append(StepIssue("target.position", (
                f"{step.object} (vertical half extent {half:.3f} m) rests with its CoM at z = {want:.3f} m at "
                f"({target[0]:.3f}, {target[1]:.3f}), not z = {target[2]:.3f} m: set target.position[2] to "
                f"{want:.3f}")))
        return issues

    def first_states(self, step: PlaceStep, ctx: SkillContext) -> tuple[JointState, ...]:
        """The pre-place states (moving down towards the release) of the release pose :meth:`plan` chooses, for
        the step before to rank its candidates by the carry here (:mod:`impactctl.skills.lookahead`; no
        collision check); none when the object is not held by the step's arm alone or no pose is reachable."""
        obj = ctx.world.objects.get(step.object)
        if obj is None or obj.held_by != (step.robot,):
            return ()
        try:
            pose = self._release_pose(step, ctx, None)
        except (InfeasibleSkill, UnreachableTarget):
            return ()
        return tuple(descending_states(ctx.cell.arms[step.robot], pose.pairs, ctx))

    def plan(self, step: PlaceStep, ctx: SkillContext) -> SkillPlan:
        arm = ctx.cell.arms[step.robot]
        obj = ctx.world.objects[step.object]
        if obj.held_by != (step.robot,):
            raise InfeasibleSkill(f"place needs {step.object} held by {step.robot} alone (held by "
                                  f"{list(obj.held_by) or 'nobody'})", condition="held", field="object")
        pose = self._release_pose(step, ctx, None if ctx.checker is None else ctx.checker())
        after = ObjectState(step.object, Pose(pose.rest, pose.R_obj.copy()), resting=True)
        left = WorldState(ctx.world.time, {**ctx.world.robots, step.robot: JointState(pose.pairs[0][0])},
                          {**ctx.world.objects, step.object: after})
        pairs = rank_pairs(arm, step.robot, pose.pairs, ctx, next_states(ctx, step.robot, left))
        vias = straight_via_points(arm, step.robot, pairs, ctx, pose.T_pre, pose.T_release, event="release",
                                   labels=("pre-place", f"place {step.object}"), event_data=ReleaseData(0.0))
        prediction = {"target_position": np.asarray(step.target.position, dtype=float).tolist(),
                      "predicted_rest_position": pose.rest.tolist(),
                      "predicted_release_position": pose.T_release_obj[:3, 3].tolist(),
                      "drop_height_m": step.drop_height}
        return SkillPlan(vias, {step.robot: None}, prediction, {step.object: after}, {"object": step.object})

    @staticmethod
    def _release_pose(step: PlaceStep, ctx: SkillContext, checker: Any) -> ReleasePose:
        """The release pose of the first of :func:`release_rotations` with (pre-place, release) IK pairs whose
        states are collision-free in ``checker``'s world (None: unchecked): a hand that hits a wall in one
        quarter turn may fit in the next."""
        arm = ctx.cell.arms[step.robot]
        obj = ctx.world.objects[step.object]
        size = ctx.task.objects[step.object].size
        tool_T_obj = np.asarray(obj.tool_T_object[step.robot], dtype=float)
        q_now = ctx.world.robots[step.robot].q
        R_tool_now = np.asarray(arm.fk(q_now).rotation)
        rotations = release_rotations(tool_T_obj[:3, :3], R_tool_now, step.target.yaw)
        if not rotations:
            raise InfeasibleSkill(f"{step.object} is not held by a face (the tool axis is not along one of its box "
                                  "axes), so it cannot be set down level", condition="grasp", field="object")
        if step.drop_height <= PLANNING_MARGIN:
            raise InfeasibleSkill(f"drop_height {step.drop_height} m leaves the held {step.object} within the planning "
                                  f"margin {PLANNING_MARGIN} m of its support at the release", condition="drop height",
                                  field="drop_height", hint=f"set drop_height above {PLANNING_MARGIN} m (default 0.01)")
        target = np.asarray(step.target.position, dtype=float)
        n_max = ctx.task.planner.ik_solutions
        blocked: list[str] = []  # what the pre-place and release states of the tried turns collide with
        for R_tool in rotations:
            R_obj = R_tool @ tool_T_obj[:3, :3]
            half = scene.vertical_half_extent(R_obj, size)
            rest = target.copy()
            rest[2] = scene.rest_height(target, half, ctx.task.fixtures)
            if abs(rest[2] - target[2]) > REST_HEIGHT_TOLERANCE_M:
                raise InfeasibleSkill(f"{step.object} rests with its CoM at z = {rest[2]:.3f} m there, not "
                                      f"{target[2]:.3f} m", condition="rest height", field="target.position")
            T_obj = np.eye(4)
            T_obj[:3, :3], T_obj[:3, 3] = R_obj, rest + np.array([0.0, 0.0, step.drop_height])
            T_release = T_obj @ inverse(tool_T_obj)
            T_pre = T_release.copy()
            T_pre[2, 3] += step.approach_height
            pre = arm.ik(matrix_to_se3(T_pre), ctx.rng, n_solutions=n_max, q_seed=q_now)
            candidates = contact_pairs(arm, pre, T_release, ctx.rng)
            if checker is not None:  # the planner's world: a pre-place or release state in collision is no candidate
                ok, hits = valid_states(checker, [q for pair in candidates for q in pair])
                blocked += hits
                candidates = [pair for k, pair in enumerate(candidates) if ok[2 * k] and ok[2 * k + 1]]
            pairs = straight_pairs(arm, candidates)
            if pairs:
                return ReleasePose(pairs, T_pre, T_release, T_obj, rest, R_obj)
        if blocked:
            raise InfeasibleSkill(f"every pre-place or release state of {step.object} at "
                                  f"{target.round(3).tolist()} collides: {'; '.join(sorted(set(blocked)))}",
                                  condition="collision-free release", field="target.position",
                                  hint="move the target away from the fixture named so that the hand clears it")
        raise UnreachableTarget(f"arm {step.robot} cannot set {step.object} down at {target.round(3).tolist()} "
                                "with the tool pointing down", closest=target.tolist(),
                                hint="place the target within the arm's reach")

    # ------------------------------------------------------------------ lifecycle (place_outcome)
    def monitor(self, record: StepRecord, ctx: MonitorContext) -> Monitor | None:
        return place_outcome.place_monitor(record, ctx)

    def judge(self, step: StepModel, record: StepRecord, outcome: Outcome | None, tracking: TrackingStats) -> Verdict:
        return place_outcome.judge_place(step, record, outcome, tracking)

    def summarize(self, outcome: dict[str, Any], measured: bool) -> str:
        return place_outcome.summarize_place(outcome, measured)
