"""The ``box`` skill (paper sec. VI): tilt a resting parcel onto its next face with one impulse.

The physics (impact point M, post-impact angular velocity ω+, the contact point's velocity v_M+ and the
feasibility conditions of eqs. 14, 19-22) is :func:`impactctl.skills.boxing.boxing_impulse`; the impact
with the real pad and arm is :mod:`impactctl.skills.box_impact`. This module turns them into a via-point:
the pad's lowest edge at M (where the impulse acts on a face turning about its bottom pivot), the tool
z-axis along the push direction, one candidate per (pad orientation, IK solution) clear of the fixtures and
of the parcel just before the impact, each arriving along v_M+ fast enough (its own arm inertia Λ_C at the
pad's edge) that after the plastic, sticking impact pad and face share v_M+; the sticking impulse must lie
in the pad's friction cone (eq. 20) and leave the pivot on the table (eq. 14), per candidate. When the step
leaves ``impact_height_ratio`` out, the heights of ``HEIGHT_RATIOS`` are tried in turn. The sequencer then
brakes the arm to rest (the pad leaves the face within one or two physics steps). The pads' friction is the
simulated world's (:data:`impactctl.sim.world.PAD_FRICTION` × μ): one world.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from impactctl.errors import ImpactError, InfeasibleSkill, UnreachableTarget
from impactctl.planning.braking import braking_trajectory
from impactctl.planning.world_model import PLANNING_MARGIN, planning_checker
from impactctl.robot.collision import BoxGeometry, CollisionChecker, fixture_geometries
from impactctl.scene import ground_height
from impactctl.sim.world import PAD_FRICTION
from impactctl.skills import box_outcome
from impactctl.skills.base import ObjectState, Pose, Skill, SkillContext, SkillPlan, StepIssue, StepModel, ViaPoint
from impactctl.skills.box_approach import StickingProblem, sticking_approach
from impactctl.skills.box_impact import contact_inertia, contact_jacobian, pad_face, solve_impact
from impactctl.skills.box_separation import PostImpactLeg, impulse_drop, post_impact_leg, separation_gap
from impactctl.skills.boxing import CONTACT_S, BoxingPrediction, boxing_impulse
from impactctl.skills.geometry import matrix_to_se3, rpy_to_matrix, tool_orientations, transform
from impactctl.skills.lifecycle import Monitor, MonitorContext, Outcome, TrackingStats, Verdict
from impactctl.skills.payloads import ImpactData
from impactctl.skills.steps import BoxStep
from impactctl.spatial import GRAVITY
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


def tool_point_velocity(arm: Arm, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray | None, str]:
    """A joint velocity within the limits giving the tool the twist [v; 0] at ``q`` (the pad not turning:
    a pad turning while it approaches sweeps over the face before the impact); (None, why) if none."""
    sol = arm.joint_velocity_for_twist(q, np.concatenate([v, np.zeros(3)]))
    return (sol.qd, "") if sol.achievable else (None, sol.message)


#: Left out, the push direction is one of the parcel's horizontal face normals at most this far from the
#: direction from the arm's base to the parcel [rad] (the pad then hits a face the arm can see).
PUSH_MAX_ANGLE_RAD = 1.9
#: Impact heights tried, as fractions of the parcel's height, when the step leaves impact_height_ratio out.
HEIGHT_RATIOS = (0.75, 0.85, 0.65, 0.9, 0.55)
#: Directions of approach tried, as fractions of the sticking direction's elevation atan(x_M / l) (0: the
#: pad moves along the push only, 1: along v_M+, the pad moving with the face).
APPROACH_FRACTIONS = (1.0,)

#: IK solutions asked for per pad orientation (the arm's inertia and speed differ between them).
IK_PER_ORIENTATION = 3
#: The pad's top stays this far below the parcel's top edge [m].
TOP_CLEARANCE_M = 0.003
#: The pad may come this close to the turning face after the impact (penetration) [m].
SEPARATION_TOL_M = 2e-4
#: On the approach the boxed parcel is an obstacle with its struck face recessed by this [m] (the impact
#: state clear of it by FACE_RECESS_M − PLANNING_MARGIN).
FACE_RECESS_M = 0.012
#: Without a clear straight run-up the planner gets this many times planner.ik_solutions goals.
FALLBACK_GOALS = 3
#: Configurations checked along the run-up.
RUN_UP_SAMPLES = 8


@dataclass(frozen=True)
class Candidate:
    """One impact state: joint state, the tool point's target [m], the impulse's point of application on
    the pad's lowest edge [m], the tool velocity [m/s] and the impulse on the parcel [N s] (world), the
    ratio |v_tool| / |v_M+|, whether the pad sticks and why the straight run-up into it is blocked ("" when
    clear, :func:`_run_up_blocked`): the first impact height with a clear candidate is taken, with only its
    clear candidates; else the first with any candidate, with all of them."""

    state: JointState
    tool_point: np.ndarray
    contact: np.ndarray
    tool_velocity: np.ndarray
    impulse: np.ndarray
    speed_factor: float
    sticking: bool
    run_up: str = ""
    leg: PostImpactLeg | None = None

    @property
    def clear_run_up(self) -> bool:
        return not self.run_up


def _pivot_lifts(pred: BoxingPrediction, mass: float, J: np.ndarray) -> bool:
    """Eq. 14 (unilateral) for the impulse J: the table's impulse at O, R = m v_G+ − J, must not pull down
    more than the weight's impulse over the contact holds (R_z >= −m g Δt_c)."""
    u, e = pred.push_direction, pred.axis
    rG = -pred.d1 * np.cos(pred.alpha1) * u + pred.d1 * np.sin(pred.alpha1) * np.array([0.0, 0.0, 1.0])
    R = mass * pred.omega_plus * np.cross(e, rG) - J
    return bool(R[2] < -mass * GRAVITY * CONTACT_S)


