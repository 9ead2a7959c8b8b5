"""Release states of the toss skill (paper sec. IV, eq. 12): multi-start solves of :mod:`toss_nlp`.

Initial guesses, most promising first: closed-form starts on the desired ballistic arc (:mod:`toss_start`;
those inside the NLP's bounds converge in about 5 IPOPT iterations) — preceded by the previous solutions of
this solver that land near the target (warm starts) when there is no such start, else followed by them —
then the other closed-form starts, then "aimed" guesses from the arms' current state, home and random
configurations from the caller's generator (a joint velocity throwing the CoM along the slowest arc to the
target). Each guess is solved with the weighted problem of eq. 12, then, when it lands within
``POLISH_RADIUS_M``, polished with the landing position as an equality. Every result is re-checked with the
arm's numeric (Pinocchio) kinematics and the numpy ballistics; the distinct ones landing within ``GOOD_TOL_M``
are the candidates, best (lowest objective) first. The multi-start stops at ``MAX_CANDIDATES`` (by default);
the guesses of the candidates after the first ``FULL_CANDIDATES`` (alternatives for the planner) are solved
with IPOPT's quick iteration budget (``toss_nlp.QUICK_MAX_ITER``).

Two arms: the alternatives are only the sequencer's fallbacks (it carries the parcel into the first
candidate whose run-up it can use), and the clearance check of a candidate (its run-up, post-release legs
and flight: ~40-150 ms) costs more than its solve. The multi-start therefore pools ``DEFERRED_POOL``
distinct good candidates unchecked, ranks them, and checks them best first, keeping the first accepted
one (when every one is refused, the search goes on with the next pool). With exactly one of the pool
refused this is the candidate that checking each as found (until ``MAX_CANDIDATES`` are accepted) ranks
first; with none refused, the best of one more. The checks include the run-up's collision check, so the
sequencer needs no fallback. In mirror mode (:mod:`toss_mirror_nlp`, the target on the arms' symmetry plane)
the weighted NLP reaches one optimum from (nearly) every start, so the multi-start ends as soon as a start
reaches the best weighted optimum found so far again (within ``DISTINCT_TOL``), and the pool is checked then:
on ``tasks/box_grab_toss.yaml`` two starts instead of the five distinct candidates. A start reaching another
known optimum is not polished again. A mirrored polish that ends off the landing is retried with the NLP's
``restorer`` (IPOPT expecting an infeasible problem: a default throw whose 0.20 m release distance no exact
landing meets ends at a landing-exact release nearer the target, as the 28-variable polish does).
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from impactctl.errors import InfeasibleSkill
from impactctl.skills import toss_mirror_nlp, toss_nlp, toss_start
from impactctl.skills.ballistics import G, Landing, landing, landing_time, rigid_body_orientation
from impactctl.skills.mirror import PANDA_MIRROR
from impactctl.skills.toss_two_arm import carried_seeds, mirror_offset_of
from impactctl.spatial import se3_to_matrix, skew
from impactctl.types import JointState

if TYPE_CHECKING:
    from impactctl.robot.model import Arm

__all__ = [
    "GOOD_TOL_M",
    "N_RANDOM_STARTS",
    "Guess",
    "ReleaseCandidate",
    "ReleaseSolution",
    "ReleaseSolver",
    "forget_solves",
    "object_release_state",
    "with_landing_rotation",
]

GOOD_TOL_M = 1e-3  # [m] a candidate must land this close to the target (by the numpy ballistics)
POLISH_RADIUS_M = 0.05  # [m] polish (exact landing position) weighted solutions landing this close
DISTINCT_TOL = 1e-2  # [rad, rad/s] candidates closer than this (max norm over q, q̇) are the same
BOUND_TOL = 1e-6  # tolerance of the numeric re-check of the NLP's bounds
N_RANDOM_STARTS = 6
MAX_CANDIDATES = 4  # stop the multi-start once this many distinct good candidates are found
OBJECTIVE_ZERO = 1e-9  # eq. 12 objectives below this are equal (optima on the desired arc)
FULL_CANDIDATES = 2  # the first ones get IPOPT's full iteration budget, the alternatives its quick one
#: Two arms: the multi-start pools this many distinct good candidates (one more than ``MAX_CANDIDATES``: room
#: for one the checks refuse), then checks them best first and keeps the first one they accept.
DEFERRED_POOL = MAX_CANDIDATES + 1
#: Up to this many IPOPT results are kept, by the exact bytes of their inputs (:func:`_solve`).
SOLVES_KEPT = 4096


@dataclass(frozen=True)
class Guess:
    """An initial guess x0 = [q, q̇, ...] of the multi-start; ``on_arc``: a feasible closed-form start on the
    desired arc (:class:`toss_start.ArcStart`), which is already an optimum of the one-arm problem without
    orientation term (the solve keeps it as it is)."""

    x0: np.ndarray
    on_arc: bool = False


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
        landing_rotation: Predicted object orientation at landing (eq. 10): filled in for the best
            candidate, for every one the skill's ``accept`` checked, and for all of them when a landing
            orientation (``R_desired``) is asked.
        position_error_m: Distance between the predicted landing and the target [m].
    """

    state: JointState
    objective: float
    object_pose: np.ndarray
    object_twist: np.ndarray
    tool_twists: tuple[np.ndarray, ...]
    tool_positions: tuple[np.ndarray, ...]
    landing: Landing
    landing_rotation: np.ndarray | None  # the best's, every checked one's, every one's for an orientation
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
    the good-but-refused ones were refused (by ``accept``), and the work it asked for: the IPOPT solves and their
    iterations, a solve answered from the results kept for the plan (:func:`_solve`) counted as the solve it
    stands for (so the counts do not depend on what was solved before)."""

    candidates: tuple[ReleaseCandidate, ...]
    best_attempt: ReleaseCandidate | None  # lowest landing error, good or not (for "closest")
    refusals: tuple[str, ...] = ()
    solves: int = 0
    iterations: int = 0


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

    def nlp(self, with_orientation: bool, quick: bool = False, mirrored: bool = False) -> toss_nlp.TossNLP:
        """The (cached) NLP; ``quick``: its variant with ``toss_nlp.QUICK_MAX_ITER`` iterations; ``mirrored``:
        the two arms' mirror-mode NLP (:mod:`toss_mirror_nlp`)."""
        max_iter = toss_nlp.QUICK_MAX_ITER if quick else toss_nlp.MAX_ITER
        if mirrored:
            return toss_mirror_nlp.cached_mirrored_nlp(self.key, with_orientation, max_iter)
        return toss_nlp.cached_nlp(self.key, with_orientation, max_iter)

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

    def initial_guesses(self, current: list[np.ndarray], rng: np.random.Generator, tool_T_object: np.ndarray,
                        target: npt.ArrayLike, grasp2: np.ndarray | None = None,
                        n_random: int = N_RANDOM_STARTS, v_desired: npt.ArrayLike | None = None,
                        throw: toss_nlp.ThrowCriterion | None = None, z_current: float | None = None,
                        mirror: tuple[np.ndarray, np.ndarray] | None = None,
                        turns_deg: Sequence[float] = (0.0,)) -> Iterator[Guess]:
        """Initial guesses, most promising first (module doc): the feasible closed-form starts on the desired
        arc (:mod:`toss_start`, shortest motion through them first) and the previous solutions (those landing
        near ``target`` first when no start is feasible), the aimed guess from the current configuration,
        the remaining arc starts, then aimed guesses from home and random configurations (drawn from ``rng``
        only when the earlier guesses did not suffice). Duplicates are dropped. A generator: the solve stops
        drawing once it has its candidates. ``turns_deg``: the default throw's arc directions
        (:func:`toss_start.throw_velocities`)."""
        target = np.asarray(target, dtype=float)
        seen: list[np.ndarray] = []

        def fresh(xs: Iterable[np.ndarray], on_arc: bool = False) -> Iterator[Guess]:
            for x0 in xs:
                if all(np.max(np.abs(x0 - g)) > 1e-9 for g in seen):
                    seen.append(x0)
                    yield Guess(x0, on_arc)

        near, far = self._previous_split(tool_T_object, target)
        arcs = self._arc_guesses(current, tool_T_object, target, v_desired, throw, rng, grasp2, z_current, mirror,
                                 turns_deg)
        first = next(arcs, None)
        if first is not None and first.feasible:  # a start as good as a warm one, and not the same candidate
            yield from fresh([first.x0], on_arc=True)
            far = near + far
            near = []
        elif first is not None:
            arcs = itertools.chain([first], arcs)
        yield from fresh(near)
        if len(self.arms) == 1:  # aimed guesses from the current configuration and home (other releases)
            yield from fresh([self._aim([self.arms[0].home.copy()], tool_T_object, target, grasp2)])
        later: list[np.ndarray] = []
        for start in arcs:
            if start.feasible:
                yield from fresh([start.x0], on_arc=True)
            else:
                later.append(start.x0)
        yield from fresh(far + later)
        yield from fresh(self._aim(qs, tool_T_object, target, grasp2)
                         for qs in self._seed_configurations(current, rng, tool_T_object, target, grasp2, n_random))

    def _seed_configurations(self, current: list[np.ndarray], rng: np.random.Generator, tool_T_object: np.ndarray,
                             target: np.ndarray, grasp2: np.ndarray | None, n_random: int) -> list[list[np.ndarray]]:
        """Configurations of the aimed guesses: the current one, home and random ones (one arm); carried and
        perturbed grasp-consistent ones (two arms)."""
        seeds: list[list[np.ndarray]] = [list(current)]
        if len(self.arms) == 1:
            seeds.append([self.arms[0].home.copy()])
            lim = self.arms[0].limits
            return seeds + [[rng.uniform(lim.q_min, lim.q_max)] for _ in range(n_random)]
        # random configurations would break the grasp: perturb the current (consistent) one ...
        seeds += [[q + rng.normal(0.0, 0.15, q.size) for q in current] for _ in range(n_random // 2)]
        assert grasp2 is not None  # two arms: solve() passes the second arm's grasp (object_T_tool2)
        return carried_seeds(self.arms, current, rng, tool_T_object, target, grasp2) + seeds

    def _previous_split(self, tool_T_object: np.ndarray, target: np.ndarray
                        ) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """The last previous solutions (newest first), split into those landing within ``POLISH_RADIUS_M`` of
        ``target`` (warm starts of the same problem) and the others."""
        near: list[np.ndarray] = []
        far: list[np.ndarray] = []
        n = self.arms[0].nq
        for x in reversed(self.previous[-3:]):
            T_obj, twist, _, _ = object_release_state(self.arms[:1], [x[:n]], [x[n:2 * n]], tool_T_object)
            if landing_time(T_obj[:3, 3], twist[:3], target[2]) is None:
                far.append(x)
                continue
            miss = float(np.linalg.norm(landing(T_obj[:3, 3], twist[:3], target[2]).position - target))
            (near if miss < POLISH_RADIUS_M else far).append(x)
        return near, far

    def _arc_guesses(self, current: list[np.ndarray], tool_T_object: np.ndarray, target: np.ndarray,
                     v_desired: npt.ArrayLike | None, throw: toss_nlp.ThrowCriterion | None,
                     rng: np.random.Generator, grasp2: np.ndarray | None, z_current: float | None,
                     mirror: tuple[np.ndarray, np.ndarray] | None = None, turns_deg: Sequence[float] = (0.0,)
                     ) -> Iterator[toss_start.ArcStart]:
        """Closed-form starts (:mod:`toss_start`) of one arm or of two arms holding the object (``grasp2``:
        the second arm's tool in the object frame, ``z_current``: the object's height now), per desired arc
        those inside the NLP's bounds first."""
        if len(self.arms) == 2 and v_desired is not None and grasp2 is not None and z_current is not None:
            yield from toss_start.two_arm_arc_starts(self.arms, current, rng, tool_T_object, grasp2, target,
                                                     v_desired, toss_nlp.DUAL_QD_FRACTION, z_current,
                                                     toss_nlp.ROOM_FRACTION, mirror=mirror)
            return
        if len(self.arms) != 1 or (v_desired is None and throw is None):
            return
        arm = self.arms[0]
        if throw is not None:
            arcs = toss_start.throw_velocities(arm, current[0], target, throw, turns_deg)
            d_min = throw.release_distance_m
        else:
            arcs, d_min = [np.asarray(v_desired, dtype=float)], 0.0
        starts = [s for v_land in arcs
                  for s in toss_start.arc_starts(arm, toss_start.facing_seeds(arm, [current[0], arm.home], target),
                                                 tool_T_object, target, v_land, toss_nlp.QD_FRACTION,
                                                 toss_nlp.ROOM_FRACTION, toss_nlp.Q_MARGIN, min_distance_m=d_min,
                                                 every_branch=True)]
        feasible = [s for s in starts if s.feasible]
        yield from sorted(feasible, key=lambda s: toss_start.motion_time(arm, current[0], s.x0))
        yield from (s for s in starts if not s.feasible)

    # ------------------------------------------------------------------ solve
    def solve(self, current: list[np.ndarray], rng: np.random.Generator, tool_T_object: np.ndarray,
              target: npt.ArrayLike, v_desired: npt.ArrayLike, weights: Sequence[float], inertia: npt.ArrayLike,
              R_desired: np.ndarray | None,
              object_T_tool2: np.ndarray | None = None, n_random: int = N_RANDOM_STARTS,
              throw: toss_nlp.ThrowCriterion | None = None,
              accept: Callable[[ReleaseCandidate], str | None] | None = None,
              mirror: bool = True, turns_deg: Sequence[float] = (0.0,),
              max_candidates: int = MAX_CANDIDATES) -> ReleaseSolution:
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
            mirror: Whether mirror mode may use the mirrored NLP (:mod:`toss_mirror_nlp`); when it finds no
                accepted candidate, the 28-variable NLP is solved as well (its polishes reach candidates near
                the edge of what the arms can throw that the mirrored polish does not).
            turns_deg: The default throw's arc directions, turned from the one towards the target [deg]
                (:func:`toss_start.throw_velocities`; one arm and ``throw`` only: a desired landing velocity
                fixes its arc, and two arms have their own starts).
            max_candidates: The multi-start stops once this many distinct good candidates are accepted (one
                arm; two arms check a pool of ``DEFERRED_POOL``, module doc).
        """
        with_o = R_desired is not None and weights[1] > 0
        w = np.array([weights[0], weights[1] if with_o else 0.0, weights[2]], dtype=float)
        R_current, z_current, mirror_offset, p_current = None, -np.inf, None, None
        if object_T_tool2 is not None:  # two arms: the object's pose now (bounds its turn and run-up)
            M = self.arms[0].fk(current[0])
            T_now = np.asarray(M.homogeneous) @ np.asarray(tool_T_object)
            R_current, z_current, p_current = T_now[:3, :3], float(T_now[2, 3]), T_now[:3, 3]
            mirror_offset = mirror_offset_of(self.arms, current, target)
        # mirror mode: the NLP over the first arm's variables (its optimum is reached from every start)
        mirrored = mirror and mirror_offset is not None and \
            toss_mirror_nlp.mirror_plane_for(self.key, self.arms) is not None
        nlp = self.nlp(with_o, mirrored=mirrored)
        params = toss_nlp.pack_parameters(target, v_desired, w, tool_T_object, inertia,
                                          np.eye(3) if R_desired is None else R_desired, object_T_tool2,
                                          R_current, z_current, mirror_offset, throw, p_current)
        if mirrored:  # ... and the first arm's configuration now (the mirrored NLP's last parameters)
            params = np.concatenate([params, current[0]])
        target = np.asarray(target, dtype=float)
        good: list[ReleaseCandidate] = []
        refusals: list[str] = []
        best: ReleaseCandidate | None = None
        solves = iterations = 0
        # a feasible start on the desired arc zeroes eq. 12's objective (position and velocity terms only: one
        # arm, no orientation, a desired landing velocity) and satisfies its constraints: it is an optimum
        closed_form = len(self.arms) == 1 and not with_o and throw is None
        # two arms: the alternatives are only the sequencer's fallbacks (it runs the first whose run-up it can
        # use), so the good candidates are ranked before any is checked and checked best first (module doc)
        deferred = len(self.arms) == 2 and accept is not None
        pending: list[ReleaseCandidate] = []  # deferred: good distinct candidates not checked yet
        checked: list[ReleaseCandidate] = []  # deferred: refused ones (their duplicates are not pooled again)
        optima: list[tuple[np.ndarray, float]] = []  # mirror mode: the weighted optima reached (x, objective)
        for guess in self.initial_guesses(current, rng, tool_T_object, target, object_T_tool2, n_random,
                                          None if throw is not None else v_desired, throw,
                                          z_current if object_T_tool2 is not None else None,
                                          (PANDA_MIRROR, mirror_offset) if mirrored and mirror_offset is not None
                                          else None, turns_deg):
            # deferred: the pool has room for one refused candidate, so the full budget goes to one more
            nlp = self.nlp(with_o, quick=len(good) + max(len(pending) - 1, 0) >= FULL_CANDIDATES, mirrored=mirrored)
            if closed_form and guess.on_arc:
                res = toss_nlp.evaluated(nlp, guess.x0, params)
            else:
                res = _solve(nlp, guess.x0, params, exact_position=False)
                solves, iterations = solves + 1, iterations + res.iterations
                if mirrored and res.success:  # mirror mode: a weighted optimum reached again (module doc)
                    again = [k for k, (x, _) in enumerate(optima) if np.max(np.abs(x - res.x)) <= DISTINCT_TOL]
                    if again and optima[again[0]][1] <= min(f for _, f in optima):
                        break  # the best one: what the multi-start can find is found
                    if again:
                        continue  # another one: its candidate (or its failed polish) is known
                    optima.append((res.x, res.objective))
            cand = self._evaluate(nlp, res, tool_T_object, target, inertia)
            if cand is not None and 1e-4 < cand.position_error_m < POLISH_RADIUS_M:
                weighted = res
                res = _solve(nlp, weighted.x, params, exact_position=True, warm=weighted)
                solves, iterations = solves + 1, iterations + res.iterations
                polished = self._evaluate(nlp, res, tool_T_object, target, inertia)
                if polished is not None and polished.position_error_m <= cand.position_error_m:
                    cand = polished
                if nlp.restorer is not None and cand.position_error_m > GOOD_TOL_M:  # ended off the landing
                    res = _solve(nlp, weighted.x, params, exact_position=True, warm=weighted, restore=True)
                    solves, iterations = solves + 1, iterations + res.iterations
                    restored = self._evaluate(nlp, res, tool_T_object, target, inertia)
                    if restored is not None and restored.position_error_m <= cand.position_error_m and \
                            toss_nlp.violated_rows(nlp, res.x, params) <= nlp.throw_rows:  # only the throw's
                        cand = restored
            if cand is None:
                continue
            if best is None or cand.position_error_m < best.position_error_m:
                best = cand
            if cand.position_error_m <= GOOD_TOL_M and self._grasp_ok(cand, tool_T_object, object_T_tool2):
                if deferred:
                    if _distinct(cand, [*pending, *checked]):
                        pending.append(cand)
                    if len(pending) >= DEFERRED_POOL:
                        good, pending = _first_accepted(pending, accept, inertia, refusals, checked), []
                        if good:
                            break
                    continue
                if _distinct(cand, good):
                    if accept is not None:  # the checks see (and the candidate keeps) its landing orientation
                        cand = with_landing_rotation(cand, inertia)
                    why = None if accept is None else accept(cand)
                    if why is not None:
                        refusals.append(why)
                        continue
                    good.append(cand)
                if len(good) >= max_candidates:
                    break
        if pending:  # the guesses ran out before the pool was full
            good = _first_accepted(pending, accept, inertia, refusals, checked)
        # best first; objectives equal to rounding (closed-form optima) keep the search order (shortest motion)
        distinct = sorted(good, key=lambda c: max(c.objective, OBJECTIVE_ZERO))
        # eq. 10 (a 100-step RK4 in numpy): for every candidate when a landing orientation is asked (they are
        # filtered by it), else for the best one only (the parcel's predicted pose after the step)
        distinct = [with_landing_rotation(c, inertia) if k == 0 or R_desired is not None else c
                    for k, c in enumerate(distinct)]
        if distinct:
            self.previous.append(_stack(distinct[0].state, len(self.arms)))
            self.previous = self.previous[-8:]
        solution = ReleaseSolution(tuple(distinct), best, tuple(refusals), solves, iterations)
        if mirrored and not distinct:  # the mirrored NLP found nothing accepted: the 28-variable one too
            full = self.solve(current, rng, tool_T_object, target, v_desired, weights, inertia, R_desired,
                              object_T_tool2, n_random, throw, accept, mirror=False, turns_deg=turns_deg,
                              max_candidates=max_candidates)
            closest = min((c for c in (best, full.best_attempt) if c is not None),
                          key=lambda c: c.position_error_m, default=None)
            solution = ReleaseSolution(full.candidates, closest, solution.refusals + full.refusals,
                                       solves + full.solves, iterations + full.iterations)
        return solution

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


_SOLVED: dict[int, tuple[toss_nlp.TossNLP, dict[tuple, toss_nlp.NLPResult]]] = {}  # id(NLP) -> (NLP, its results)


def forget_solves() -> None:
    """Forget the kept IPOPT results (:func:`_solve`): for a caller that counts or replaces the solves."""
    _SOLVED.clear()


def _solve(nlp: toss_nlp.TossNLP, x0: np.ndarray, params: np.ndarray, exact_position: bool,
           warm: toss_nlp.NLPResult | None = None, restore: bool = False) -> toss_nlp.NLPResult:
    """:func:`toss_nlp.solve`, each distinct solve once: IPOPT from the same start with the same parameters (and
    warm start) ends where it ended before, bit for bit, and the toss's multi-starts repeat solves (a pick
    plans the toss after it from each of its IK branches, :mod:`toss_ahead`: the same throw's aimed guess
    from home, or a polish of the same weighted optimum). Kept by the exact bytes of the inputs for the
    (cached, :func:`toss_nlp.cached_nlp`) NLP, up to ``SOLVES_KEPT`` results, until :func:`forget_solves` (the
    sequencer's end of each plan, :func:`impactctl.skills.toss_ahead.forget`); the results' arrays are
    read-only."""
    kept = _SOLVED.get(id(nlp))
    if kept is None or kept[0] is not nlp:
        kept = _SOLVED[id(nlp)] = (nlp, {})
    key = (np.asarray(x0, float).tobytes(), np.asarray(params, float).tobytes(), exact_position, restore,
           None if warm is None else tuple(None if a is None else np.asarray(a, float).tobytes()
                                           for a in (warm.x, warm.lam_x, warm.lam_g)))
    found = kept[1].get(key)
    if found is None:
        if sum(len(results) for _, results in _SOLVED.values()) >= SOLVES_KEPT:
            _SOLVED.clear()
            kept = _SOLVED[id(nlp)] = (nlp, {})
        found = kept[1][key] = toss_nlp.solve(nlp, x0, params, exact_position, warm, restore)
        for a in (found.x, found.lam_x, found.lam_g):
            if a is not None:
                a.setflags(write=False)
    return found


def _distinct(cand: ReleaseCandidate, others: Sequence[ReleaseCandidate]) -> bool:
    """Whether ``cand`` differs from every one of ``others`` by more than ``DISTINCT_TOL`` (max norm over q, q̇)."""
    x = np.concatenate([cand.state.q, cand.state.qd])
    return all(np.max(np.abs(x - np.concatenate([d.state.q, d.state.qd]))) > DISTINCT_TOL for d in others)


def _first_accepted(pool: Sequence[ReleaseCandidate], accept: Callable[[ReleaseCandidate], str | None] | None,
                    inertia: npt.ArrayLike, refusals: list[str],
                    refused: list[ReleaseCandidate]) -> list[ReleaseCandidate]:
    """The best candidate of ``pool`` (lowest objective; objectives equal to rounding in pool order) that
    ``accept`` lets through, as a one-element list (empty: every one refused, their reasons appended to
    ``refusals`` and the candidates to ``refused``). The checks stop at the first accepted one; each checked
    candidate carries its landing orientation (``inertia``: the object's, for eq. 10)."""
    for cand in sorted(pool, key=lambda c: max(c.objective, OBJECTIVE_ZERO)):
        if accept is not None:
            cand = with_landing_rotation(cand, inertia)
        why = None if accept is None else accept(cand)
        if why is None:
            return [cand]
        refusals.append(why)
        refused.append(cand)
    return []


def with_landing_rotation(cand: ReleaseCandidate, inertia: npt.ArrayLike) -> ReleaseCandidate:
    """The candidate with its object's orientation at landing filled in (eq. 10, the numpy integration)."""
    if cand.landing_rotation is not None:
        return cand
    rot = rigid_body_orientation(cand.object_pose[:3, :3], cand.object_twist[3:], inertia, cand.landing.time_s,
                                 steps=100).rotation
    return replace(cand, landing_rotation=rot)


def _stack(state: JointState, n_arms: int) -> np.ndarray:
    parts = []
    for q, qd in zip(np.split(state.q, n_arms), np.split(state.qd, n_arms), strict=True):
        parts += [q, qd]
    return np.concatenate(parts)
