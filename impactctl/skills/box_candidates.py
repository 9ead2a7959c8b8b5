"""Impact candidates of the box skill: one per (pad orientation, IK solution), with its pre-impact joint
velocity, its impulse, its post-impact leg and whether its straight run-up is clear (paper sec. VI); which
of them are worked out, in which order (:func:`box_candidates`), the approaches themselves being
:mod:`impactctl.skills.box_slots`'.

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
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from impactctl.planning.world_model import PLANNING_MARGIN, planning_checker
from impactctl.robot.collision import BoxGeometry, CollisionChecker, fixture_geometries
from impactctl.scene import ground_height
from impactctl.sim.world import PAD_FRICTION
from impactctl.skills import box_outcome
from impactctl.skills.base import SkillContext
from impactctl.skills.box_approach import StickingProblem
from impactctl.skills.box_slots import (
    Approach,
    Candidate,
    Setting,
    Slot,
    flat_reasons,
    general_approach,
    impact_slots,
    judged,
    run_up_blocked,
)
from impactctl.skills.boxing import CONTACT_S, BoxingPrediction
from impactctl.spatial import GRAVITY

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


#: IK solutions asked for per pad orientation (the arm's inertia and speed differ between them).
IK_PER_ORIENTATION = 3
#: ... and when none of them gives a candidate with a clear run-up at any push direction and height (the
#: arm's joint speed and run-up differ between IK solutions of one pose: 8 find one where 3 do not); the
#: retry also bounds the tool's turn in norm, not per axis (box_approach: full_turn).
IK_RETRY_PER_ORIENTATION = 8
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
    setting = Setting(pred, spec, r, mu, a_brake, box_outcome.FreeRotation.of(pred, spec.mass),
                       sticking_problem(pred, spec, r, mu), _parcel_checker(arm, ctx, *obstacle), separation_tol,
                       full_turn)
    q_now = ctx.world.robots[arm.name].q
    keep = ctx.task.planner.ik_solutions
    slots, log = impact_slots(arm, setting, ctx, ik_per_orientation)

    def holds(c: Candidate) -> bool:
        return c.clear_run_up and not pivot_slides(pred, spec, c.impulse)

    def clear(c: Candidate) -> bool:
        return c.clear_run_up

    # along v_M+ first where it holds the pivot (a sliding impulse cannot: judged only when none holds)
    _complete(arm, setting, [(s, s.along) for s in slots if s.along.candidate is not None
                             and not pivot_slides(pred, spec, s.along.candidate.impulse)], q_now, keep, holds)
    holding = [a.candidate for a in (s.along for s in slots) if a.judged and a.candidate and holds(a.candidate)]
    if holding:
        reasons.extend(flat_reasons(log))
        return holding
    _complete(arm, setting, [(s, s.along) for s in slots], q_now, None, holds)
    out = [s.along.candidate for s in slots if s.along.candidate is not None]
    # then the least joint-speed sticking approach (box_approach, which holds it by construction); then along
    # v_M+ with the pivot sliding; then without a clear run-up
    for s in slots:
        s.general = Approach(general_approach(arm, s, setting))
    if not _complete(arm, setting, [(s, s.general) for s in slots], q_now, keep, clear):
        _complete(arm, setting, [(s, s.general) for s in slots], q_now, None, clear)
    others = [s.general.candidate for s in slots if s.general.judged and s.general.candidate is not None
              and (s.along.candidate is None or s.general.candidate.clear_run_up)]
    reasons.extend(flat_reasons(log))
    for tier in ([c for c in others if c.clear_run_up], [c for c in out if c.clear_run_up]):
        if tier:
            return tier
    return out + others


def _complete(arm: Arm, setting: Setting, approaches: list[tuple[Slot, Approach]], q_now: np.ndarray,
              keep: int | None, accept: Callable[[Candidate], bool]) -> int:
    """Judge the ``approaches`` (of their slots) still to be judged (post-impact leg and run-up,
    :func:`impactctl.skills.box_slots.judged`) in :func:`rank` order until ``keep`` of all of them pass
    ``accept`` (None: judge all); returns how many judged ones pass. ``accept`` needs a clear run-up: until
    ``keep`` pass, a candidate's run-up is checked first and a blocked one's leg is left for a later call
    that judges all."""
    passed = sum(1 for _, a in approaches if a.judged and a.candidate is not None and accept(a.candidate))
    todo = [(s, a, a.candidate) for s, a in approaches if a.candidate is not None and not a.judged]
    for slot, approach, candidate in sorted(todo, key=lambda t: rank(t[2], q_now)):
        if keep is not None and passed >= keep:
            break
        if approach.run_up is None:
            approach.run_up = run_up_blocked(arm, candidate.state, setting.a_brake, setting.with_parcel)
        if keep is not None and approach.run_up:
            continue  # it cannot pass: its leg only matters if none does
        approach.candidate = judged(arm, candidate, slot.offset, setting, slot.reasons, approach.run_up)
        approach.judged = True
        passed += approach.candidate is not None and accept(approach.candidate)
    return passed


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
