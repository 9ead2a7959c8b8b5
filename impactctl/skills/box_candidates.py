"""Impact candidates of the box skill: one per (pad orientation, IK solution), with its pre-impact joint
velocity, its impulse, its post-impact leg and whether its straight run-up is clear (paper sec. VI).

Each candidate puts the pad's lowest edge at M (where the impulse acts on a face turning about its bottom
pivot) with the tool z-axis along the push, clear of the fixtures. Its approach is, first, the translation
along v_M+ fast enough (its own arm inertia Λ_C at the pad's edge) that after the plastic, sticking impact
pad and face share v_M+ (:mod:`impactctl.skills.box_impact`); where that is out of the arm's reach, has no
clear run-up or would make the pivot slide, the least joint-speed sticking approach of
:mod:`impactctl.skills.box_approach`. The sticking impulse lies in the pad's friction cone (eq. 20) and
leaves the pivot on the table (eq. 14). The boxed parcel is an obstacle of the approach with its struck face
recessed (:func:`approach_obstacle`): one world.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from functools import cached_property, partial
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from impactctl.planning.braking import braking_trajectory
from impactctl.planning.world_model import PLANNING_MARGIN, planning_checker
from impactctl.robot.collision import BoxGeometry, CollisionChecker, fixture_geometries
from impactctl.scene import ground_height
from impactctl.sim.world import PAD_FRICTION
from impactctl.skills import box_outcome
from impactctl.skills.base import SkillContext
from impactctl.skills.box_approach import StickingProblem, no_impulse, no_impulse_reason, sticking_approach
from impactctl.skills.box_impact import contact_inertia, contact_jacobian, pad_face, solve_impact
from impactctl.skills.box_separation import PostImpactLeg, impulse_drop, post_impact_leg, separation_gap
from impactctl.skills.boxing import CONTACT_S, BoxingPrediction
from impactctl.skills.geometry import matrix_to_se3, tool_orientations, transform
from impactctl.spatial import GRAVITY
from impactctl.types import JointState

if TYPE_CHECKING:
    from impactctl.robot.model import Arm
    from impactctl.taskfile import ObjectSpec

__all__ = ["FACE_RECESS_M", "FALLBACK_GOALS", "IK_PER_ORIENTATION", "IK_RETRY_PER_ORIENTATION", "LATE_SEPARATION_TOL_M",
           "SEPARATION_TOL_M", "Candidate",
           "approach_obstacle", "box_candidates", "pad_friction", "pivot_slides", "rank", "sticking_problem"]


def pad_friction(spec: ObjectSpec) -> float:
    """μ_pad: the hand/finger pads' friction on the parcel, as the simulated world combines it (one world:
    :data:`impactctl.sim.world.PAD_FRICTION` times the parcel's friction)."""
    return PAD_FRICTION * spec.friction


def tool_point_velocity(arm: Arm, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray | None, str]:
    """A joint velocity within the limits giving the tool the twist [v; 0] at ``q`` (the translation along
    v_M+, the approach tried first; :mod:`impactctl.skills.box_approach` lets the pad turn); (None, why)."""
    sol = arm.joint_velocity_for_twist(q, np.concatenate([v, np.zeros(3)]))
    return (sol.qd, "") if sol.achievable else (None, sol.message)


