"""Two-arm parts of the toss skill: the mirror-symmetric release, carried initial guesses, and what a two-arm
release must leave clear (:class:`TwoArmClearance`).

The clearance of a two-arm release asks the one-arm questions of :mod:`impactctl.skills.toss_clearance`
with its functions, for the pair:

* the release state is free in the planner's world with the parcel held (the sequencer's checker);
* the parcel's flight (:func:`~impactctl.skills.toss_clearance.flight_poses`, eqs. 9-10) meets no fixture
  part and not the ground before the landing (:func:`~impactctl.skills.toss_clearance.flight_clash`);
* a post-release leg of *both* arms (stacked) from the release to rest: both brake
  (:func:`~impactctl.planning.braking.braking_trajectory`, at the sequencer's deceleration, then at
  ``GENTLE_FRACTION``), else both pads open — each arm's escape leg
  (:func:`~impactctl.planning.escape.escape_leg`) backs its face off the parcel along its own outward
  normal while sliding along the same lateral direction — stays inside the position limits and the torque
  budget, is free of the world without the parcel every ``CHECK_PERIOD_S``, and neither arm meets the
  flying parcel (:func:`~impactctl.skills.toss_clearance.arm_hits_parcel`, per arm with its own face; the
  pads open: as in the simulation, the parcel slides off a pad until the arm is apart from it, and from then
  on every link of the arm must stay clear of it).
  The accepted leg is the release via-point's ``after_event`` leg (the sequencer runs it right after the
  release);
* the pads' friction holds the squeezed parcel along the whole run-up (wind-up included), eq. (G1) of
  :mod:`impactctl.skills.grip` with the grab's squeeze force: the run-up accelerates the parcel several
  times harder than a carry (up to ~10 m/s²), which the grab's own hold check (at the carry's 3 m/s²)
  does not cover;
* the run-up is free in that world at 1 kHz (the check the sequencer makes of the run-up it reuses: an
  accepted candidate needs no fallback, so the release solve keeps only the best accepted one).

The arms reach a two-arm release by the run-up (:mod:`impactctl.planning.run_up`): the leader exactly, the
follower by IK along the way, which may end in another self-motion than the candidate's (the parcel's pose
and twist are the candidate's). The arm checks therefore run from the state the run-up reaches
(``reached``, the same run-up the sequencer plans); a candidate without a run-up is refused. The run-up of
an accepted candidate (:meth:`TwoArmClearance.run_up_into`) is the release via-point's ``run_ups`` entry:
the sequencer collision-checks and uses it (:func:`~impactctl.planning.run_up.reuse_run_up`) instead of
planning it again.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from impactctl.planning.braking import braking_trajectory
from impactctl.planning.escape import braking_relative, escape_directions, escape_leg
from impactctl.planning.torque import torque_excess
from impactctl.planning.validity import leg_collision
from impactctl.skills.grip import grip_excess
from impactctl.skills.toss_clearance import (
    CHECK_PERIOD_S,
    ESCAPE_SEPARATIONS,
    GENTLE_FRACTION,
    HAND_RADIUS_M,
    PARCEL_CLASH,
    Clash,
    FlightSample,
    arm_hits_parcel,
    first_clear_leg,
    held_points,
    release_flight,
    release_key,
)
from impactctl.steering.trajectory import Trajectory
from impactctl.types import JointState

if TYPE_CHECKING:
    from impactctl.planning.run_up import RunUp
    from impactctl.robot.collision import BoxGeometry, CollisionChecker, ContainerGeometry
    from impactctl.robot.model import Arm
    from impactctl.skills.grip import Grip

#: Release candidates closer than this (max norm over q, q̇ [rad, rad/s]) are the same optimum of the release
#: NLP (reached from different starts they agree to 1e-9): one answer serves them all.
SAME_CANDIDATE_TOL = 1e-6

__all__ = ["SAME_CANDIDATE_TOL", "TwoArmClearance", "carried_seeds", "mirror_offset_of", "stack_legs"]


def mirror_offset_of(arms: Sequence[Arm], current: Sequence[np.ndarray], target: npt.ArrayLike) -> np.ndarray | None:
    """The last-joint offset when the two arms hold the parcel as mirror images of each other about
    their symmetry plane and the target lies in that plane (then the release is searched among mirrored
    states, see toss_nlp); None otherwise."""
    from impactctl.skills.mirror import PANDA_MIRROR, mirror_plane_of

    if len(arms) != 2:
        return None
    plane = mirror_plane_of(arms[0], arms[1])
    if plane is None or abs(plane.distance(target)) > 1e-6:
        return None
    off = np.asarray(current[1]) - PANDA_MIRROR * np.asarray(current[0])
    if np.abs(off[:-1]).max() > 1e-6:
        return None
    return np.r_[np.zeros(off.size - 1), off[-1]]


def carried_seeds(arms: Sequence[Arm], current: Sequence[np.ndarray], rng: np.random.Generator,
                  tool_T_object: np.ndarray, target: npt.ArrayLike, grasp2: np.ndarray) -> list[list[np.ndarray]]:
    """Initial guesses of a two-arm release: the parcel carried (same orientation) towards the target and up: both arms'
    grasp-consistent IK near their current configurations (a natural two-arm swing)."""
    from impactctl.spatial import matrix_to_se3

    T_now = np.asarray(arms[0].fk(current[0]).homogeneous) @ np.asarray(tool_T_object)
    d = np.asarray(target, dtype=float)[:2] - T_now[:2, 3]
    d = d / max(float(np.linalg.norm(d)), 1e-9)
    tool1 = np.linalg.inv(np.asarray(tool_T_object))
    seeds = []
    for ahead, up in ((0.10, 0.15), (0.15, 0.25), (0.05, 0.30), (0.20, 0.10)):
        T = T_now.copy()
        T[:2, 3] += ahead * d
        T[2, 3] += up
        qs = []
        for arm, q0, T_tool in ((arms[0], current[0], T @ tool1), (arms[1], current[1], T @ grasp2)):
            sol = arm.ik(matrix_to_se3(T_tool), rng, n_solutions=1, max_restarts=3, q_seed=q0)
            if not sol:
                break
            qs.append(sol[0])
        if len(qs) == 2:
            seeds.append(qs)
    return seeds


def stack_legs(legs: Sequence[Trajectory]) -> Trajectory:
    """One trajectory of several arms' legs side by side (each at rest at its end once it is over). The
    legs are piecewise polynomials of degree <= 2 (braking, escapes); the cubic Hermite interpolant at the
    union of their breaks reproduces each exactly."""
    from impactctl.planning.carry import hermite

    T = max(float(leg.duration) for leg in legs)
    knots = [np.array([0.0, T])]
    for leg in legs:
        for seg, t0 in zip(leg.segments, leg.segment_starts, strict=True):
            knots.append(seg.breaks + t0)
    times = np.unique(np.clip(np.round(np.concatenate(knots), 12), 0.0, T))
    times = times[np.r_[np.diff(times) > 1e-9, True]]  # knots closer than 1 ns are one (the last one: T)
    Q, QD = [], []
    for leg in legs:
        q, qd, _ = leg.at_time(np.minimum(times, leg.duration))
        qd = np.where((times > leg.duration)[:, None], 0.0, qd)
        Q.append(q)
        QD.append(qd)
    if times.size < 2:  # every leg is at rest already: a zero-length hold
        times = np.array([0.0, 1e-3])
        Q = [np.vstack([leg.end_state.q] * 2) for leg in legs]
        QD = [np.zeros_like(q) for q in Q]
    return Trajectory((hermite(times, np.hstack(Q), np.hstack(QD)),))


class TwoArmClearance:
    """Accepts or refuses the release candidates of one two-arm toss (module doc); built once per step.

    Args:
        arms, names: The two arms holding the parcel and their names (stacking order).
        held_checker: Validity checker of both arms with the parcel held (the sequencer's), or None.
        free_checker: The same world without the parcel (the arms after the release), or None.
        fixtures: Fixture and free-object geometry the flight must clear. ground_z: the ground [m].
        size: Parcel edge lengths [m]; inertia: principal moments [kg m^2].
        tool_T_object: Per arm, the parcel's pose in its tool frame (4x4).
        a_brake: Stacked joint decelerations of the sequencer's braking leg [rad/s^2].
        reached: The arms' run-up into a release candidate (:func:`~impactctl.planning.run_up.run_up`
            without a checker; raises ``PlanningError`` when there is none); its end state is the state the
            checks start from. None: the candidate itself.
        grip: The squeezed parcel's grip (:func:`~impactctl.skills.grip.squeezed_grip`), checked along the
            run-up; None: not squeezed, or no run-up.
    """

    def __init__(self, arms: Sequence[Arm], names: Sequence[str], held_checker: CollisionChecker | None,
                 free_checker: CollisionChecker | None, fixtures: Sequence[BoxGeometry | ContainerGeometry],
                 ground_z: float, size: np.ndarray, inertia: np.ndarray, tool_T_object: Sequence[np.ndarray],
                 a_brake: np.ndarray, reached: Callable[[JointState], RunUp] | None = None,
                 grip: Grip | None = None) -> None:
        self.arms, self.names = tuple(arms), tuple(names)
        self.held_checker, self.free_checker = held_checker, free_checker
        self.parts = [p for f in fixtures for p in f.parts()]
        self.ground_z = float(ground_z)
        self.size, self.inertia = np.asarray(size, float), np.asarray(inertia, float)
        self.grasps = tuple(np.asarray(g, float) for g in tool_T_object)
        self.a_brake = np.asarray(a_brake, float)
        self.nq = tuple(a.nq for a in self.arms)
        lim = [a.limits for a in self.arms]
        self.q_min = np.concatenate([x.q_min for x in lim])
        self.q_max = np.concatenate([x.q_max for x in lim])
        self.a_max = np.concatenate([x.a_max for x in lim])
        self.reached = reached
        self.grip = grip
        self._chosen: dict[bytes, Trajectory] = {}
        self._run_ups: dict[bytes, RunUp] = {}
        self._refused: list[tuple[np.ndarray, str]] = []

    def refusal(self, candidate: JointState, T_release: np.ndarray, twist: np.ndarray, t_land: float) -> str | None:
        """None when the release candidate is clear (its post-release leg is then :meth:`leg_after`), else
        what collides with what. A candidate within ``SAME_CANDIDATE_TOL`` of one refused before (the multi-start
        reaches the same optimum from many starts) is refused for the same reason without planning its
        run-up again."""
        x = np.concatenate([candidate.q, candidate.qd])
        for seen, before in self._refused:
            if np.max(np.abs(x - seen)) <= SAME_CANDIDATE_TOL:
                return before
        why = self._refusal(candidate, T_release, twist, t_land)
        if why is not None:
            self._refused.append((x, why))
        return why

    def _refusal(self, candidate: JointState, T_release: np.ndarray, twist: np.ndarray, t_land: float) -> str | None:
        from impactctl.errors import PlanningError, UnreachableTarget

        if self.held_checker is not None and not self.held_checker.is_valid(candidate.q):
            return f"release state in collision: {self.held_checker.first_collision(candidate.q)}"
        flight, why = release_flight(T_release, twist, self.inertia, t_land, self.size, self.parts, self.ground_z)
        if why is not None:
            return why
        state = candidate
        run = None
        if self.reached is not None:
            try:
                run = self.reached(candidate)
            except (PlanningError, UnreachableTarget) as err:  # as the sequencer's carry: this candidate only
                return str(err)
            state = run.trajectory.end_state
            if self.held_checker is not None and not self.held_checker.is_valid(state.q):
                return f"release state reached by the run-up in collision: {self.held_checker.first_collision(state.q)}"
            slip = self._slip(run)
            if slip is not None:
                return slip
            if self.held_checker is not None:  # the sequencer's check of the run-up it reuses: no fallback needed
                hit = leg_collision(run.trajectory, self.held_checker)
                if hit is not None:
                    return f"the run-up of {', '.join(run.arms)} to the release collides: {hit}"
        leg, why = first_clear_leg(self._braking_legs(state), self._escapes(state),
                                   lambda leg: self._leg_refusal(leg, flight))
        if leg is not None:
            self._chosen[release_key(candidate)] = leg
            if run is not None:
                self._run_ups[release_key(candidate)] = run
        return why

    def _slip(self, run: RunUp) -> str | None:
        """Why the pads would let the parcel slip on the run-up ((G1) along the leader's joints), or None."""
        if self.grip is None:
            return None
        leader = self.names.index(run.arms[0])
        excess = grip_excess(self.arms[leader], self.grasps[leader], run.trajectory, self.grip)
        if excess is None:
            return None
        return (f"run-up: {excess.message('the parcel')}: the grab's squeeze_force "
                f"{self.grip.squeeze_force:g} N with friction {self.grip.friction:g} (raise squeeze_force, or a "
                "gentler throw: a nearer target)")

    def leg_after(self, state: JointState) -> Trajectory | None:
        """The accepted post-release leg of both arms after the release candidate ``state`` (from the state
        its run-up reaches; None: not checked here)."""
        return self._chosen.get(release_key(state))

    def run_up_into(self, state: JointState) -> RunUp | None:
        """The run-up (not collision-checked) into the accepted release candidate ``state`` (None: not
        checked here, or planned without ``reached``)."""
        return self._run_ups.get(release_key(state))

    def _split(self, state: JointState) -> list[JointState]:
        cut = np.cumsum(self.nq)[:-1]
        return [JointState(q, qd) for q, qd in zip(np.split(state.q, cut), np.split(state.qd, cut), strict=True)]

    def _braking_legs(self, state: JointState) -> Iterator[Trajectory]:
        yield braking_trajectory(state, self.a_brake)
        if self.free_checker is not None:
            yield braking_trajectory(state, GENTLE_FRACTION * self.a_max)

    def _escapes(self, state: JointState) -> Iterator[Trajectory]:
        """Both pads open (each backs off along its own outward normal) while sliding along one lateral
        direction, for every separation (gentlest first) and direction of the first arm's face."""
        if self.free_checker is None:
            return
        parts = self._split(state)
        cut = np.cumsum(self.nq)[:-1]
        brakes = np.split(self.a_brake, cut)
        lateral_m = 0.5 * float(np.linalg.norm(self.size)) + HAND_RADIUS_M
        M = self.arms[0].fk(parts[0].q)
        normal = np.asarray(M.rotation) @ self.grasps[0][:3, 3]
        sliding = braking_relative(self.arms[0], parts[0], self.grasps[0], brakes[0])
        for separation in ESCAPE_SEPARATIONS:
            for d in escape_directions(normal, sliding):
                legs = [escape_leg(arm, s, g, a, d, separation, lateral_m)
                        for arm, s, g, a in zip(self.arms, parts, self.grasps, brakes, strict=True)]
                if all(leg is not None for leg in legs):
                    yield stack_legs([leg for leg in legs if leg is not None])

    def _leg_refusal(self, leg: Trajectory, flight: FlightSample) -> str | None:
        """Why a stacked post-release leg is no option: a position limit, the torque budget (the arms alone),
        the flying parcel, or the world."""
        lo, hi = leg.position_extrema()
        if np.any(lo < self.q_min) or np.any(hi > self.q_max):
            k = int(np.flatnonzero((lo < self.q_min) | (hi > self.q_max))[0])
            arm = int(np.searchsorted(np.cumsum(self.nq), k, side="right"))
            j = k - int(np.sum(self.nq[:arm]))
            return f"{self.names[arm]} cannot brake before the position limit of {self.arms[arm].limits.names[j]}"
        if self.free_checker is None:
            return None
        excess = torque_excess(list(self.arms), leg)
        if excess is not None:
            return f"braking after the release: {excess}"
        for i, name in enumerate(self.names):
            clash = self._arm_clash(i, leg, flight)
            if clash is not None:
                return f"{PARCEL_CLASH}, {clash.what} of {name} meets the flying parcel ({clash.time_s:.2f} s)"
        hit = leg_collision(leg, self.free_checker, CHECK_PERIOD_S)
        if hit is not None:
            return f"braking after the release: {hit.what}"
        return None

    def _arm_clash(self, i: int, leg: Trajectory, flight: FlightSample) -> Clash | None:
        """Where arm ``i`` (its own face) meets the flying parcel along the stacked leg, or None."""
        assert self.free_checker is not None
        start = int(np.sum(self.nq[:i]))
        Q = leg.at_time(np.minimum(np.asarray(flight.times, float), leg.duration))[0][:, start:start + self.nq[i]]
        held, out = held_points(self.arms[i], self.grasps[i], Q)
        return arm_hits_parcel(self.free_checker, [self.names[i]], leg, flight, self.size, held, out,
                               pads_open=True)
