"""The ``grab`` skill (paper sec. V): two arms hit a parcel on opposite faces at the same instant and hold it.

* Contacts: the centres of the two faces normal to the chosen object axis (``x``/``y``, or ``auto``: the
  axis most aligned with the line between the two arm bases) — symmetric about the CoM, so the parcel is
  balanced when lifted. Each arm takes the face nearer to its base.
* Tools: the tool z-axis is the inward face normal; the impact twist is [v_imp n; 0].
* Synchronisation: both arms are in *one* 14-DoF via-point, so the planner makes them arrive together
  (planned arrival-time difference 0).
* Impact-velocity bound (momentum conservation): if one arm arrives first by up to Δt (the arrival
  tolerance), it pushes the parcel alone. With the arm's effective mass along the normal
  m_eff = 1 / (nᵀ J_v M⁻¹ J_vᵀ n) and the restitution e, the parcel leaves at v_o = (1+e) m_eff v / (m_eff + m);
  it must move less than the slip tolerance before the other pad arrives: v_o Δt <= δ. The requested
  impact velocity is clamped to that bound (with a warning in the prediction).
* Hold: the pads' friction must carry the parcel during the lift: 2 μ F_squeeze >= m (g + a_lift), with the
  safety factor ``HOLD_SAFETY``. A step that leaves ``squeeze_force`` out gets the force that holds its parcel
  (:func:`squeeze_force_for`): F = max(``DEFAULT_SQUEEZE_N``, ``HOLD_SAFETY`` m (g + a) / (2 μ)) rounded up
  to 0.5 N, refused only when even the pads' strongest squeeze (``MAX_SQUEEZE_N``) cannot hold it, or
  when at every contact candidate the squeeze's joint torques Jᵀ F n at the contact exceed the arms' torque
  budget or the lift's exceed their limits (:mod:`impactctl.skills.grab_lift`).
* Then lift by ``lift_height``: the second via-point (event ``lift``); the leg to it is a dual-arm carry in
  the object's task space (:mod:`impactctl.skills.cooperative`), its goal in ``SkillPlan.carry_targets``.
"""

from __future__ import annotations

import itertools
import math
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from impactctl.errors import InfeasibleSkill, UnreachableTarget
from impactctl.planning.torque import TORQUE_FRACTION
from impactctl.skills import grab_outcome
from impactctl.skills.base import ObjectState, Skill, SkillContext, SkillPlan, StepIssue, StepModel, ViaPoint
from impactctl.skills.cooperative import CarryLimits, ObjectTarget
from impactctl.skills.geometry import box_faces, inverse, matrix_to_se3, tool_orientations, transform, unit
from impactctl.skills.grab_impact import (
    ARRIVAL_TOLERANCE_S,
    SLIP_TOLERANCE_M,
    effective_mass,
    impact_prediction,
    object_velocity,
    velocity_cap,
)
from impactctl.skills.grab_lift import LiftChecks, PadLoad
from impactctl.skills.grab_mirror import MAX_MIRRORED, mirror_images, mirrored_pairs
from impactctl.skills.grab_outcome import TRACKING_TOLERANCE_RAD
from impactctl.skills.grip import HOLD_SAFETY
from impactctl.skills.lifecycle import Monitor, MonitorContext, Outcome, TrackingStats, Verdict
from impactctl.skills.payloads import ContactData
from impactctl.skills.steps import GrabStep
from impactctl.spatial import GRAVITY
from impactctl.types import JointState

if TYPE_CHECKING:
    from impactctl.plan_types import StepRecord
    from impactctl.taskfile import TaskFile

#: Squeeze force [N] of a step without ``squeeze_force`` whose parcel that holds (light parcels).
DEFAULT_SQUEEZE_N = 20.0
#: The pads' strongest squeeze [N] (the upper bound of ``squeeze_force``).
MAX_SQUEEZE_N = 80.0
#: A chosen squeeze force is rounded up to a multiple of this [N].
SQUEEZE_STEP_N = 0.5
#: The impact speed is planned this fraction under the momentum bound, so that the tracked speed (within
#: 0.05 % of the plan at the contact in tasks/*.yaml) stays under it too; the run judges it.
IMPACT_SPEED_MARGIN = 0.01
#: Pads stay this far [m] below the top edge of their faces when contacts are raised to clear the support.
PAD_EDGE_MARGIN_M = 0.02
#: Raised contact heights tried per face (evenly up to the highest one) when the centres' states collide.
RAISED_HEIGHTS = 3