#: IK solutions asked for per pad orientation (the arm's inertia and speed differ between them).
IK_PER_ORIENTATION = 3
#: ... and when none of them gives a candidate with a clear run-up at any push direction and height (the
#: arm's joint speed and run-up differ between IK solutions of one pose: 8 find one where 3 do not); the
#: retry also bounds the tool's turn in norm, not per axis (box_approach: full_turn).
IK_RETRY_PER_ORIENTATION = 8
#: The pad's lowest edge (where the impulse acts) stays this far below the parcel's top edge [m]; the rest
#: of the pad may reach above it: the face turns away from the pad about the far pivot, its top edge the
#: fastest (ω⁺ (h û + x_M ẑ) against the contact's ω⁺ (l û + x_M ẑ)), so nothing above M touches again.
TOP_CLEARANCE_M = 0.003
#: The pad may come this close to the turning face after the impact (penetration) [m].
SEPARATION_TOL_M = 2e-4
#: ... in the skill's last search, when no candidate keeps within ``SEPARATION_TOL_M`` [m]. The deepest
#: point of the gap is the end of the impulse's drop (``box_separation.impulse_drop``, 2 ticks), where the
#: reference runs ahead of the stopped pad by about (c⁻ − c⁺)·û × 1 ms: 0.2-0.3 mm for heavy parcels
#: (k = 1.2-1.4), which the tighter bound refused although the gap opens from the next tick on. Measured
#: with it (docs/benchmarks.md, "Session 7: box fidelity"): the pad presses 1-2 ms, ω⁺ within the judge.
LATE_SEPARATION_TOL_M = 4e-4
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
    the pad's lowest edge [m], the pad's velocity there before the impact [m/s] (the tool point's too when
    the pad does not turn) and the impulse on the parcel [N s] (world), the ratio of that speed to |v_M+|,
    whether the pad sticks, why the straight run-up into it is blocked ("" when clear,
    :func:`_run_up_blocked`) and its post-impact leg."""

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


@dataclass(frozen=True)
class _Setting:
    """What every candidate of one (push direction, impact height) shares: the prediction and the parcel,
    the lever r = ê × OM [m], μ_pad, the braking accelerations [rad/s²], the face's free rotation (eq. 15),
    the sticking approach's requirements, the approach's checker (the parcel an obstacle), the separation
    tolerance [m] and whether the tool's turn is bounded in norm."""

    pred: BoxingPrediction
    spec: ObjectSpec
    lever: np.ndarray
    mu: float
    a_brake: np.ndarray
    rotation: box_outcome.FreeRotation
    problem: StickingProblem
    with_parcel: CollisionChecker
    separation_tol: float
    full_turn: bool

    @cached_property
    def no_impulse(self) -> bool:
        """No impulse meets the sticking approach's conditions on J alone (box_approach.no_impulse)."""
        return no_impulse(self.problem)


@dataclass
class _Approach:
    """One approach into a slot's impact state: the candidate (None: none, or refused when judged), whether
    its post-impact leg has been judged (:func:`_judged`) and why its run-up is blocked ("" clear, None not
    checked yet: :func:`_run_up_blocked`)."""

    candidate: Candidate | None
    judged: bool = False
    run_up: str | None = None


@dataclass
class _Slot:
    """One collision-free (pad orientation, IK solution) and what is known of it so far: the configuration,
    the pad edge's offset from the tool point [m], the tool point's target [m], the edge's half length [m],
    this slot's reasons of rejection in the order they arose, the approach along v_M+ and the sticking
    approach (solved only when no slot's approach along v_M+ holds the pivot)."""

    q: np.ndarray
    offset: np.ndarray
    target: np.ndarray
    half_edge: float
    reasons: list[str]
    along: _Approach
    general: _Approach = field(default_factory=lambda: _Approach(None, True))


def rank(candidate: Candidate, q_now: np.ndarray) -> tuple[float, float]:
    """The order of candidates with a clear run-up (the plan keeps the first ``planner.ik_solutions``): the
    arm's largest effective mass along the push first (speed factor k nearest 1: the impulse takes the least
    velocity from the arm, which the tracker would otherwise try to restore), then nearest ``q_now``."""
    return round(candidate.speed_factor, 2), float(np.linalg.norm(candidate.state.q - q_now))


