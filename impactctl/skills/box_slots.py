"""The impact states of one (push direction, impact height) of the box skill and their approaches (paper
sec. VI): per collision-free (pad orientation, IK solution) the translation along v_M+ fast enough (its own
arm inertia Λ_C at the pad's edge) that pad and face leave the plastic, sticking impact with v_M+
(:mod:`impactctl.skills.box_impact`), and the least joint-speed sticking approach
(:mod:`impactctl.skills.box_approach`); each made a candidate by judging its post-impact leg
(:mod:`impactctl.skills.box_separation`) and its straight run-up. :mod:`impactctl.skills.box_candidates`
decides which are needed, in which order.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cached_property, partial
from typing import TYPE_CHECKING

import numpy as np

from impactctl.planning.braking import braking_trajectory
from impactctl.robot.collision import CollisionChecker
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

__all__ = ["RUN_UP_SAMPLES", "TOP_CLEARANCE_M", "Approach", "Candidate", "Setting", "Slot", "along_approach",
           "flat_reasons", "general_approach", "impact_slots", "judged", "run_up_blocked", "tool_point_velocity"]


def tool_point_velocity(arm: Arm, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray | None, str]:
    """A joint velocity within the limits giving the tool the twist [v; 0] at ``q`` (the translation along
    v_M+, the approach tried first; :mod:`impactctl.skills.box_approach` lets the pad turn); (None, why)."""
    sol = arm.joint_velocity_for_twist(q, np.concatenate([v, np.zeros(3)]))
    return (sol.qd, "") if sol.achievable else (None, sol.message)


#: The pad's lowest edge (where the impulse acts) stays this far below the parcel's top edge [m]; the rest
#: of the pad may reach above it: the face turns away from the pad about the far pivot, its top edge the
#: fastest (ω⁺ (h û + x_M ẑ) against the contact's ω⁺ (l û + x_M ẑ)), so nothing above M touches again.
TOP_CLEARANCE_M = 0.003
#: Configurations checked along the run-up.
RUN_UP_SAMPLES = 8


@dataclass(frozen=True)
class Candidate:
    """One impact state: joint state, the tool point's target [m], the impulse's point of application on
    the pad's lowest edge [m], the pad's velocity there before the impact [m/s] (the tool point's too when
    the pad does not turn) and the impulse on the parcel [N s] (world), the ratio of that speed to |v_M+|,
    whether the pad sticks, why the straight run-up into it is blocked ("" when clear,
    :func:`run_up_blocked`) and its post-impact leg."""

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
class Setting:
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
class Approach:
    """One approach into a slot's impact state: the candidate (None: none, or refused when judged), whether
    its post-impact leg has been judged (:func:`judged`) and why its run-up is blocked ("" clear, None not
    checked yet: :func:`run_up_blocked`)."""

    candidate: Candidate | None
    judged: bool = False
    run_up: str | None = None


@dataclass
class Slot:
    """One collision-free (pad orientation, IK solution) and what is known of it so far: the configuration,
    the pad edge's offset from the tool point [m], the tool point's target [m], the edge's half length [m],
    this slot's reasons of rejection in the order they arose, the approach along v_M+ and the sticking
    approach (solved only when no slot's approach along v_M+ holds the pivot)."""

    q: np.ndarray
    offset: np.ndarray
    target: np.ndarray
    half_edge: float
    reasons: list[str]
    along: Approach
    general: Approach = field(default_factory=lambda: Approach(None, True))


def judged(arm: Arm, cand: Candidate, offset: np.ndarray, setting: Setting, reasons: list[str], run_up: str
            ) -> Candidate | None:
    """``cand`` with its post-impact leg and the verdict on its run-up ``run_up`` (:func:`run_up_blocked`),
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


def impact_slots(arm: Arm, setting: Setting, ctx: SkillContext, ik_per_orientation: int
           ) -> tuple[list[Slot], list[str | list[str]]]:
    """The collision-free (pad orientation, IK solution) pairs with their approach along v_M+ (not judged
    yet: :func:`along_approach`), and the log of rejections in the order they arose: a reason before IK or
    of a colliding configuration, or a pair's own list (which its judging and sticking approach extend)."""
    pred, M = setting.pred, setting.pred.impact_point
    top = float(pred.pivot[2] + pred.height)
    pad = pad_face(arm)
    q_now = ctx.world.robots[arm.name].q
    fixtures = ctx.checker() if ctx.checker is not None else None
    slots: list[Slot] = []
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
            along = Approach(along_approach(arm, q, target, offset, setting, mine))
            slots.append(Slot(q, offset, target, pad.edge_half_length(R), mine, along))
            log.append(mine)
    return slots, log


def flat_reasons(log: list[str | list[str]]) -> list[str]:
    """The reasons of a rejection log (:func:`impact_slots`) in their order."""
    return [r for entry in log for r in ([entry] if isinstance(entry, str) else entry)]


def along_approach(arm: Arm, q: np.ndarray, target: np.ndarray, offset: np.ndarray, setting: Setting,
                    reasons: list[str]) -> Candidate | None:
    """The candidate at ``q`` whose pad translates along v_M+ (module :mod:`impactctl.skills.box_impact`)
    fast enough that pad and face leave the sticking impact with v_M+, its post-impact leg and run-up not
    judged yet (:func:`judged`); None (the reason appended) when the pad would slide on the face, the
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


def general_approach(arm: Arm, slot: Slot, setting: Setting) -> Candidate | None:
    """The candidate at the slot's configuration whose pre-impact pad velocity is the least joint-speed one
    of every sticking approach (:func:`impactctl.skills.box_approach.sticking_approach`, the tool's turn
    bounded per axis or, ``setting.full_turn``, in norm), its post-impact leg and run-up not judged yet
    (:func:`judged`); None (the reason appended to the slot's) when none."""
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


def run_up_blocked(arm: Arm, state: JointState, a_max: np.ndarray, checker: CollisionChecker) -> str:
    """Why the straight run-up into the impact state is blocked ("" when it is clear): every joint
    accelerating from rest at ``a_max`` to arrive at ``state`` (the braking leg from (q, −q̇) played
    backwards, what the planner's minimum-time steering does), checked against the world with the parcel an
    obstacle, its struck face recessed (:func:`impactctl.skills.box_candidates.approach_obstacle`); the
    run-up's start inside the joint limits."""
    back = braking_trajectory(JointState(state.q, -state.qd), a_max)
    if not arm.within_limits(back.end_state.q):
        return "the run-up into the impact would start outside the joint limits"
    times = np.linspace(0.0, back.duration, RUN_UP_SAMPLES)
    for t, q in zip(times, back.at_time(times)[0], strict=True):  # every sample at once: the same values
        if not checker.is_valid(q):
            return (f"the run-up into the impact passes through {checker.first_collision(q)} "
                    f"({1e3 * t:.0f} ms before it)")
    return ""