def box_candidates(arm: Arm, pred: BoxingPrediction, spec: ObjectSpec, ctx: SkillContext,
                   reasons: list[str], obstacle: tuple[str, BoxGeometry]) -> list[Candidate]:
    """Every (pad orientation, IK solution) with the direction of approach of ``APPROACH_FRACTIONS`` that
    needs the least of the joint velocity limits (module :mod:`impactctl.skills.box_impact`); the reason of
    each rejection is appended to ``reasons``."""
    M, u, e = pred.impact_point, pred.push_direction, pred.axis
    z = np.array([0.0, 0.0, 1.0])
    r = np.cross(e, M - pred.pivot)
    r -= (r @ e) * e
    top = float(pred.pivot[2] + pred.height)
    pad = pad_face(arm)
    mu = pad_friction(spec)
    q_now = ctx.world.robots[arm.name].q
    fixtures = ctx.checker() if ctx.checker is not None else None
    with_parcel = _parcel_checker(arm, ctx, *obstacle)
    a_brake = ctx.task.planner.acceleration_fraction * arm.limits.a_max
    beta_stick = float(np.arctan2(pred.depth, pred.impact_height))
    rotation = box_outcome.FreeRotation.of(pred, spec.mass)
    problem = _sticking_problem(pred, spec.mass, r, mu)
    out: list[Candidate] = []
    others: list[Candidate] = []
    for R in tool_orientations(u, [0.0, 0.0, -1.0], 8):
        offset, pad_height = pad.edge(R)
        if M[2] + pad_height > top - TOP_CLEARANCE_M:
            reasons.append(f"the pad ({1e3 * pad_height:.1f} mm high) does not fit on the face above the impact "
                           f"height {pred.impact_height:.3f} m")
            continue
        target = M - offset
        for q in arm.ik(matrix_to_se3(transform(R, target)), ctx.rng, n_solutions=IK_PER_ORIENTATION, q_seed=q_now):
            if fixtures is not None and not fixtures.is_valid(q):
                reasons.append(f"the impact configuration collides ({fixtures.first_collision(q)})")
                continue
            mobility = np.linalg.inv(contact_inertia(arm, q, offset))
            best: tuple[float, Candidate] | None = None
            for frac in APPROACH_FRACTIONS:
                beta = frac * beta_stick
                d = np.cos(beta) * u + np.sin(beta) * z
                sol = solve_impact(mobility, r, pred.inertia_pivot, d, u, mu)
                if sol is None or not sol.sticking:
                    reasons.append(f"eq. 20: approaching at {np.degrees(beta):.0f}° above the push the pad "
                                   f"would slide on the face (its impulse leaves the cone of μ_pad = {mu:.2f})")
                    continue
                scale = pred.omega_plus / sol.omega
                v, J = scale * d, scale * sol.impulse
                if _pivot_lifts(pred, spec.mass, J):
                    reasons.append(f"approaching at {np.degrees(beta):.0f}° the pad's impulse lifts the pivot "
                                   "off the table (eq. 14)")
                    continue
                qd, why = tool_point_velocity(arm, q, v)
                if qd is None:
                    reasons.append(f"|v_tool| = {np.linalg.norm(v):.3f} m/s at {np.degrees(beta):.0f}°: {why}")
                    continue
                state = JointState(q, qd)
                Jc = contact_jacobian(arm, q, offset)
                drop, after = impulse_drop(state, -np.linalg.solve(arm.mass_matrix(q), Jc.T @ J))
                leg = post_impact_leg(arm, drop, after, a_brake, partial(
                    separation_gap, arm, offset=offset, pivot=pred.pivot, push=u, depth=pred.depth,
                    rotation=rotation, deficit=np.zeros(3)), SEPARATION_TOL_M)
                if isinstance(leg, str):
                    reasons.append(leg)
                    continue
                why_not = _run_up_blocked(arm, state, a_brake, with_parcel)
                use = float(np.max(np.abs(qd) / arm.limits.v_max))
                cand = Candidate(state, target, M.copy(), v, J, float(np.linalg.norm(v) / np.linalg.norm(
                    pred.impact_velocity)), sol.sticking, why_not, leg)
                if best is None or use < best[0]:
                    best = (use, cand)
            if best is not None:
                out.append(best[1])
                continue
            general = _general_candidate(arm, q, offset, target, pred, spec, problem, a_brake, rotation,
                                         with_parcel, reasons)
            if general is not None:
                others.append(general[1])
    # along v_M+ first (measured: ω+ −3 … +4 %, the general approach +5 … +8 %); the least joint-speed
    # sticking approach (box_approach) where no candidate along v_M+ has a clear run-up
    return out if any(c.clear_run_up for c in out) else out + others