def box_candidates(arm: Arm, pred: BoxingPrediction, spec: ObjectSpec, ctx: SkillContext,
                   reasons: list[str], obstacle: tuple[str, BoxGeometry],
                   ik_per_orientation: int = IK_PER_ORIENTATION, full_turn: bool = False,
                   separation_tol: float = SEPARATION_TOL_M) -> list[Candidate]:
    """Every (pad orientation, IK solution) with the approach along v_M+ (module
    :mod:`impactctl.skills.box_impact`), else the least joint-speed sticking approach of
    :mod:`impactctl.skills.box_approach` (``full_turn``: the tool's turn bounded in norm), in tiers: along
    v_M+ where it has a clear run-up and holds the pivot; else the sticking approaches with a clear run-up;
    else along v_M+ with a clear run-up (the pivot sliding); else all. ``ik_per_orientation`` IK solutions
    per pad orientation; ``separation_tol`` how close the pad may come to the turning face after the impact
    [m]; the reason of each rejection is appended to ``reasons``.

    The work is ordered so that no answer changes (the plan keeps the first ``planner.ik_solutions`` of a
    tier with clear run-ups in :func:`rank` order): the approaches along v_M+ are judged (post-impact leg,
    run-up) in rank order until that many hold the pivot, and those are the answer; the sticking approaches
    (one linear program each) are solved only when none does, and judged in rank order in turn. Where a
    tier is empty every candidate is judged, so the lower tiers and the reasons are those of judging all."""
    r = np.cross(pred.axis, pred.impact_point - pred.pivot)
    r -= (r @ pred.axis) * pred.axis
    mu = pad_friction(spec)
    a_brake = ctx.task.planner.acceleration_fraction * arm.limits.a_max
    setting = _Setting(pred, spec, r, mu, a_brake, box_outcome.FreeRotation.of(pred, spec.mass),
                       sticking_problem(pred, spec, r, mu), _parcel_checker(arm, ctx, *obstacle), separation_tol,
                       full_turn)
    q_now = ctx.world.robots[arm.name].q
    keep = ctx.task.planner.ik_solutions
    slots, log = _slots(arm, setting, ctx, ik_per_orientation)

    def holds(c: Candidate) -> bool:
        return c.clear_run_up and not pivot_slides(pred, spec, c.impulse)

    def clear(c: Candidate) -> bool:
        return c.clear_run_up

    # along v_M+ first where it holds the pivot (a sliding impulse cannot: judged only when none holds)
    _complete(arm, setting, [(s, s.along) for s in slots if s.along.candidate is not None
                             and not pivot_slides(pred, spec, s.along.candidate.impulse)], q_now, keep, holds)
    holding = [a.candidate for a in (s.along for s in slots) if a.judged and a.candidate and holds(a.candidate)]
    if holding:
        reasons.extend(_flat(log))
        return holding
    _complete(arm, setting, [(s, s.along) for s in slots], q_now, None, holds)
    out = [s.along.candidate for s in slots if s.along.candidate is not None]
    # then the least joint-speed sticking approach (box_approach, which holds it by construction); then along
    # v_M+ with the pivot sliding; then without a clear run-up
    for s in slots:
        s.general = _Approach(_general_approach(arm, s, setting))
    if not _complete(arm, setting, [(s, s.general) for s in slots], q_now, keep, clear):
        _complete(arm, setting, [(s, s.general) for s in slots], q_now, None, clear)
    others = [s.general.candidate for s in slots if s.general.judged and s.general.candidate is not None
              and (s.along.candidate is None or s.general.candidate.clear_run_up)]
    reasons.extend(_flat(log))
    for tier in ([c for c in others if c.clear_run_up], [c for c in out if c.clear_run_up]):
        if tier:
            return tier
    return out + others


def _complete(arm: Arm, setting: _Setting, approaches: list[tuple[_Slot, _Approach]], q_now: np.ndarray,
              keep: int | None, accept: Callable[[Candidate], bool]) -> int:
    """Judge the ``approaches`` (of their slots) still to be judged (post-impact leg and run-up,
    :func:`_judged`) in :func:`rank` order until ``keep`` of all of them pass ``accept`` (None: judge all);
    returns how many judged ones pass. ``accept`` needs a clear run-up: until ``keep`` pass, a candidate's
    run-up is checked first and a blocked one's leg is left for a later call that judges all."""
    passed = sum(1 for _, a in approaches if a.judged and a.candidate is not None and accept(a.candidate))
    todo = [(s, a, a.candidate) for s, a in approaches if a.candidate is not None and not a.judged]
    for slot, approach, candidate in sorted(todo, key=lambda t: rank(t[2], q_now)):
        if keep is not None and passed >= keep:
            break
        if approach.run_up is None:
            approach.run_up = _run_up_blocked(arm, candidate.state, setting.a_brake, setting.with_parcel)
        if keep is not None and approach.run_up:
            continue  # it cannot pass: its leg only matters if none does
        approach.candidate = _judged(arm, candidate, slot.offset, setting, slot.reasons, approach.run_up)
        approach.judged = True
        passed += approach.candidate is not None and accept(approach.candidate)
    return passed


