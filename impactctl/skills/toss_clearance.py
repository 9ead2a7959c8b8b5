"""What a toss's release must leave clear: a way to stop, the parcel's flight, and the arm after release.

* **Post-release leg**: the arm's leg from the release state to rest, tried in order until one is clear —
  the plain braking leg (:func:`impactctl.planning.braking.braking_trajectory`: every joint decelerates on
  its own at ``BRAKE_FRACTION`` of its acceleration limit, q_i(t) = q_i + q̇_i t − ½ a_i sgn(q̇_i) t²,
  stopping at q + q̇|q̇| / (2a), which the release NLP keeps inside the position limits), the same at
  ``GENTLE_FRACTION``, then the escape legs (:mod:`impactctl.planning.escape`: the face slides sideways out
  of the parcel's way while backing off from it, then brakes) for the ``ESCAPE_SEPARATIONS`` and the
  directions of :func:`~impactctl.planning.escape.escape_directions`. A leg must stay inside the position
  limits, within the torque budget (:mod:`impactctl.planning.torque`) and be collision-free every
  ``CHECK_PERIOD_S`` against the world without the parcel. The skill hands the accepted leg to the
  sequencer (``ViaPoint.after_event``), which runs it right after the release and plans back to safety
  from rest — unless the arm's next step flows on from the moving release (the sequencer's ``FlowOn``):
  that motion is checked against the flying parcel by :meth:`ReleaseClearance.flow_check` instead.
* **Arrival**: every leg into the moving release state passes through q − q̇ t just before it (to first
  order): the arm holding the parcel must be clear there for ``ARRIVAL_S``.
* **Flight** (:func:`flight_poses`): the parcel's CoM follows eq. 9 and its orientation eq. 10; the
  oriented box is tested against every fixture part (separating-axis test) and the ground from the release
  to the landing.
* **Arm after release** (:func:`arm_hits_parcel`): along the post-release leg (at least
  ``AFTER_RELEASE_S``), the arm's collision geometry is tested against the flying parcel (the tool must move
  out of its way); the parcel starts on the tool face, so only parcel poses that have left the face by
  ``SEPARATION_M`` are tested, and a parcel still in front of the face that comes back towards it is a hit.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import coal
import numpy as np
import pinocchio as pin

from impactctl.planning.braking import BRAKE_FRACTION, braking_stop, braking_trajectory
from impactctl.planning.escape import braking_relative, escape_directions, escape_leg
from impactctl.planning.torque import TORQUE_FRACTION, HeldLoad, holding_torque, loaded_model, torque_excess
from impactctl.planning.validity import leg_collision
from impactctl.skills.ballistics import G
from impactctl.steering.trajectory import Trajectory
from impactctl.types import JointState

if TYPE_CHECKING:
    from impactctl.robot.collision import BoxGeometry, CollisionChecker, ContainerGeometry
    from impactctl.robot.model import Arm

    Fixture = BoxGeometry | ContainerGeometry

AFTER_RELEASE_S = 0.3  # [s] the arm is checked against the flying parcel at least this long after the release
SEPARATION_M = 0.01  # [m] the parcel counts as off the tool face once this far from where it was held
FLIGHT_DT = 0.01  # [s] sampling of the flight
PARCEL_MARGIN_M = 0.005  # [m] the flying parcel is checked this much larger on every side
CHECK_PERIOD_S = 0.005  # [s] a post-release leg is checked against the world this often
ARRIVAL_S = 0.03  # [s] the arm's motion into a release state is checked this long before it (first order)
HAND_RADIUS_M = 0.06  # [m] an escape slides the face this far beyond the parcel's circumradius, sideways
#: Deceleration of the last post-release leg tried, a fraction of the acceleration limits (the release NLP's
#: braking room, toss_nlp.ROOM_FRACTION: it stops inside the position limits; it needs the least torque).
GENTLE_FRACTION = 0.5
#: Separation accelerations (backing off, sliding) of the escape legs [m/s^2], tried in order (gentlest first).
ESCAPE_SEPARATIONS = ((3.0, 3.0), (8.0, 3.0))
PARCEL_CLASH = "after the release"  # how a leg refused for meeting the flying parcel is reported (its start)

__all__ = ["BRAKE_FRACTION", "Clash", "FlightSample", "arm_hits_parcel", "braking_stop", "braking_trajectory",
           "first_clear_leg", "flight_clash", "flight_poses", "held_points", "obb_overlap", "obb_overlaps",
           "release_flight", "release_key"]


@dataclass(frozen=True)
class FlightSample:
    """Parcel poses along its flight: times [s] (k,), CoM positions [m] (k, 3), rotations (k, 3, 3)."""

    times: np.ndarray
    positions: np.ndarray
    rotations: np.ndarray


def flight_poses(T_release: np.ndarray, twist: np.ndarray, inertia: np.ndarray, t_end: float,
                 dt: float = FLIGHT_DT) -> FlightSample:
    """CoM (eq. 9) and orientation (eq. 10, RK4 of the torque-free body, two steps per sample) every ``dt``
    up to ``t_end``."""
    from impactctl.skills.ballistics import free_body_path, matrix_to_quat, quats_to_matrices

    n = max(2, int(np.ceil(t_end / dt)) + 1)
    ts = np.linspace(0.0, t_end, n)
    p0, v0 = T_release[:3, 3], twist[:3]
    pos = p0 + v0 * ts[:, None] + 0.5 * np.array([0.0, 0.0, -G]) * ts[:, None] ** 2
    R0 = T_release[:3, :3]
    x = np.concatenate([matrix_to_quat(R0), R0.T @ twist[3:]])
    halves = (ts[1:] - ts[:-1]) / 2
    path = free_body_path(x, np.repeat(halves, 2).tolist(), np.asarray(inertia, float))
    rots = np.empty((n, 3, 3))
    rots[0] = R0
    rots[1:] = quats_to_matrices(path[1::2, :4])
    return FlightSample(ts, pos, rots)


def obb_overlap(c1: np.ndarray, R1: np.ndarray, h1: np.ndarray, c2: np.ndarray, R2: np.ndarray,
                h2: np.ndarray) -> bool:
    """Whether two oriented boxes (centre, rotation, half extents) overlap (separating-axis test, 15 axes)."""
    d = np.asarray(c2, float) - np.asarray(c1, float)
    if float(d @ d) > (float(np.linalg.norm(h1)) + float(np.linalg.norm(h2))) ** 2:
        return False  # bounding spheres apart
    A, B = R1.T, R2.T  # rows: the boxes' axes
    axes = np.concatenate([A, B, np.cross(A[:, None, :], B[None, :, :]).reshape(9, 3)])
    norms = np.linalg.norm(axes, axis=1)
    axes = axes[norms > 1e-9] / norms[norms > 1e-9, None]
    r1 = np.abs(axes @ R1) @ h1
    r2 = np.abs(axes @ R2) @ h2
    if np.any(np.abs(axes @ d) > r1 + r2):
        return False
    return True


def obb_overlaps(c1: np.ndarray, R1: np.ndarray, h1: np.ndarray, c2: np.ndarray, R2: np.ndarray,
                 h2: np.ndarray) -> np.ndarray:
    """:func:`obb_overlap` of k boxes (centres (k, 3), rotations (k, 3, 3), half extents ``h1``) with one
    box (``c2``, ``R2``, ``h2``), all at once: (k,) bool. The separating-axis test on the 15 axes of each
    pair with the same products as one pair's (the 9 edge cross products that vanish, of parallel edges,
    are no axis: a zero row separates nothing); without the bounding-sphere test first (the caller's broad
    phase), which only ever saves work: boxes whose spheres are apart are separated along one of the axes.
    ~8x faster than a call per box from a few boxes on."""
    c1, R1 = np.asarray(c1, float), np.asarray(R1, float)
    R2 = np.asarray(R2, float)
    k = c1.shape[0]
    d = np.asarray(c2, float) - c1
    A, B = R1.transpose(0, 2, 1), R2.T  # rows: the boxes' axes
    crosses = np.cross(A[:, :, None, :], B[None, None, :, :]).reshape(k, 9, 3)
    axes = np.concatenate([A, np.broadcast_to(B, (k, 3, 3)), crosses], axis=1)
    norms = np.linalg.norm(axes, axis=-1)
    axis = norms > 1e-9
    axes = np.where(axis[..., None], axes / np.where(axis, norms, 1.0)[..., None], 0.0)
    r1 = np.abs(axes @ R1) @ np.asarray(h1, float)
    r2 = np.abs(axes @ R2) @ np.asarray(h2, float)
    apart = np.abs((axes @ d[:, :, None])[..., 0]) > r1 + r2
    return ~np.any(apart, axis=1)


@dataclass(frozen=True)
class Clash:
    """What the parcel's flight (or the arm) meets: the other party's name and the time after release [s]."""

    what: str
    time_s: float


def flight_clash(flight: FlightSample, size: np.ndarray, parts: Sequence[tuple[str, np.ndarray, pin.SE3]],
                 ground_z: float, margin: float = PARCEL_MARGIN_M) -> Clash | None:
    """The first fixture part (name, size, pose) or the ground the flying parcel (edge lengths ``size``)
    meets before the landing, or None."""
    h = 0.5 * np.asarray(size, float) + margin
    # broad phase: per part, the samples at which the two bounding spheres meet (obb_overlap's own first
    # test, vectorised; a hair wider so that rounding never drops a sample it would keep): the far parts of
    # a crowded scene (parcels on a table, in other bins) cost one array operation instead of one test each
    near = []
    for name, psize, pose in parts:
        reach = (float(np.linalg.norm(h)) + float(np.linalg.norm(0.5 * psize))) * (1.0 + 1e-9) + 1e-12
        d2 = np.sum((flight.positions - np.asarray(pose.translation)) ** 2, axis=1)
        mask = d2 <= reach * reach
        if mask.any():
            near.append((name, psize, pose, mask))
    # the ground: the box's lowest point, every sample at once; the parts are tested up to the first sample below
    lowest = flight.positions[:, 2] - np.sum(h * np.abs(flight.rotations[:, 2, :]), axis=1)
    below = np.flatnonzero(lowest < ground_z)
    k_ground = int(below[0]) if below.size else len(flight.times)
    # the first (sample, part) that overlaps, in time order, then in the parts' order: per part, its near
    # samples before the first found so far, all at once
    first: tuple[int, str] | None = None
    for name, psize, pose, mask in near:
        mask[k_ground if first is None else first[0]:] = False
        idx = np.flatnonzero(mask)
        if idx.size:
            hit = obb_overlaps(flight.positions[idx], flight.rotations[idx], h, np.asarray(pose.translation),
                               np.asarray(pose.rotation), 0.5 * psize)
            if hit.any():
                first = (int(idx[int(np.argmax(hit))]), str(name))
    if first is not None:
        return Clash(first[1], float(flight.times[first[0]]))
    return Clash("the ground", float(flight.times[k_ground])) if below.size else None


class _ParcelProbe:
    """The links of some arms (in a checker's geometry) and a box for the flying parcel in one geometry model:
    one :func:`pinocchio.computeCollisions` call places the links at a configuration and tests the box
    against each of them (coal's collide of the pair (link, box), with coal's default request, as a call of
    ``coal.collide`` per link would, without a Python call per link)."""

    def __init__(self, checker: CollisionChecker, arm_names: Sequence[str], box: coal.Box) -> None:
        src, model = checker.geometry, checker.model
        assert model is not None
        prefixes = tuple(f"{a}/" for a in arm_names)
        objs = src.geometryObjects
        links = [k for k, o in enumerate(objs) if o.parentJoint != 0 and o.name.startswith(prefixes)]
        self.names = [str(objs[k].name) for k in links]
        self.joints = [int(objs[k].parentJoint) for k in links]
        self.geom = pin.GeometryModel()
        for k in links:
            self.geom.addGeometryObject(objs[k])
        parcel = self.geom.addGeometryObject(pin.GeometryObject("parcel", 0, 0, pin.SE3.Identity(), box))
        for p in range(len(links)):
            self.geom.addCollisionPair(pin.CollisionPair(p, parcel))
        self.gdata = pin.GeometryData(self.geom)
        for p in range(len(links)):
            self.gdata.collisionRequests[p] = coal.CollisionRequest()
        self.parcel = self.geom.geometryObjects[parcel]
        self.model, self.data, self.checker = model, model.createData(), checker

    def hits(self, q: np.ndarray, rotation: np.ndarray, position: np.ndarray) -> list[int]:
        """The links (indices into ``names``) the box at (``rotation``, ``position``) meets with the arms at
        the checker's configuration ``q``, in order."""
        self.parcel.placement = pin.SE3(rotation, position)
        if not pin.computeCollisions(self.model, self.data, self.geom, self.gdata, self.checker._full(q), False):
            return []
        results = self.gdata.collisionResults
        return [p for p in range(len(self.names)) if results[p].isCollision()]


def arm_hits_parcel(checker: CollisionChecker, arm_names: Sequence[str], leg: Trajectory, flight: FlightSample,
                    size: np.ndarray, held_at: np.ndarray, outward: np.ndarray,
                    margin: float = PARCEL_MARGIN_M, pads_open: bool = False) -> Clash | None:
    """The first link of ``arm_names`` (in ``checker``'s geometry, at the post-release leg's configurations)
    that meets the flying parcel while the leg runs (at least ``AFTER_RELEASE_S``), or None.

    ``held_at`` (k, 3) is where the parcel's CoM would be, at the flight's times, if it were still held by
    the tool, ``outward`` (k, 3) the unit direction from the tool point to it. A parcel still in front of
    the face (its sideways offset from ``held_at`` within its circumradius) whose displacement has a
    negative ``outward`` component is pushed by the hand; otherwise it is tested against every link once it
    is ``SEPARATION_M`` away. With ``pads_open`` (a squeezing pad letting go: the simulation lets the parcel
    slide off the pad until the arm is apart from it), the tool's links (those on the arm's last joint) meet
    it only from the first sample at which none of them touches it on.
    """
    probe = _ParcelProbe(checker, arm_names, coal.Box(*(np.asarray(size, float) + 2 * margin)))
    footprint = 0.5 * float(np.linalg.norm(size))
    last = max(probe.joints, default=0)
    sliding = {p for p, j in enumerate(probe.joints) if pads_open and j == last}
    n = int(np.searchsorted(flight.times, max(AFTER_RELEASE_S, leg.duration), side="right"))
    if n == 0:
        return None
    Q = leg.at_time(np.minimum(flight.times[:n], leg.duration))[0]  # the leg at every sample, at once
    for k in range(n):
        t = float(flight.times[k])
        delta = flight.positions[k] - held_at[k]
        along = float(delta @ outward[k])
        if along < -1e-3 and float(np.linalg.norm(delta - along * outward[k])) < footprint:
            return Clash("the tool (it runs into the parcel after the release)", t)
        if float(np.linalg.norm(delta)) < SEPARATION_M:
            continue
        touching = False
        for p in probe.hits(Q[k], flight.rotations[k], flight.positions[k]):
            if p in sliding:
                touching = True
                continue
            return Clash(probe.names[p], t)
        if not touching:
            sliding = set()  # apart: from now on the tool meets the parcel too
    return None


def held_points(arm: Arm, tool_T_object: np.ndarray, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """At the arm's configurations ``Q`` (k, nq): where the parcel's CoM would be if the tool still held it at
    ``tool_T_object`` (k, 3), and the unit direction from the tool point to it (k, 3) — the ``held_at`` and
    ``outward`` of :func:`arm_hits_parcel` (one kinematics pass per configuration)."""
    model, data, frame = arm.model, arm.data, arm.tool_frame_id
    held, out = [], []
    for q in Q:
        pin.forwardKinematics(model, data, q)
        T_tool = pin.updateFramePlacement(model, data, frame).homogeneous
        p = (T_tool @ tool_T_object)[:3, 3]
        held.append(p)
        d = p - T_tool[:3, 3]
        out.append(d / max(math.sqrt(float(d @ d)), 1e-9))
    return np.array(held), np.array(out)


def release_flight(T_release: np.ndarray, twist: np.ndarray, inertia: np.ndarray, t_land: float,
                   size: np.ndarray, parts: Sequence[tuple[str, np.ndarray, pin.SE3]],
                   ground_z: float) -> tuple[FlightSample, str | None]:
    """The parcel's flight from the release to 5 ms before it lands, and why it is refused (it meets a fixture or
    the ground on the way) or None: the flight check of a one- and a two-arm release alike."""
    flight = flight_poses(T_release, twist, inertia, max(t_land - 0.005, 0.0))
    clash = flight_clash(flight, size, parts, ground_z)
    why = None if clash is None else f"the parcel's flight meets {clash.what} {clash.time_s:.2f} s after the release"
    return flight, why


def first_clear_leg(braking: Iterable[Trajectory], escapes: Iterable[Trajectory],
                    refusal: Callable[[Trajectory], str | None]) -> tuple[Trajectory | None, str | None]:
    """The first post-release leg ``refusal`` lets through — the braking legs first, the escape legs only when a
    braking leg ran into the parcel (the escapes only help arms in its way) — or (None, the first refusal)."""
    refusals: list[str] = []
    for legs in (braking, escapes):
        for leg in legs:
            why = refusal(leg)
            if why is None:
                return leg, None
            refusals.append(why)
        if not any(why.startswith(PARCEL_CLASH) for why in refusals):
            break
    return None, (refusals[0] if refusals else None)


def release_key(state: JointState) -> bytes:
    """The exact bytes of a release state (q, q̇): the key its checked post-release leg is kept under."""
    return np.concatenate([state.q, state.qd]).tobytes()


class ReleaseClearance:
    """Accepts or refuses release candidates of one toss (see the module doc); built once per toss step.

    Args:
        arm: The throwing :class:`~impactctl.robot.model.Arm`.
        arm_name: Its name in the cell.
        held_checker: Validity checker of the arm with the parcel held (the sequencer's), or None.
        free_checker: The same world without the held parcel (the arm after the release), or None.
        fixtures: Fixture and free-object geometry (``parts()``) the parcel's flight must clear.
        ground_z: Height of the ground plane [m].
        size: Parcel edge lengths [m]; inertia: its principal moments [kg m^2]; mass: its mass [kg].
        tool_T_object: The parcel's pose in the tool frame (4x4).
        a_brake: Joint decelerations of the braking leg [rad/s^2].
        target_z: Landing height [m].
    """

    def __init__(self, arm: Arm, arm_name: str, held_checker: CollisionChecker | None,
                 free_checker: CollisionChecker | None, fixtures: Sequence[Fixture], ground_z: float,
                 size: np.ndarray, inertia: np.ndarray, tool_T_object: np.ndarray, a_brake: np.ndarray,
                 target_z: float, mass: float) -> None:
        self.arm, self.arm_name = arm, arm_name
        self.held_checker, self.free_checker = held_checker, free_checker
        self.parts = [p for f in fixtures for p in f.parts()]
        self.ground_z = float(ground_z)
        self.size, self.inertia = np.asarray(size, float), np.asarray(inertia, float)
        self.tool_T_object = np.asarray(tool_T_object, float)
        self.a_brake = np.asarray(a_brake, float)
        self.target_z = float(target_z)
        self._chosen: dict[bytes, Trajectory] = {}  # accepted release state -> its post-release leg
        self._flights: dict[bytes, FlightSample] = {}  # accepted release state -> the parcel's flight
        self.loaded = loaded_model(arm, [HeldLoad(arm_name, float(mass), self.inertia, self.tool_T_object)])

    def refusal(self, state: JointState, T_release: np.ndarray, twist: np.ndarray, t_land: float) -> str | None:
        """None when the release state is clear, else what collides with what; the post-release leg of an
        accepted state is :meth:`leg_after`."""
        if self.held_checker is not None and not self.held_checker.is_valid(state.q):
            return f"release state in collision: {self.held_checker.first_collision(state.q)}"
        why = self._arrival_refusal(state)
        if why is not None:
            return why
        lim = self.arm.limits
        if lim.tau_max is not None:  # the joints must hold the moving arm and parcel with torque to spare
            h = np.abs(holding_torque(self.loaded, state))
            budget = TORQUE_FRACTION * np.asarray(lim.tau_max, float)
            if np.any(h > budget):
                k = int(np.argmax(h / budget))
                return (f"the release state needs {h[k]:.0f} N m at {lim.names[k]} without accelerating "
                        f"(budget {budget[k]:.0f} N m)")
        flight, why = release_flight(T_release, twist, self.inertia, t_land, self.size, self.parts, self.ground_z)
        if why is not None:
            return why
        leg, why = first_clear_leg(self._braking_legs(state), self._escapes(state),
                                   lambda leg: self._leg_refusal(leg, flight))
        if leg is not None:
            self._chosen[release_key(state)] = leg
            self._flights[release_key(state)] = flight
        return why

    def _arrival_refusal(self, state: JointState) -> str | None:
        """Why no leg can arrive at the moving release ``state`` (None: it may): every motion into it passes
        through q − q̇ t + O(t²) just before (the O(t²) is ½ q̈_max t², at most 9 mrad at 30 ms for the
        Panda), so the arm and the held parcel must be clear there for ``ARRIVAL_S`` (checked every
        ``CHECK_PERIOD_S``). A release whose parcel is still passing through a container's wall cannot be
        reached (the planner's leg into it only times out)."""
        if self.held_checker is None:
            return None
        q, qd = np.asarray(state.q, float), np.asarray(state.qd, float)
        for t in CHECK_PERIOD_S * np.arange(1, int(round(ARRIVAL_S / CHECK_PERIOD_S)) + 1):
            if not self.held_checker.is_valid(q - qd * t):
                return (f"the arm cannot arrive at the release state: {1e3 * t:.0f} ms before it "
                        f"{self.held_checker.first_collision(q - qd * t)}")
        return None

    def leg_after(self, state: JointState) -> Trajectory | None:
        """The accepted post-release leg of a release ``state`` :meth:`refusal` let through (None: not
        checked here, the planner's plain braking leg)."""
        return self._chosen.get(release_key(state))

    def flow_check(self, state: JointState) -> Callable[[Trajectory], str | None] | None:
        """The check of a motion that flows on from an accepted release ``state`` without stopping (the next
        step's legs, planned from the moving release state): None when it lets the flying parcel go (the
        tool out of its way, no link meeting it, :func:`arm_hits_parcel`), else why not; None for a state
        :meth:`refusal` did not accept or without the planner's world."""
        flight = self._flights.get(release_key(state))
        if flight is None or self.free_checker is None:
            return None

        def refusal(after: Trajectory) -> str | None:
            clash = self._arm_clash(after, flight)
            return None if clash is None else f"{PARCEL_CLASH}, {clash.what} meets the flying parcel " \
                                               f"({clash.time_s:.2f} s)"

        return refusal

    def way_on_clear(self, state: JointState, leg: Trajectory) -> bool:
        """Whether a leg flowing on from an accepted release ``state`` lets the flying parcel go
        (:meth:`flow_check`) and is collision-free in the world without the parcel every ``CHECK_PERIOD_S``
        (True without the planner's world: nothing known against it)."""
        check = self.flow_check(state)
        if check is None or self.free_checker is None:
            return self.free_checker is None
        return check(leg) is None and leg_collision(leg, self.free_checker, CHECK_PERIOD_S) is None

    def _braking_legs(self, state: JointState) -> Iterator[Trajectory]:
        """Plain braking first, then gentler braking (``GENTLE_FRACTION``: less torque, and a face under a
        rising parcel brakes slower than gravity brakes the parcel)."""
        yield braking_trajectory(state, self.a_brake)
        if self.free_checker is not None:
            yield braking_trajectory(state, GENTLE_FRACTION * np.asarray(self.arm.limits.a_max, float))

    def _escapes(self, state: JointState) -> Iterator[Trajectory]:
        """Escape legs (:mod:`impactctl.planning.escape`) sliding the face out of the parcel's way, for every
        separation (gentlest first) and direction."""
        if self.free_checker is None:
            return
        M = self.arm.fk(state.q)
        normal = np.asarray(M.rotation) @ self.tool_T_object[:3, 3]
        lateral_m = 0.5 * float(np.linalg.norm(self.size)) + HAND_RADIUS_M
        sliding = braking_relative(self.arm, state, self.tool_T_object, self.a_brake)
        for separation in ESCAPE_SEPARATIONS:
            for d in escape_directions(normal, sliding):
                leg = escape_leg(self.arm, state, self.tool_T_object, self.a_brake, d, separation, lateral_m)
                if leg is not None:
                    yield leg

    def _leg_refusal(self, leg: Trajectory, flight: FlightSample) -> str | None:
        """Why a post-release leg is no option: a position limit, the torque budget (the arm alone,
        :mod:`impactctl.planning.torque`), the flying parcel, or the world."""
        lim = self.arm.limits
        lo, hi = leg.position_extrema()
        if np.any(lo < lim.q_min) or np.any(hi > lim.q_max):
            k = int(np.flatnonzero((lo < lim.q_min) | (hi > lim.q_max))[0])
            return f"the arm cannot brake before the position limit of {lim.names[k]}"
        if self.free_checker is None:
            return None
        excess = torque_excess([self.arm], leg)
        if excess is not None:
            return f"braking after the release: {excess}"
        clash = self._arm_clash(leg, flight)
        if clash is not None:
            return f"{PARCEL_CLASH}, {clash.what} meets the flying parcel ({clash.time_s:.2f} s)"
        hit = leg_collision(leg, self.free_checker, CHECK_PERIOD_S)
        if hit is not None:
            return f"braking after the release: {hit.what}"
        return None

    def _arm_clash(self, leg: Trajectory, flight: FlightSample) -> Clash | None:
        assert self.free_checker is not None
        Q = leg.at_time(np.minimum(np.asarray(flight.times, float), leg.duration))[0]
        held, out = held_points(self.arm, self.tool_T_object, Q)
        return arm_hits_parcel(self.free_checker, [self.arm_name], leg, flight, self.size, held, out)