def _general_candidate(arm: Arm, q: np.ndarray, offset: np.ndarray, target: np.ndarray, pred: BoxingPrediction,
                       spec: ObjectSpec, problem: StickingProblem, a_brake: np.ndarray,
                       rotation: box_outcome.FreeRotation, with_parcel: CollisionChecker,
                       reasons: list[str]) -> tuple[float, Candidate] | None:
    """The candidate at ``q`` whose pre-impact pad velocity is the least joint-speed one of every sticking
    approach (:func:`impactctl.skills.box_approach.sticking_approach`), with its post-impact leg and run-up;
    None (the reason appended) when there is none."""
    sol = sticking_approach(arm, q, offset, problem)
    if isinstance(sol, str):
        reasons.append(sol)
        return None
    state = JointState(q, sol.qd)
    Jc = contact_jacobian(arm, q, offset)
    drop, after = impulse_drop(state, -np.linalg.solve(arm.mass_matrix(q), Jc.T @ sol.impulse))
    leg = post_impact_leg(arm, drop, after, a_brake, partial(
        separation_gap, arm, offset=offset, pivot=pred.pivot, push=pred.push_direction, depth=pred.depth,
        rotation=rotation, deficit=np.zeros(3)), SEPARATION_TOL_M)
    if isinstance(leg, str):
        reasons.append(leg)
        return None
    v = sol.pad_velocity
    why_not = _run_up_blocked(arm, state, a_brake, with_parcel)
    cand = Candidate(state, target, pred.impact_point.copy(), v, sol.impulse,
                     float(np.linalg.norm(v) / np.linalg.norm(pred.impact_velocity)), True, why_not, leg)
    return sol.use, cand


def _sticking_problem(pred: BoxingPrediction, mass: float, lever: np.ndarray, mu: float) -> StickingProblem:
    """The impact's requirements for :func:`sticking_approach`: ω⁺ about ê with the lever ``lever``, μ_pad
    ``mu``, the pivot kept on the table (eq. 14: J_z ≤ m v_G+,z + m g Δt_c)."""
    u, e = pred.push_direction, pred.axis
    rG = -pred.d1 * np.cos(pred.alpha1) * u + pred.d1 * np.sin(pred.alpha1) * np.array([0.0, 0.0, 1.0])
    vGz = float(pred.omega_plus * np.cross(e, rG)[2])
    return StickingProblem(lever, pred.inertia_pivot, pred.omega_plus, u, e, mu,
                           mass * vGz + mass * GRAVITY * CONTACT_S)


def _run_up_blocked(arm: Arm, state: JointState, a_max: np.ndarray, checker: CollisionChecker) -> str:
    """Why the straight run-up into the impact state is blocked ("" when it is clear): every joint
    accelerating from rest at ``a_max`` to arrive at ``state`` (the braking leg from (q, −q̇) played
    backwards, what the planner's minimum-time steering does), checked against the world with the parcel an
    obstacle, its struck face recessed (:func:`approach_obstacle`); the run-up's start inside the joint limits."""
    back = braking_trajectory(JointState(state.q, -state.qd), a_max)
    if not arm.within_limits(back.end_state.q):
        return "the run-up into the impact would start outside the joint limits"
    for t in np.linspace(0.0, back.duration, RUN_UP_SAMPLES):
        q = back.state_at(float(t)).q
        if not checker.is_valid(q):
            return (f"the run-up into the impact passes through {checker.first_collision(q)} "
                    f"({1e3 * t:.0f} ms before it)")
    return ""


