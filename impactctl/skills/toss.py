"""The `toss` skill (paper sec. IV): throw a held object so that its CoM lands at a target.

The release state (the via-point: joint position **and** velocity) solves eq. 12 (:mod:`toss_nlp`) from
several initial guesses: the arm's current state, its home, random configurations from ``ctx.rng`` and
the instance's previous solutions, each "aimed" (a joint velocity that throws the CoM along the slowest
ballistic arc to the target). Each guess is solved twice: the weighted problem of eq. 12, then — when it
lands within ``POLISH_RADIUS_M`` — a polish with the landing position as an equality, so the weighted
sum never trades millimetres of landing position for landing velocity. Every result is re-checked with
the arm's numeric (Pinocchio) kinematics and the numpy ballistics; the distinct ones landing within
``GOOD_TOL_M`` become the via-point's candidates, best (lowest objective) first. When none does, the
target is outside the tossing workspace and :class:`UnreachableTarget` names the best landing point.

Two arms (``robots: [a, b]``) hold the object rigidly and release it at one instant: the NLP runs over
the stacked 14-DoF state with the second arm's grasp as equality constraints.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from impactctl import scene
from impactctl.errors import InfeasibleSkill, UnreachableTarget
from impactctl.planning.braking import BRAKE_FRACTION
from impactctl.scene import placement_problems
from impactctl.skills import toss_nlp, toss_outcome
from impactctl.skills.ballistics import G, Landing, ballistic_state, landing, landing_time, rigid_body_orientation
from impactctl.skills.base import ObjectState, Pose, Skill, SkillContext, SkillPlan, StepIssue, StepModel, ViaPoint
from impactctl.skills.cooperative import ObjectTarget
from impactctl.skills.lifecycle import Monitor, MonitorContext, Outcome, TrackingStats, Verdict
from impactctl.skills.steps import TossStep
from impactctl.skills.toss_clearance import ReleaseClearance
from impactctl.skills.toss_limits import (
    DEFAULT_ORIENTATION_WEIGHT,
    ORIENTATION_WARN_RAD,
    binding_limit,
    orientation_error_rad,
)
from impactctl.spatial import inverse, matrix_to_rpy, rpy_to_matrix, se3_to_matrix, skew
from impactctl.types import JointState

if TYPE_CHECKING:
    from impactctl.plan_types import StepRecord
    from impactctl.robot.model import Arm
    from impactctl.taskfile import TaskFile

GOOD_TOL_M = 1e-3  # [m] a candidate must land this close to the target (by the numpy ballistics)
POLISH_RADIUS_M = 0.05  # [m] polish (exact landing position) weighted solutions landing this close
DISTINCT_TOL = 1e-2  # [rad, rad/s] candidates closer than this (max norm over q, q̇) are the same
BOUND_TOL = 1e-6  # tolerance of the numeric re-check of the NLP's bounds
N_RANDOM_STARTS = 6
MAX_CANDIDATES = 4  # stop the multi-start once this many distinct good candidates are found
N_ARC = 50  # samples of the predicted arc (logging)
PANDA_REACH_M = 0.95  # [m] upper bound of the Panda tool point's distance from its shoulder (joint 2)
PANDA_SHOULDER_M = 0.333  # [m] shoulder height above the base
#: The default throw (no landing_velocity; docs/skills.md): tried in order until a candidate is clear —
#: descending >= 30 deg at >= 1 m/s released >= 0.2 m from the target, then steeper (over a rim), then,
#: with a warning, a flatter one.
DEFAULT_THROWS = (toss_nlp.ThrowCriterion(30.0, 1.0, 0.20), toss_nlp.ThrowCriterion(55.0, 1.5, 0.15),
                  toss_nlp.ThrowCriterion(15.0, 0.5, 0.10))


@dataclass(frozen=True)
class ReleaseCandidate:
    """One release state and its predicted flight.

    Attributes:
        state: Stacked joint state (q, q̇) of the throwing arms.
        objective: Value of eq. 12's objective at the state.
        object_pose: World pose of the object (CoM frame) at release (4x4).
        object_twist: CoM twist at release [v (m/s); w (rad/s)], world axes.
        tool_twists: Per arm, the tool twist [v; w] at release.
        tool_positions: Per arm, the tool point position [m].
        landing: Predicted landing of the CoM (eq. 9).
        landing_rotation: Predicted object orientation at landing (eq. 10).
        position_error_m: Distance between the predicted landing and the target [m].
    """

    state: JointState
    objective: float
    object_pose: np.ndarray
    object_twist: np.ndarray
    tool_twists: tuple[np.ndarray, ...]
    tool_positions: tuple[np.ndarray, ...]
    landing: Landing
    landing_rotation: np.ndarray | None  # filled in for the accepted candidates only
    position_error_m: float


def object_release_state(arms: Sequence[Arm], qs: Sequence[np.ndarray], qds: Sequence[np.ndarray],
                         tool_T_object: np.ndarray
                         ) -> tuple[np.ndarray, np.ndarray, tuple[np.ndarray, ...], tuple[np.ndarray, ...]]:
    """Object pose (4x4), CoM twist [v; w] and per-arm tool (positions, twists) at release, numerically.

    The object is rigidly held at ``tool_T_object`` of the first arm (the CoM velocity includes w x r).
    """
    positions, twists = [], []
    for arm, q, qd in zip(arms, qs, qds, strict=True):
        positions.append(arm.fk(q).translation.copy())
        twists.append(arm.twist(q, qd))
    T_tool = se3_to_matrix(arms[0].fk(qs[0]))
    T_obj = T_tool @ tool_T_object
    lever = T_obj[:3, 3] - T_tool[:3, 3]
    v, w = twists[0][:3], twists[0][3:]
    return T_obj, np.concatenate([v + np.cross(w, lever), w]), tuple(positions), tuple(twists)


def _within_bounds(nlp: toss_nlp.TossNLP, arms: Sequence[Arm], x: np.ndarray, twists: Sequence[np.ndarray]) -> bool:
    if np.any(x < nlp.lbx - BOUND_TOL) or np.any(x > nlp.ubx + BOUND_TOL):
        return False
    return all(np.linalg.norm(t[:3]) <= a.ee_v_max + BOUND_TOL and np.linalg.norm(t[3:]) <= a.ee_w_max + BOUND_TOL
               for a, t in zip(arms, twists, strict=True))


@dataclass(frozen=True)
class ReleaseSolution:
    """Result of :meth:`ReleaseSolver.solve`: the good candidates (best first), the best attempt and why
    the good-but-refused ones were refused (by ``accept``)."""

    candidates: tuple[ReleaseCandidate, ...]
    best_attempt: ReleaseCandidate | None  # lowest landing error, good or not (for "closest")
    refusals: tuple[str, ...] = ()


class ReleaseSolver:
    """Multi-start eq. 12 solves for a set of arms holding one object (NLPs are cached per arm set).

    Args:
        arms: The throwing arms (1 or 2 :class:`~impactctl.robot.model.Arm`); the object pose is
            defined by the first one.
    """

    def __init__(self, arms: Iterable[Arm]) -> None:
        self.arms = tuple(arms)
        if len(self.arms) not in (1, 2):
            raise InfeasibleSkill(f"toss uses one or two arms, got {len(self.arms)}")
        self.key = toss_nlp.register_arms(self.arms)
        self.previous: list[np.ndarray] = []  # earlier solutions (initial guesses of later solves)

    def nlp(self, with_orientation: bool) -> toss_nlp.TossNLP:
        return toss_nlp.cached_nlp(self.key, with_orientation)

    # ------------------------------------------------------------------ initial guesses
    def _aim(self, qs: list[np.ndarray], tool_T_object: np.ndarray, target: npt.ArrayLike,
             grasp2: np.ndarray | None) -> np.ndarray:
        """Joint velocities throwing the CoM from configuration(s) ``qs`` along the slowest arc to ``target``."""
        a1 = self.arms[0]
        T_tool = se3_to_matrix(a1.fk(qs[0]))
        T_obj = T_tool @ tool_T_object
        lever = T_obj[:3, 3] - T_tool[:3, 3]
        d = np.asarray(target) - T_obj[:3, 3]
        ts = np.linspace(0.15, 1.5, 28)
        V = np.stack([d[0] / ts, d[1] / ts, (d[2] + 0.5 * G * ts**2) / ts], axis=1)
        v = V[int(np.argmin(np.linalg.norm(V, axis=1)))]
        J1 = a1.jacobian(qs[0])
        A = np.hstack([np.eye(3), skew(lever)]) @ J1  # v_obj = v_tool - r x w
        qd1 = np.linalg.lstsq(A, v, rcond=None)[0]
        qds = [qd1]
        if len(self.arms) == 2:
            tw1 = J1 @ qd1
            v_o = tw1[:3] + np.cross(tw1[3:], lever)
            p2 = (T_obj @ grasp2)[:3, 3]
            tw2 = np.concatenate([v_o + np.cross(tw1[3:], p2 - T_obj[:3, 3]), tw1[3:]])
            qds.append(np.linalg.lstsq(self.arms[1].jacobian(qs[1]), tw2, rcond=None)[0])
        scale = 1.0
        for arm, q, qd in zip(self.arms, qs, qds, strict=True):
            tw = arm.jacobian(q) @ qd
            scale = max(scale, float(np.max(np.abs(qd) / (0.85 * arm.limits.v_max))),
                        float(np.linalg.norm(tw[:3])) / (0.95 * arm.ee_v_max),
                        float(np.linalg.norm(tw[3:])) / (0.95 * arm.ee_w_max))
        return np.concatenate([np.concatenate([q, qd / scale]) for q, qd in zip(qs, qds, strict=True)])

    def mirror_offset(self, current: Sequence[np.ndarray], target: npt.ArrayLike) -> np.ndarray | None:
        """The last-joint offset when the two arms hold the parcel as mirror images of each other about
        their symmetry plane and the target lies in that plane (then the release is searched among mirrored
        states, see toss_nlp); None otherwise."""
        from impactctl.skills.mirror import PANDA_MIRROR, mirror_plane_of

        if len(self.arms) != 2:
            return None
        plane = mirror_plane_of(self.arms[0], self.arms[1])
        if plane is None or abs(plane.distance(target)) > 1e-6:
            return None
        off = np.asarray(current[1]) - PANDA_MIRROR * np.asarray(current[0])
        if np.abs(off[:-1]).max() > 1e-6:
            return None
        return np.r_[np.zeros(off.size - 1), off[-1]]

    def _carried_seeds(self, current: Sequence[np.ndarray], rng: np.random.Generator, tool_T_object: np.ndarray,
                       target: npt.ArrayLike, grasp2: np.ndarray) -> list[list[np.ndarray]]:
        """... and, first, the parcel carried (same orientation) towards the target and up: both arms'
        grasp-consistent IK near their current configurations (a natural two-arm swing)."""
        from impactctl.spatial import matrix_to_se3

        T_now = np.asarray(self.arms[0].fk(current[0]).homogeneous) @ np.asarray(tool_T_object)
        d = np.asarray(target, dtype=float)[:2] - T_now[:2, 3]
        d = d / max(float(np.linalg.norm(d)), 1e-9)
        tool1 = np.linalg.inv(np.asarray(tool_T_object))
        seeds = []
        for ahead, up in ((0.10, 0.15), (0.15, 0.25), (0.05, 0.30), (0.20, 0.10)):
            T = T_now.copy()
            T[:2, 3] += ahead * d
            T[2, 3] += up
            qs = []
            for arm, q0, T_tool in ((self.arms[0], current[0], T @ tool1), (self.arms[1], current[1], T @ grasp2)):
                sol = arm.ik(matrix_to_se3(T_tool), rng, n_solutions=1, max_restarts=3, q_seed=q0)
                if not sol:
                    break
                qs.append(sol[0])
            if len(qs) == 2:
                seeds.append(qs)
        return seeds

    def initial_guesses(self, current: list[np.ndarray], rng: np.random.Generator, tool_T_object: np.ndarray,
                        target: npt.ArrayLike, grasp2: np.ndarray | None = None,
                        n_random: int = N_RANDOM_STARTS) -> list[np.ndarray]:
        """Aimed guesses from the current state, home, random configurations, plus previous solutions."""
        seeds: list[list[np.ndarray]] = [list(current)]
        if len(self.arms) == 1:
            seeds.append([self.arms[0].home.copy()])
            lim = self.arms[0].limits
            seeds += [[rng.uniform(lim.q_min, lim.q_max)] for _ in range(n_random)]
        else:  # random configurations would break the grasp: perturb the current (consistent) one ...
            seeds += [[q + rng.normal(0.0, 0.15, q.size) for q in current] for _ in range(n_random // 2)]
            assert grasp2 is not None  # two arms: solve() passes the second arm's grasp (object_T_tool2)
            seeds = self._carried_seeds(current, rng, tool_T_object, target, grasp2) + seeds
        guesses = [self._aim(qs, tool_T_object, target, grasp2) for qs in seeds]
        return list(reversed(self.previous[-3:])) + guesses

    # ------------------------------------------------------------------ solve
    def solve(self, current: list[np.ndarray], rng: np.random.Generator, tool_T_object: np.ndarray,
              target: npt.ArrayLike, v_desired: npt.ArrayLike, weights: Sequence[float], inertia: npt.ArrayLike,
              R_desired: np.ndarray | None,
              object_T_tool2: np.ndarray | None = None, n_random: int = N_RANDOM_STARTS,
              throw: toss_nlp.ThrowCriterion | None = None,
              accept: Callable[[ReleaseCandidate], str | None] | None = None) -> ReleaseSolution:
        """Candidates of release states landing the CoM at ``target`` [m] (see the module doc).

        Args:
            current: Current configuration of each arm [rad] (a consistent grasp for two arms).
            tool_T_object: Object pose in the first arm's tool frame (4x4).
            target: Landing CoM position [m]; v_desired: desired CoM velocity at landing [m/s].
            weights: (w1, w2, w3) of eq. 12; w2 is used only when ``R_desired`` is given.
            inertia: Principal moments of the object about its CoM [kg m^2].
            R_desired: Desired landing orientation of the object, or None.
            object_T_tool2: Second arm's tool pose in the object frame (two arms only).
            throw: The default throw's criterion (no desired landing velocity), or None.
            accept: Called on every good candidate: None to keep it, else why it is refused.
        """
        with_o = R_desired is not None and weights[1] > 0
        nlp = self.nlp(with_o)
        w = np.array([weights[0], weights[1] if with_o else 0.0, weights[2]], dtype=float)
        R_current, z_current, mirror_offset = None, -np.inf, None
        if object_T_tool2 is not None:  # two arms: the object's pose now (bounds its turn and run-up)
            M = self.arms[0].fk(current[0])
            T_now = np.asarray(M.homogeneous) @ np.asarray(tool_T_object)
            R_current, z_current = T_now[:3, :3], float(T_now[2, 3])
            mirror_offset = self.mirror_offset(current, target)
        params = toss_nlp.pack_parameters(target, v_desired, w, tool_T_object, inertia,
                                          np.eye(3) if R_desired is None else R_desired, object_T_tool2,
                                          R_current, z_current, mirror_offset, throw)
        target = np.asarray(target, dtype=float)
        good: list[ReleaseCandidate] = []
        refusals: list[str] = []
        best: ReleaseCandidate | None = None
        for x0 in self.initial_guesses(current, rng, tool_T_object, target, object_T_tool2, n_random):
            res = toss_nlp.solve(nlp, x0, params, exact_position=False)
            cand = self._evaluate(nlp, res, tool_T_object, target, inertia)
            if cand is not None and 1e-4 < cand.position_error_m < POLISH_RADIUS_M:
                polished = self._evaluate(nlp, toss_nlp.solve(nlp, res.x, params, exact_position=True),
                                          tool_T_object, target, inertia)
                if polished is not None and polished.position_error_m <= cand.position_error_m:
                    cand = polished
            if cand is None:
                continue
            if best is None or cand.position_error_m < best.position_error_m:
                best = cand
            if cand.position_error_m <= GOOD_TOL_M and self._grasp_ok(cand, tool_T_object, object_T_tool2):
                x = np.concatenate([cand.state.q, cand.state.qd])
                if all(np.max(np.abs(x - np.concatenate([d.state.q, d.state.qd]))) > DISTINCT_TOL for d in good):
                    why = None if accept is None else accept(cand)
                    if why is not None:
                        refusals.append(why)
                        continue
                    rot = rigid_body_orientation(cand.object_pose[:3, :3], cand.object_twist[3:], inertia,
                                                 cand.landing.time_s, steps=100).rotation  # eq. 10
                    good.append(replace(cand, landing_rotation=rot))
                if len(good) >= MAX_CANDIDATES:
                    break
        distinct = sorted(good, key=lambda c: c.objective)
        if distinct:
            self.previous.append(_stack(distinct[0].state, len(self.arms)))
            self.previous = self.previous[-8:]
        return ReleaseSolution(tuple(distinct), best, tuple(refusals))

    def _evaluate(self, nlp: toss_nlp.TossNLP, res: toss_nlp.NLPResult, tool_T_object: np.ndarray,
                  target: np.ndarray, inertia: npt.ArrayLike) -> ReleaseCandidate | None:
        """Numeric re-check of an NLP result: None if it violates a bound or never reaches the target height."""
        x = res.x
        if not np.isfinite(x).all():
            return None
        n = self.arms[0].nq
        qs = [x[2 * n * i:2 * n * i + n] for i in range(len(self.arms))]
        qds = [x[2 * n * i + n:2 * n * (i + 1)] for i in range(len(self.arms))]
        T_obj, twist, positions, twists = object_release_state(self.arms, qs, qds, tool_T_object)
        if not _within_bounds(nlp, self.arms, x, twists):
            return None
        if landing_time(T_obj[:3, 3], twist[:3], target[2]) is None:
            return None
        land = landing(T_obj[:3, 3], twist[:3], target[2])
        state = JointState(np.concatenate(qs), np.concatenate(qds))
        return ReleaseCandidate(state, res.objective, T_obj, twist, twists, positions, land, None,
                                float(np.linalg.norm(land.position - target)))

    def _grasp_ok(self, cand: ReleaseCandidate, tool_T_object: np.ndarray, object_T_tool2: np.ndarray | None) -> bool:
        """Two arms: the second tool is where the rigid grasp puts it, moving with the object (1e-6)."""
        if len(self.arms) == 1:
            return True
        n = self.arms[1].nq
        q2, qd2 = cand.state.q[n:], cand.state.qd[n:]
        T2 = se3_to_matrix(self.arms[1].fk(q2))
        want = cand.object_pose @ object_T_tool2
        tw_want = np.concatenate([cand.object_twist[:3] + np.cross(cand.object_twist[3:], want[:3, 3]
                                                                    - cand.object_pose[:3, 3]), cand.object_twist[3:]])
        return bool(np.abs(T2 - want).max() < 1e-6 and np.abs(self.arms[1].twist(q2, qd2) - tw_want).max() < 1e-6)


def _stack(state: JointState, n_arms: int) -> np.ndarray:
    parts = []
    for q, qd in zip(np.split(state.q, n_arms), np.split(state.qd, n_arms), strict=True):
        parts += [q, qd]
    return np.concatenate(parts)


class TossSkill(Skill[TossStep]):
    """Throw a held object so that its CoM lands at ``target`` with ``landing_velocity`` (paper sec. IV).

    A TossSkill instance reuses its previous release states as initial guesses of later solves (the
    registry creates a fresh instance per step, so a plan stays reproducible for a given seed).
    """

    name = "toss"
    summary = "throw a held object to land at a target with a chosen landing velocity (sec. IV, eq. 12)"
    Step = TossStep
    outcome_fields = toss_outcome.FIELDS

    def __init__(self) -> None:
        self._solvers: dict[tuple[int, ...], ReleaseSolver] = {}

    # ------------------------------------------------------------------ validate-time checks
    def check(self, step: TossStep, task: TaskFile) -> list[StepIssue]:
        """Cheap physics checks (no NLP): landing velocity descending and reachable, target within reach."""
        issues: list[StepIssue] = []
        target = np.asarray(step.target.position, dtype=float)
        for msg in placement_problems("the landing target", target, getattr(task, "fixtures", {})):
            issues.append(StepIssue("target.position", msg))
        if step.weights.position <= 0:
            issues.append(StepIssue("weights.position", "the landing position weight must be > 0 "
                                    "(with 0 the landing point is not controlled)"))
        try:
            desc = task.cell_description()
        except Exception:  # the cell itself is reported by the task-file checks
            return issues
        arms = [desc.arms[a] for a in step.robots_used() if a in desc.arms]
        if not arms:
            return issues
        v_max = min(a.limits.ee_linear_velocity for a in arms)
        w_max = min(a.limits.ee_angular_velocity for a in arms)
        lever = 0.0
        if task is not None and step.object in getattr(task, "objects", {}):
            lever = 0.5 * float(np.linalg.norm(task.objects[step.object].size)) + 0.05
        v_obj = v_max + w_max * lever  # fastest possible CoM release speed [m/s]
        z_release_max = max(a.base.position[2] for a in arms) + PANDA_SHOULDER_M + PANDA_REACH_M + lever
        z_apex = z_release_max + v_obj**2 / (2 * G)
        if target[2] >= z_apex:
            issues.append(StepIssue("target.position", f"landing height z = {target[2]:.3f} m is above the "
                                    f"highest point the object can reach ({z_apex:.2f} m); lower the target"))
            return issues
        # Farthest horizontal throw from a release at z_release_max with speed v_obj (upper bound).
        t_fall = (v_obj + np.sqrt(v_obj**2 + 2 * G * (z_release_max - target[2]))) / G
        reach = PANDA_REACH_M + lever + v_obj * t_fall
        dist = min(float(np.linalg.norm(target[:2] - np.asarray(a.base.position[:2]))) for a in arms)
        if dist > reach:
            issues.append(StepIssue("target.position", f"landing target is {dist:.2f} m from the nearest arm base; "
                                    f"no throw reaches farther than {reach:.2f} m"))
        if step.landing_velocity is not None:
            v = np.asarray(step.landing_velocity, dtype=float)
            if v[2] >= 0:
                issues.append(StepIssue("landing_velocity", f"landing velocity z = {v[2]} m/s must be < 0 "
                                        "(the object lands descending through the target height)"))
            v_land_max = np.sqrt(v_obj**2 + 2 * G * max(z_release_max - target[2], 0.0))
            if np.linalg.norm(v) > v_land_max:
                issues.append(StepIssue("landing_velocity", f"landing speed {np.linalg.norm(v):.2f} m/s exceeds "
                                        f"the fastest possible landing ({v_land_max:.2f} m/s) at this height"))
        return issues

    # ------------------------------------------------------------------ planning
    def _solver(self, arms: Sequence[Arm]) -> ReleaseSolver:
        key = tuple(id(a) for a in arms)
        if key not in self._solvers:
            self._solvers[key] = ReleaseSolver(arms)
        return self._solvers[key]

    def plan(self, step: TossStep, ctx: SkillContext) -> SkillPlan:
        names = step.robots_used()
        obj = ctx.world.objects.get(step.object)
        if obj is None:
            raise InfeasibleSkill(f"no object {step.object!r} in the world", field="object")
        if set(obj.held_by) != set(names):
            held = ", ".join(obj.held_by) or "nobody"
            raise InfeasibleSkill(f"{step.object} is held by {held}, the toss uses "
                                  f"{', '.join(names)}", hint="pick (or grab) the object with these arms first",
                                  condition="held", field="robots")
        arms = [ctx.cell.arms[n] for n in names]
        spec = ctx.task.objects[step.object]
        inertia = np.asarray(spec.principal_inertia(), dtype=float)
        tool_T_obj = np.asarray(obj.tool_T_object[names[0]], dtype=float)
        grasp2 = None
        if len(names) == 2:
            grasp2 = inverse(np.asarray(obj.tool_T_object[names[1]], dtype=float))  # object_T_tool2
        target = np.asarray(step.target.position, dtype=float)
        v_des = np.zeros(3) if step.landing_velocity is None else np.asarray(step.landing_velocity, dtype=float)
        R_d = None if step.target.rpy is None else rpy_to_matrix(step.target.rpy)
        w_o = step.weights.orientation
        if R_d is not None and "orientation" not in step.weights.model_fields_set:
            w_o = DEFAULT_ORIENTATION_WEIGHT  # target.rpy given: honour it
        w = (step.weights.position, w_o, step.weights.velocity)
        current = [np.asarray(ctx.world.robots[n].q, dtype=float) for n in names]
        clearance = self._clearance(step, ctx, names, obj, spec, inertia, tool_T_obj) if len(names) == 1 else None
        accept = None if clearance is None else (
            lambda c: clearance.refusal(c.state, c.object_pose, c.object_twist, c.landing.time_s))
        throws: tuple[toss_nlp.ThrowCriterion | None, ...] = (None,)
        if step.landing_velocity is None and len(names) == 1:
            throws = DEFAULT_THROWS
        refusals: list[str] = []
        best_attempt = None
        sol = None
        for throw in throws:
            for n_random in (N_RANDOM_STARTS, 3 * N_RANDOM_STARTS):  # more IK branches when all are refused
                sol = self._solver(arms).solve(current, ctx.rng, tool_T_obj, target, v_des, w, inertia, R_d, grasp2,
                                               n_random=n_random, throw=throw, accept=accept)
                refusals += sol.refusals
                if sol.best_attempt is not None and (best_attempt is None or sol.best_attempt.position_error_m
                                                     < best_attempt.position_error_m):
                    best_attempt = sol.best_attempt
                if sol.candidates or not sol.refusals:
                    break
            if sol is not None and sol.candidates:
                break
        if sol is None or not sol.candidates:
            if refusals:
                common = max(set(refusals), key=refusals.count)
                raise InfeasibleSkill(
                    f"every release state that lands {step.object} at {np.round(target, 3).tolist()} "
                    f"is refused ({len(refusals)} candidates); most often: {common}",
                    hint="move the target or the obstacle, or give another safe landing_velocity",
                    condition="collision-free release", field="target")
            closest = None if best_attempt is None else best_attempt.landing.position.tolist()
            txt = "none found" if closest is None else "[" + ", ".join(f"{c:.3f}" for c in closest) + "]"
            raise UnreachableTarget(
                f"landing target {np.round(target, 3).tolist()} is outside the tossing "
                f"workspace of {', '.join(names)} (closest reachable: {txt})",
                hint="move the target towards the closest reachable point (`impactctl workspace --toss` "
                     "shows the workspace)", closest=closest, field="target")
        assert sol is not None
        if R_d is not None:  # target.rpy with its tolerance: a candidate that lands otherwise is no option
            sol = self._oriented(step, sol, R_d)
        warnings = self._warnings(step, arms, sol.candidates[0], v_des, R_d, throw)
        return self._skill_plan(step, ctx, names, obj, sol.candidates, target, v_des, R_d, warnings)

    @staticmethod
    def _settled(ctx: SkillContext, name: str, landing: np.ndarray, rotation: np.ndarray) -> np.ndarray:
        """Where the parcel is after the step, for the steps that follow (an obstacle for them): straight below
        its landing point, its lowest corner on the surface underneath (a container's floor, a table, the
        ground) — not hanging at the landing plane, where it would block the next toss into the same bin."""
        half = 0.5 * np.asarray(ctx.task.objects[name].size, dtype=float)
        drop = float((np.abs(rotation) @ half)[2])
        rest = np.asarray(landing, dtype=float).copy()
        rest[2] = scene.support_height(landing, ctx.task.fixtures) + drop
        return rest

    @staticmethod
    def _oriented(step: TossStep, sol: ReleaseSolution, R_d: np.ndarray) -> ReleaseSolution:
        """The candidates whose predicted landing orientation (eq. 10) is within ``orientation_tolerance_rad``
        of ``target.rpy``; none → InfeasibleSkill naming the best achievable orientation error."""
        errors = [orientation_error_rad(R_d, c.landing_rotation) if c.landing_rotation is not None else np.inf
                  for c in sol.candidates]
        kept = tuple(c for c, e in zip(sol.candidates, errors, strict=True) if e <= step.orientation_tolerance_rad)
        if not kept:
            raise InfeasibleSkill(
                f"no release lands {step.object} within orientation_tolerance_rad = "
                f"{step.orientation_tolerance_rad:.3f} rad of target.rpy: the best of {len(errors)} candidates "
                f"lands {min(errors):.3f} rad from it",
                hint="give a target.rpy closer to how the parcel flies, a larger orientation_tolerance_rad, "
                     "or omit target.rpy", condition="landing orientation", field="target.rpy")
        return replace(sol, candidates=kept)

    def _clearance(self, step: TossStep, ctx: SkillContext, names: tuple[str, ...], obj: ObjectState,
                   spec: Any, inertia: np.ndarray, tool_T_obj: np.ndarray) -> ReleaseClearance:
        """The release checks of a one-arm toss in the planner's world (ctx.checker) or the task's fixtures."""
        from impactctl.robot.collision import fixture_geometries

        arm = ctx.cell.arms[names[0]]
        held = free = None
        if ctx.checker is not None:
            held = ctx.checker()
            free = ctx.checker()
            free.set_attached([])
            scenery = list(held.fixtures) + list(held._free)
        else:  # the same fixture boxes as the planner and the simulation (impactctl.scene)
            scenery = list(fixture_geometries(ctx.task.fixtures))
        a_brake = BRAKE_FRACTION * arm.limits.a_max
        return ReleaseClearance(arm, names[0], held, free, scenery, scene.ground_height(ctx.task.fixtures),
                                np.asarray(spec.size, float), inertia, tool_T_obj, a_brake,
                                float(step.target.position[2]))

    def _warnings(self, step: TossStep, arms: list, best: ReleaseCandidate, v_des: np.ndarray,
                  R_d: np.ndarray | None, throw: toss_nlp.ThrowCriterion | None) -> tuple[str, ...]:
        """What the plan does not do as asked (landing velocity, orientation, the throw's criterion)."""
        out = []
        v = best.landing.velocity
        limit = binding_limit(arms[0], JointState(best.state.q[:arms[0].nq], best.state.qd[:arms[0].nq]),
                              best.tool_twists[0])
        if step.landing_velocity is not None:
            if np.linalg.norm(v - v_des) > step.speed_tolerance * max(float(np.linalg.norm(v_des)), 1e-9):
                out.append(f"landing velocity {_fmt(v_des)} out of reach: achievable {_fmt(v)} "
                           f"(binding limit: {limit})")
        elif throw is not None and throw != DEFAULT_THROWS[0] and throw.descent_deg < DEFAULT_THROWS[0].descent_deg:
            angle = np.degrees(np.arctan2(-v[2], np.linalg.norm(v[:2])))
            out.append(f"no collision-free throw descends {DEFAULT_THROWS[0].descent_deg:g} deg at "
                       f"{DEFAULT_THROWS[0].descent_speed:g} m/s: this one lands {angle:.0f} deg below "
                       f"horizontal at {-v[2]:.2f} m/s")
        if R_d is not None and best.landing_rotation is not None:
            err = orientation_error_rad(R_d, best.landing_rotation)
            tol = float(getattr(step, "orientation_tolerance_rad", ORIENTATION_WARN_RAD))
            if err > tol:
                out.append(f"landing orientation {np.degrees(err):.0f} deg from target.rpy (> "
                           f"{np.degrees(tol):.0f} deg; binding limit: {limit})")
        return tuple(out)

    def _skill_plan(self, step: TossStep, ctx: SkillContext, names: tuple[str, ...], obj: ObjectState,
                    cands: Sequence[ReleaseCandidate], target: np.ndarray, v_des: np.ndarray, R_d: np.ndarray | None,
                    warnings: Sequence[str] = ()) -> SkillPlan:
        best = cands[0]

        def predicted(c: ReleaseCandidate) -> dict[str, Any]:
            land = c.landing
            ts = np.linspace(0.0, land.time_s, N_ARC)
            arc, _ = ballistic_state(c.object_pose[:3, 3], c.object_twist[:3], ts)
            d = {
                "predicted_landing_position": land.position.tolist(),
                "predicted_landing_error_m": c.position_error_m,
                "predicted_landing_velocity": land.velocity.tolist(),
                "predicted_flight_time_s": land.time_s,
                "predicted_release_position": c.object_pose[:3, 3].tolist(),
                "predicted_release_velocity": c.object_twist[:3].tolist(),
                "data": {"arc_times_s": ts, "arc": arc},
            }
            if R_d is not None:
                d["predicted_landing_rpy"] = matrix_to_rpy(c.landing_rotation).tolist()
            return d

        per_candidate = tuple(predicted(c) for c in cands)
        vp = ViaPoint(robots=tuple(names), candidates=tuple(c.state for c in cands), event="release",
                      label=f"release {step.object}", tool_twists=tuple(c.tool_twists for c in cands),
                      tool_positions=tuple(c.tool_positions for c in cands), event_delay_s=step.release_delay_s,
                      candidate_predictions=per_candidate)
        retreat: dict[str, JointState | None] = {}
        safe = None if step.safe_q is None else np.asarray(step.safe_q, dtype=float)
        offset = 0
        for n in names:
            arm = ctx.cell.arms[n]
            if safe is None:
                retreat[n] = JointState(arm.home.copy())
            else:
                if safe.size not in (arm.nq, arm.nq * len(names)):
                    raise InfeasibleSkill(f"safe_q has {safe.size} values, expected "
                                          f"{arm.nq * len(names)} (stacked over robots)", field="safe_q")
                q_safe = safe if safe.size == arm.nq else safe[offset:offset + arm.nq]
                retreat[n] = JointState(q_safe)
            offset += arm.nq
        land = best.landing
        best_pred = {k: v for k, v in per_candidate[0].items() if k != "data"}
        prediction = {
            "target_position": target.tolist(),
            "desired_landing_velocity": None if step.landing_velocity is None else v_des.tolist(),
            **best_pred,
            "release_candidates": len(cands),
        }
        if R_d is not None and step.target.rpy is not None:  # R_d is given exactly when target.rpy is
            prediction["target_rpy"] = list(step.target.rpy)
        assert best.landing_rotation is not None  # filled in for every accepted candidate (ReleaseSolver.solve)
        after = ObjectState(obj.name, Pose(self._settled(ctx, obj.name, land.position, best.landing_rotation),
                                           best.landing_rotation.copy()), resting=False)
        data = {
            "object": obj.name,
            "landing_times_s": [c.landing.time_s for c in cands],
            "release_delay_s": step.release_delay_s,
            **per_candidate[0]["data"],
        }
        return SkillPlan(via_points=(vp,), retreat=retreat, prediction=prediction,
                         objects_after={obj.name: after}, data=data, warnings=tuple(warnings),
                         carry_targets=tuple(ObjectTarget(c.object_pose, c.object_twist) for c in cands))

    # ------------------------------------------------------------------ lifecycle (toss_outcome)
    def monitor(self, record: StepRecord, ctx: MonitorContext) -> Monitor | None:
        return toss_outcome.toss_monitor(record, ctx)

    def judge(self, step: StepModel, record: StepRecord, outcome: Outcome | None, tracking: TrackingStats) -> Verdict:
        return toss_outcome.judge_toss(step, record, outcome, tracking)

    def summarize(self, outcome: dict[str, Any], measured: bool) -> str:
        return toss_outcome.summarize_toss(outcome, measured)


def _fmt(v: np.ndarray) -> str:
    return "[" + ", ".join(f"{x:.2f}" for x in np.asarray(v, float)) + "]"