def _judged(arm: Arm, cand: Candidate, offset: np.ndarray, setting: _Setting, reasons: list[str], run_up: str
            ) -> Candidate | None:
    """``cand`` with its post-impact leg and the verdict on its run-up ``run_up`` (:func:`_run_up_blocked`),
    or None (the reason appended) when it has no post-impact leg
    (:func:`impactctl.skills.box_separation.post_impact_leg`)."""
    Jc = contact_jacobian(arm, cand.state.q, offset)
    drop, after = impulse_drop(cand.state, -np.linalg.solve(arm.mass_matrix(cand.state.q), Jc.T @ cand.impulse))
    pred = setting.pred
    leg = post_impact_leg(arm, drop, after, setting.a_brake, partial(
        separation_gap, arm, offset=offset, pivot=pred.pivot, push=pred.push_direction, depth=pred.depth,
        rotation=setting.rotation, deficit=np.zeros(3)), setting.separation_tol)
    if isinstance(leg, str):
        reasons.append(leg)
        return None
    return replace(cand, run_up=run_up, leg=leg)


def _slots(arm: Arm, setting: _Setting, ctx: SkillContext, ik_per_orientation: int
           ) -> tuple[list[_Slot], list[str | list[str]]]:
    """The collision-free (pad orientation, IK solution) pairs with their approach along v_M+ (not judged
    yet: :func:`_along_approach`), and the log of rejections in the order they arose: a reason before IK or
    of a colliding configuration, or a pair's own list (which its judging and sticking approach extend)."""
    pred, M = setting.pred, setting.pred.impact_point
    top = float(pred.pivot[2] + pred.height)
    pad = pad_face(arm)
    q_now = ctx.world.robots[arm.name].q
    fixtures = ctx.checker() if ctx.checker is not None else None
    slots: list[_Slot] = []
    log: list[str | list[str]] = []
    for R in tool_orientations(pred.push_direction, [0.0, 0.0, -1.0], 8):
        offset, _ = pad.edge(R)
        if M[2] > top - TOP_CLEARANCE_M:
            log.append(f"the impact height {pred.impact_height:.3f} m is within {1e3 * TOP_CLEARANCE_M:.0f} mm "
                       "of the parcel's top edge")
            continue
        target = M - offset
        for q in arm.ik(matrix_to_se3(transform(R, target)), ctx.rng, n_solutions=ik_per_orientation, q_seed=q_now):
            if fixtures is not None and not fixtures.is_valid(q):
                log.append(f"the impact configuration collides ({fixtures.first_collision(q)})")
                continue
            mine: list[str] = []
            along = _Approach(_along_approach(arm, q, target, offset, setting, mine))
            slots.append(_Slot(q, offset, target, pad.edge_half_length(R), mine, along))
            log.append(mine)
    return slots, log


def _flat(log: list[str | list[str]]) -> list[str]:
    """The reasons of a rejection log (:func:`_slots`) in their order."""
    return [r for entry in log for r in ([entry] if isinstance(entry, str) else entry)]