def contact_heights(T_world_obj: ArrayLike, size: ArrayLike, k: int) -> list[float]:
    """Vertical offsets [m] of the two contact points from the face centres that are tried, in order: 0 (the
    centres), then up to ``RAISED_HEIGHTS`` heights evenly up to ``PAD_EDGE_MARGIN_M`` below the faces' top
    edge (a low parcel: the links clear what it stands on). Raising both pads alike keeps them symmetric about
    the CoM's vertical; the parcel hangs below the line between them (stable)."""
    R = np.asarray(T_world_obj, float)[:3, :3]
    half = 0.5 * np.asarray(size, float)
    # vertical half-extent of a face normal to object axis k (the other two axes span it)
    reach = sum(abs(R[2, j]) * half[j] for j in range(3) if j != k)
    top = reach - PAD_EDGE_MARGIN_M
    if top <= 1e-3:
        return [0.0]
    return [0.0, *[float(top * (i + 1) / RAISED_HEIGHTS) for i in range(RAISED_HEIGHTS)]]


def grab_axis(R_world_obj: ArrayLike, base0: ArrayLike, base1: ArrayLike, axis: str) -> int:
    """Object axis index whose two faces are contacted (``auto``: most aligned with the bases' line, horizontally)."""
    if axis in ("x", "y"):
        return "xy".index(axis)
    d = np.asarray(base1, float) - np.asarray(base0, float)
    d[2] = 0.0
    d = unit(d, "line between the arm bases")
    return int(np.argmax([abs(float(np.asarray(R_world_obj)[:, k] @ d)) for k in range(3)]))


def contact_faces(T_world_obj: ArrayLike, size: ArrayLike, k: int, base0: ArrayLike, base1: ArrayLike
                  ) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """((point, inward normal) for arm 0, (point, inward normal) for arm 1): each arm takes its nearer face."""
    faces = [f for f in box_faces(T_world_obj, size) if f.axis == k]
    plus, minus = (faces[0], faces[1]) if faces[0].sign > 0 else (faces[1], faces[0])
    b0, b1 = np.asarray(base0, float), np.asarray(base1, float)
    straight = np.linalg.norm(plus.centre - b0) + np.linalg.norm(minus.centre - b1)
    crossed = np.linalg.norm(minus.centre - b0) + np.linalg.norm(plus.centre - b1)
    f0, f1 = (plus, minus) if straight <= crossed else (minus, plus)
    return (f0.centre, -f0.normal), (f1.centre, -f1.normal)


def hold_force(mass: float, friction: float) -> float:
    """Smallest squeeze force [N] per pad whose friction holds ``mass`` [kg] carried at the carry's largest
    acceleration a with the safety margin: 2 μ F = ``HOLD_SAFETY`` m (g + a); inf without friction."""
    need = HOLD_SAFETY * mass * (GRAVITY + CarryLimits().a_lin)
    return need / (2.0 * friction) if friction > 0 else math.inf


def squeeze_force_for(step: GrabStep, mass: float, friction: float) -> float:
    """The squeeze force [N] of a grab: the step's ``squeeze_force`` when given, else the force that holds
    the parcel, max(``DEFAULT_SQUEEZE_N``, :func:`hold_force`) rounded up to ``SQUEEZE_STEP_N`` (it may
    exceed ``MAX_SQUEEZE_N``: then no force holds it, and :meth:`GrabSkill.check` says so)."""
    if step.squeeze_force is not None:
        return float(step.squeeze_force)
    need = hold_force(mass, friction)
    if not math.isfinite(need):
        return need
    return max(DEFAULT_SQUEEZE_N, SQUEEZE_STEP_N * math.ceil(need / SQUEEZE_STEP_N - 1e-9))