def approach_obstacle(name: str, size: ArrayLike, T_world_box: np.ndarray, push: np.ndarray) -> BoxGeometry:
    """The boxed parcel as an obstacle of the approach: its struck (near) face recessed by ``FACE_RECESS_M``
    along the push ``push``, so that the impact state (the pad on that face) is clear of it while every other
    way through the parcel is not (one world: the parcel is in the simulation all along)."""
    R, c = np.asarray(T_world_box[:3, :3], float), np.asarray(T_world_box[:3, 3], float)
    k = int(np.argmax(np.abs(R.T @ push)))
    dims = np.array(size, float)
    dims[k] -= FACE_RECESS_M
    return BoxGeometry(f"{name} (its struck face recessed)", dims, pin.SE3(R, c + 0.5 * FACE_RECESS_M * push))


def _parcel_checker(arm: Arm, ctx: SkillContext, name: str, obstacle: BoxGeometry) -> CollisionChecker:
    """The checker of the approach leg: the planner's, the boxed parcel ``name`` as ``obstacle``
    (:func:`approach_obstacle`) — what the sequencer checks the leg into the impact against."""
    task = ctx.task
    return planning_checker(ctx.cell, (arm.name,), ctx.world, {n: o.size for n, o in task.objects.items()},
                            [*fixture_geometries(task.fixtures), obstacle], ground_height(task.fixtures),
                            PLANNING_MARGIN, {name})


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
        """Impact height (when not given), pad orientation, IK solution and direction of approach chosen so
        that the arm gives the pad the speed the impulse needs (:mod:`impactctl.skills.box_impact`); the
        first ratio of ``HEIGHT_RATIOS`` with a candidate wins."""
        arm = ctx.cell.arms[step.robot]
        obj = ctx.world.objects[step.object]
        if obj.held_by or not obj.resting:
            raise InfeasibleSkill(f"{step.object} is not resting on the table (held by {list(obj.held_by)})",
                                  condition="resting", hint="box a parcel lying on the table")
        spec = ctx.task.objects[step.object]
        T_box = obj.pose.as_matrix()
        ratios = HEIGHT_RATIOS if step.impact_height_ratio is None else (step.impact_height_ratio,)
        reasons: list[str] = []
        pred: BoxingPrediction | None = None
        cands: list[Candidate] = []
        fallback: tuple[float, BoxingPrediction, list[Candidate], BoxGeometry] | None = None
        chosen: BoxGeometry | None = None
        any_feasible = False
        for push, ratio in ((d, r) for d in push_choices(step, T_box, arm.base.translation) for r in ratios):
            pred = predict(step, spec, T_box, arm.base.translation, arm.ee_v_max, ratio=ratio, push=push)
            if pred.violations():
                reasons.append(pred.violations()[0].message)
                continue
            any_feasible = True
            obstacle = approach_obstacle(step.object, spec.size, T_box, pred.push_direction)
            found = box_candidates(arm, pred, spec, ctx, reasons, (step.object, obstacle))
            if any(c.clear_run_up for c in found):
                cands = [c for c in found if c.clear_run_up]
                chosen = obstacle
                break
            if found and fallback is None:  # no straight run-up clear: the planner may still find a curved one
                fallback = (ratio, pred, found, obstacle)
        if not cands and fallback is not None:
            ratio, pred, cands, chosen = fallback
        assert pred is not None
        if not cands:
            if not any_feasible:
                pred.raise_if_infeasible()
            stated = [f for f in ("impact_height_ratio", "push_direction", "energy_margin")
                      if f in step.model_fields_set]
            pushes = "; ".join(str(np.round(d[:2], 3).tolist())
                               for d in push_choices(step, T_box, arm.base.translation))
            raise UnreachableTarget(f"arm {step.robot} cannot tilt {step.object} with one impulse at any impact "
                                    f"height ({', '.join(f'{r:g}' for r in ratios)} of its height), push direction "
                                    f"({pushes}), pad orientation and IK solution: "
                                    f"{reasons[-1] if reasons else 'no IK solution'}",
                                    closest=pred.impact_point.tolist(), field=stated[0] if stated else "object",
                                    hint=(f"leave {' and '.join(stated)} out so that the skill chooses, " if stated
                                          else "") + "move the parcel farther from the arm's base or box a lighter "
                                         "or smaller parcel (a quarter turn needs the energy of eq. 17)")
        assert chosen is not None  # set with cands
        M, u = pred.impact_point, pred.push_direction
        q_now = ctx.world.robots[step.robot].q
        # the arm's largest effective mass along the push first (speed factor k nearest 1: the impulse takes
        # the least velocity from the arm, which the tracker would otherwise try to restore), then nearest q
        # (without a clear straight run-up, the nearest first: the planner's best chance of a curved one)
        if all(c.clear_run_up for c in cands):
            cands.sort(key=lambda c: (round(c.speed_factor, 2), float(np.linalg.norm(c.state.q - q_now))))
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
                       after_event=tuple(None if c.leg is None else c.leg.trajectory for c in cands),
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