def _along_approach(arm: Arm, q: np.ndarray, target: np.ndarray, offset: np.ndarray, setting: _Setting,
                    reasons: list[str]) -> Candidate | None:
    """The candidate at ``q`` whose pad translates along v_M+ (module :mod:`impactctl.skills.box_impact`)
    fast enough that pad and face leave the sticking impact with v_M+, its post-impact leg and run-up not
    judged yet (:func:`_judged`); None (the reason appended) when the pad would slide on the face, the
    impulse lifts the pivot or the joint velocity is out of reach."""
    pred, M, u = setting.pred, setting.pred.impact_point, setting.pred.push_direction
    mobility = np.linalg.inv(contact_inertia(arm, q, offset))
    beta = float(np.arctan2(pred.depth, pred.impact_height))  # the elevation of v_M+ above the push
    d = np.cos(beta) * u + np.sin(beta) * np.array([0.0, 0.0, 1.0])
    sol = solve_impact(mobility, setting.lever, pred.inertia_pivot, d, u, setting.mu)
    if sol is None or not sol.sticking:
        reasons.append(f"eq. 20: approaching at {np.degrees(beta):.0f}° above the push the pad would slide on "
                       f"the face (its impulse leaves the cone of μ_pad = {setting.mu:.2f})")
        return None
    scale = pred.omega_plus / sol.omega
    v, J = scale * d, scale * sol.impulse
    if _pivot_lifts(pred, setting.spec.mass, J):
        reasons.append(f"approaching at {np.degrees(beta):.0f}° the pad's impulse lifts the pivot off the table "
                       "(eq. 14)")
        return None
    qd, why = tool_point_velocity(arm, q, v)
    if qd is None:
        reasons.append(f"|v_tool| = {np.linalg.norm(v):.3f} m/s at {np.degrees(beta):.0f}°: {why}")
        return None
    return Candidate(JointState(q, qd), target, M.copy(), v, J,
                     float(np.linalg.norm(v) / np.linalg.norm(pred.impact_velocity)), sol.sticking)


def _general_approach(arm: Arm, slot: _Slot, setting: _Setting) -> Candidate | None:
    """The candidate at the slot's configuration whose pre-impact pad velocity is the least joint-speed one
    of every sticking approach (:func:`impactctl.skills.box_approach.sticking_approach`, the tool's turn
    bounded per axis or, ``setting.full_turn``, in norm), its post-impact leg and run-up not judged yet
    (:func:`_judged`); None (the reason appended to the slot's) when none."""
    if setting.no_impulse:  # the linear program would be infeasible: its conditions on J alone are
        slot.reasons.append(no_impulse_reason(setting.problem))
        return None
    sol = sticking_approach(arm, slot.q, slot.offset, setting.problem, setting.a_brake, setting.full_turn,
                            slot.half_edge)
    if isinstance(sol, str):
        slot.reasons.append(sol)
        return None
    pred, v = setting.pred, sol.pad_velocity
    return Candidate(JointState(slot.q, sol.qd), slot.target, pred.impact_point.copy(), v, sol.impulse,
                     float(np.linalg.norm(v) / np.linalg.norm(pred.impact_velocity)), True)


def sticking_problem(pred: BoxingPrediction, spec: ObjectSpec, lever: np.ndarray, mu: float) -> StickingProblem:
    """The impact's requirements for :func:`sticking_approach`: ω⁺ about ê with the lever ``lever``, μ_pad
    ``mu``, the pivot kept on the table (eq. 14: J_z ≤ m v_G+,z + m g Δt_c) and not sliding on it."""
    momentum = spec.mass * _com_velocity(pred)
    return StickingProblem(lever, pred.inertia_pivot, pred.omega_plus, pred.push_direction, pred.axis, mu,
                           float(momentum[2] + spec.mass * GRAVITY * CONTACT_S), momentum, spec.friction)


def _com_velocity(pred: BoxingPrediction) -> np.ndarray:
    """v_G+ = ω+ ê × OG [m/s] (world)."""
    u = pred.push_direction
    rG = -pred.d1 * np.cos(pred.alpha1) * u + pred.d1 * np.sin(pred.alpha1) * np.array([0.0, 0.0, 1.0])
    return np.asarray(pred.omega_plus * np.cross(pred.axis, rG))


def pivot_slides(pred: BoxingPrediction, spec: ObjectSpec, J: np.ndarray) -> bool:
    """Whether the table's impulse at the pivot R = m v_G+ − J needs more than the table's friction:
    |R_h| > μ (R_z + m g Δt_c) (eq. 14's |f_t| ≤ μ₀ f_n; measured: such impacts lose 7-22 % of ω+)."""
    R = spec.mass * _com_velocity(pred) - np.asarray(J, float)
    return bool(np.hypot(R[0], R[1]) > spec.friction * (R[2] + spec.mass * GRAVITY * CONTACT_S))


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