class GrabSkill(Skill[GrabStep]):
    name = "grab"
    summary = "two arms hit a parcel on opposite faces at the same instant and hold it (paper sec. V)"
    Step = GrabStep
    outcome_fields = grab_outcome.FIELDS

    def check(self, step: GrabStep, task: TaskFile) -> list[StepIssue]:
        spec = task.objects.get(step.object)
        if spec is None:
            return []
        a = CarryLimits().a_lin  # friction of both pads holds the weight and the carry's acceleration
        need = HOLD_SAFETY * spec.mass * (GRAVITY + a)
        force = hold_force(spec.mass, spec.friction)
        if step.squeeze_force is None:  # chosen by the skill: only a parcel no force holds is refused
            if force <= MAX_SQUEEZE_N:
                return []
            return [StepIssue("squeeze_force", f"no squeeze force holds {spec.mass} kg with friction "
                                               f"{spec.friction} carried at up to {a} m/s^2 with a safety margin "
                                               f"of {HOLD_SAFETY}: it needs {force:.1f} N per pad (2 μ F >= "
                                               f"{HOLD_SAFETY} m (g + a) = {need:.2f} N), the pads squeeze "
                                               f"{MAX_SQUEEZE_N:.0f} N at most: a lighter parcel or pads with "
                                               "more friction")]
        if 2.0 * spec.friction * step.squeeze_force < need:
            fix = (f"set squeeze_force >= {force:.1f} N (or leave it out: the grab chooses one)"
                   if force <= MAX_SQUEEZE_N else
                   f"the pads cannot squeeze that hard ({MAX_SQUEEZE_N:.0f} N at most): a lighter parcel or "
                   "more friction")
            return [StepIssue("squeeze_force", f"2 μ F = {2 * spec.friction * step.squeeze_force:.2f} N cannot "
                                               f"hold {spec.mass} kg carried at up to {a} m/s^2 with a safety "
                                               f"margin of {HOLD_SAFETY} (needs 2 μ F >= {HOLD_SAFETY} m (g + a) = "
                                               f"{need:.2f} N): {fix}")]
        return []

    def plan(self, step: GrabStep, ctx: SkillContext) -> SkillPlan:
        a0, a1 = step.robots
        A0, A1 = ctx.cell.arms[a0], ctx.cell.arms[a1]
        obj = ctx.world.objects[step.object]
        if obj.held_by:
            raise InfeasibleSkill(f"{step.object} is already held by {list(obj.held_by)}", condition="resting")
        spec = ctx.task.objects[step.object]
        for issue in self.check(step, ctx.task):
            raise InfeasibleSkill(issue.message, condition="hold (friction)")
        T_obj = obj.pose.as_matrix()
        size = np.asarray(spec.size, float)
        k = grab_axis(T_obj[:3, :3], A0.base.translation, A1.base.translation, step.axis)
        (centre0, n0), (centre1, n1) = contact_faces(T_obj, size, k, A0.base.translation, A1.base.translation)
        checker = ctx.checker() if ctx.checker is not None else None
        collisions: list[str] = []
        for dz in contact_heights(T_obj, size, k):  # the face centres first, then higher up the faces
            p0, p1 = centre0 + np.array([0.0, 0.0, dz]), centre1 + np.array([0.0, 0.0, dz])
            found = self._contacts(step, ctx, spec, (p0, n0), (p1, n1), checker, collisions)
            if found is not None:
                break
        else:
            raise InfeasibleSkill(f"every contact state of {a0} and {a1} on {step.object} collides: "
                                  f"{collisions[0]} (faces at {np.round(centre0, 3).tolist()} and "
                                  f"{np.round(centre1, 3).tolist()}, contacts tried up to "
                                  f"{max(contact_heights(T_obj, size, k)):.3f} m above the face centres)",
                                  condition="contact clearance",
                                  hint="a taller parcel, or the parcel on a support narrower than it between the "
                                       "pads (the links must clear what it stands on)")
        pairs, contact, tw0, tw1, v, cap, m_eff, warnings = found
        # Lift: the object raised by lift_height, each tool at its grasp pose, at rest. The leg is a carry in the
        # object's task space, judged from a contact candidate when someone asks (skills/grab_lift.py: the lift, the
        # squeeze's and the lift's torques): here in ranking order up to the first the step can go on from, by the
        # planner for the candidate its contact leg reaches.
        T_lift = T_obj.copy()
        T_lift[2, 3] += step.lift_height
        grasps_of = [{a0: inverse(transform(c0[2], p0)) @ T_obj, a1: inverse(transform(c1[2], p1)) @ T_obj}
                     for c0, c1 in pairs]
        force = squeeze_force_for(step, spec.mass, spec.friction)
        load = PadLoad(spec.mass, np.asarray(spec.principal_inertia(), float), size, force, (n0, n1))
        lifts = LiftChecks(ctx.cell, (a0, a1), grasps_of, contact, T_obj, T_lift, ctx.rng, load)
        first = self._first_lift(step, lifts, force, T_lift)
        lifted = lifts.lift(first).state
        assert lifted is not None  # _first_lift returns a candidate that lifts
        grasps = grasps_of[first]
        zero = np.zeros(6)
        up = T_lift[:3, 3] - T_obj[:3, 3]
        squeeze = ContactData(squeeze_force=force, normals={a0: n0, a1: n1},
                              contact_points={a0: p0, a1: p1})
        gains = ctx.task.controller
        # the impact transient of the contact state the planner picks: its joints' velocity jump and settle time
        impacts = tuple(impact_prediction((A0, A1), cand, (n0, n1), v, spec.restitution, gains.kp, gains.kd,
                                          TRACKING_TOLERANCE_RAD) for cand in contact)
        vias = (ViaPoint((a0, a1), contact, "contact", "contact", tuple((tw0, tw1) for _ in contact),
                         tuple((p0, p1) for _ in contact), event_data=squeeze, candidate_predictions=impacts,
                         goal_checks=lifts.checks()),
                ViaPoint((a0, a1), (lifted,), "lift", "lift", ((zero, zero),), ((p0 + up, p1 + up),)))
        v_o = max(object_velocity(m, spec.mass, spec.restitution, v) for m in m_eff)
        prediction = {"predicted_impact_velocities_m_s": [v, v], "predicted_arrival_time_difference_s": 0.0,
                      "lift_height": step.lift_height, "requested_impact_velocity_m_s": float(step.impact_velocity),
                      "impact_velocity_cap_m_s": cap, "effective_masses_kg": m_eff,
                      "object_velocity_if_one_arm_first_m_s": v_o,
                      "contact_height_above_centre_m": float(p0[2] - centre0[2]), "squeeze_force_n": force,
                      "squeeze_force_chosen": step.squeeze_force is None}
        data = {"object": step.object, "contact_points": [p0, p1], "normals": [n0, n1],
                "squeeze_force": force, "tool_T_object": grasps,
                "arrival_tolerance_s": ARRIVAL_TOLERANCE_S, "slip_tolerance_m": SLIP_TOLERANCE_M,
                "tracking_tolerance_rad": TRACKING_TOLERANCE_RAD}
        # Held from the contact on; the pose is the one at contact (the sequencer re-derives the grasp after
        # the squeeze from it); the lifted pose is the carry target.
        held = ObjectState(step.object, obj.pose, held_by=(a0, a1), tool_T_object=grasps, resting=False,
                           squeeze_force=force)
        return SkillPlan(vias, {a0: None, a1: None}, prediction, {step.object: held}, data,
                         warnings=tuple(warnings), carry_targets=(ObjectTarget(T_lift, np.zeros(6)),))

    @staticmethod
    def _first_lift(step: GrabStep, lifts: LiftChecks, force: float, T_lift: np.ndarray) -> int:
        """The best-ranked contact candidate the step can go on from (:meth:`LiftChecks.choice`: the arms lift the
        parcel, the squeeze's static torques fit the budget at the contact state and the lift leg's the budget, or
        the limits when no candidate's lift fits the budget), judged in ranking order up to it. Refused when no
        candidate lifts, when the squeeze is over the budget at every one that does, or else when every lift it
        leaves asks a joint for more than its limit (naming the arm, joint and torque of the least excess)."""
        first = lifts.choice()
        if first is not None:
            return first
        judged = [lifts.lift(j) for j in range(len(lifts))]
        lifting = [v for v in judged if v.state is not None]
        if not lifting:
            failure = next(v.failure for v in judged if v.failure is not None)
            raise UnreachableTarget(f"the arms cannot lift {step.object} by {step.lift_height} m from any of "
                                    f"{len(judged)} grasp candidates: {failure}", closest=T_lift[:3, 3].tolist(),
                                    hint="lower lift_height or place the parcel where both arms have room")
        held = [v.lift_limit for v in lifting if v.squeeze is None]
        if not held:
            squeeze = min((v.squeeze for v in lifting if v.squeeze is not None), key=lambda e: e.ratio)
            raise InfeasibleSkill(f"squeezing {step.object} with {force:.1f} N per pad needs "
                                  f"{squeeze.torque_nm:.0f} N m at {squeeze.joint} of {squeeze.arm}, over its budget "
                                  f"({TORQUE_FRACTION:.0%} of the limit) at every contact state",
                                  condition="squeeze torque", field="squeeze_force",
                                  hint="a smaller squeeze_force (with more friction), or the parcel nearer the arms")
        lift = min((e for e in held if e is not None), key=lambda e: e.ratio)
        raise InfeasibleSkill(f"lifting {step.object} by {step.lift_height} m squeezed with "
                              f"{force:.1f} N per pad needs {lift.torque_nm:.1f} N m at {lift.joint} "
                              f"of {lift.arm}, over its limit of {lift.allowed_nm:.1f} N m, from every contact state "
                              "whose squeeze fits the budget (the lift leg carried slower where that helps)",
                              condition="lift torque", field="squeeze_force",
                              hint="a lighter parcel (objects.<name>.mass), a smaller squeeze_force (with more "
                                   "friction), a lower lift_height, or the parcel nearer the arms")

    def _contacts(self, step: GrabStep, ctx: SkillContext, spec: Any, face0: tuple[np.ndarray, np.ndarray],
                  face1: tuple[np.ndarray, np.ndarray], checker: Any, collisions: list[str]) -> Any:
        """Contact-state candidates for pads at the two face points (IK, impact speed within the bounds,
        collision-free in the planner's world), or None (the first collision found is added to
        ``collisions``). Returns (pairs, contact states, twists, speed, cap, effective masses, warnings)."""
        a0, a1 = step.robots
        A0, A1 = ctx.cell.arms[a0], ctx.cell.arms[a1]
        (p0, n0), (p1, n1) = face0, face1
        n_max = ctx.task.planner.ik_solutions
        per_arm: list[list[tuple[np.ndarray, np.ndarray]]] = []
        for name, A, p, n in ((a0, A0, p0, n0), (a1, A1, p1, n1)):
            q_now = ctx.world.robots[name].q
            sols = mirror_images(ctx.cell, a0, a1, per_arm[0], p1, n1) if per_arm else []
            for R in (tool_orientations(n, [0.0, 0.0, -1.0], 4) if not sols else ()):
                sols += [(q, R) for q in A.ik(matrix_to_se3(transform(R, p)), ctx.rng, n_solutions=4, q_seed=q_now)]
            if not sols:
                raise UnreachableTarget(f"arm {name} cannot reach the face of {step.object} at "
                                        f"{np.round(p, 3).tolist()} with the tool along {np.round(n, 3).tolist()}",
                                        closest=p.tolist(), hint="place the parcel between the arms, within reach")
            # Prefer the grasps with the most room on every joint: the lift and a toss's run-up move the
            # arms on from there, and a grasp next to a wrist limit cannot follow the parcel.
            lim = A.limits

            def key(sol: tuple[np.ndarray, np.ndarray], lim: Any = lim) -> float:
                """The smallest joint-limit margin, relative to each joint's half range (negated)."""
                half = 0.5 * (lim.q_max - lim.q_min)
                return -float(np.min(np.minimum(sol[0] - lim.q_min, lim.q_max - sol[0]) / half))
            sols.sort(key=key)
            per_arm.append(sols[:n_max])
        m_eff = [max(effective_mass(A, q, n) for q, _ in sols)
                 for A, n, sols in ((A0, n0, per_arm[0]), (A1, n1, per_arm[1]))]
        cap = min(velocity_cap(m, spec.mass, spec.restitution) for m in m_eff)
        v = float(step.impact_velocity)
        warnings = []
        if v > (1.0 - IMPACT_SPEED_MARGIN) * cap:
            warnings.append(f"impact_velocity {v:.3f} m/s clamped to {(1.0 - IMPACT_SPEED_MARGIN) * cap:.3f} m/s "
                            f"({100 * IMPACT_SPEED_MARGIN:.0f} % under the bound {cap:.3f} m/s): an arm arriving "
                            f"{ARRIVAL_TOLERANCE_S * 1e3:.0f} ms early would push the parcel more than "
                            f"{SLIP_TOLERANCE_M * 1e3:.0f} mm (momentum conservation, m_eff = "
                            f"{max(m_eff):.2f} kg)")
            v = (1.0 - IMPACT_SPEED_MARGIN) * cap
        tw0 = np.concatenate([v * n0, np.zeros(3)])
        tw1 = np.concatenate([v * n1, np.zeros(3)])
        vel = []
        for A, tw, sols in ((A0, tw0, per_arm[0]), (A1, tw1, per_arm[1])):
            ok = []
            for q, R in sols:
                s = A.joint_velocity_for_twist(q, tw)
                if s.achievable:
                    ok.append((q, s.qd, R))
            vel.append(ok)
        if not vel[0] or not vel[1]:
            bad = a0 if not vel[0] else a1
            raise UnreachableTarget(f"arm {bad} cannot reach the contact on {step.object} with {v:.3f} m/s along "
                                    "the face normal within its joint velocity limits",
                                    closest=(p0 if bad == a0 else p1).tolist())
        q_ref = np.concatenate([ctx.world.robots[a0].q, ctx.world.robots[a1].q])
        ranked = sorted(itertools.product(vel[0], vel[1]),
                        key=lambda c: float(np.linalg.norm(np.concatenate([c[0][0], c[1][0]]) - q_ref)))
        mirrored = mirrored_pairs(ctx.cell, a0, a1, vel[0], p1, n1, tw1)
        pairs = mirrored[:MAX_MIRRORED] or ranked[:n_max]
        if checker is not None:  # the contact states must be free in the planner's world (the table!)
            # is_valid (broad phase) answers as first_collision (every pair) does; the full search only names
            # the first collision for the message
            if not any(checker.is_valid(np.concatenate([c[0][0], c[1][0]])) for c in pairs):
                hit = checker.first_collision(np.concatenate([pairs[0][0][0], pairs[0][1][0]])) if pairs else None
                if hit is not None:
                    collisions.append(hit)
                # none of the best is free: the free ones among all
                pairs = [c for c in (mirrored or ranked) if checker.is_valid(np.concatenate([c[0][0], c[1][0]]))]
                pairs = pairs[:MAX_MIRRORED] if mirrored else pairs[:n_max]
        if not pairs:
            return None
        contact = tuple(JointState(np.concatenate([c0[0], c1[0]]), np.concatenate([c0[1], c1[1]])) for c0, c1 in pairs)
        return pairs, contact, tw0, tw1, v, cap, m_eff, warnings

    # ------------------------------------------------------------------ lifecycle (grab_outcome)
    def monitor(self, record: StepRecord, ctx: MonitorContext) -> Monitor | None:
        return grab_outcome.grab_monitor(record, ctx)

    def judge(self, step: StepModel, record: StepRecord, outcome: Outcome | None, tracking: TrackingStats) -> Verdict:
        return grab_outcome.judge_grab(step, record, outcome, tracking)

    def summarize(self, outcome: dict[str, Any], measured: bool) -> str:
        return grab_outcome.summarize_grab(outcome, measured)


__all__ = ["ARRIVAL_TOLERANCE_S", "DEFAULT_SQUEEZE_N", "HOLD_SAFETY", "IMPACT_SPEED_MARGIN", "MAX_SQUEEZE_N",
           "SLIP_TOLERANCE_M", "GrabSkill", "contact_faces", "contact_heights", "effective_mass", "grab_axis",
           "hold_force", "object_velocity", "squeeze_force_for", "velocity_cap"]
