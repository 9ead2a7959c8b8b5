"""Where a tossed parcel comes to rest after it lands, and whether that rest is inside its container.

The toss lands the CoM at the target plane (eq. 9); a target at a container's opening is above the floor,
and the parcel still moves on. The prediction (world frame, SI units) is the *farthest* rest, from the
landing position ``p_l`` and velocity ``v_l`` (horizontal part ``v_h``, speed ``s = |v_h|``):

1. **Drop** to the surface underneath (:func:`impactctl.scene.support_height`; the CoM at rest sits
   ``h`` above it, the vertical half extent in the landing orientation): ballistic (eq. 9) through the
   height ``Δz = z_l − z_rest``, touching down after ``t_d = (√(v_z² + 2 g Δz) − |v_z|) / g``,
   ``s t_d`` further on.
2. **Slide** along ``v_h`` with the parcel's Coulomb friction ``μ`` (the parcel–support value the simulation
   uses): ``d = s² / (2 μ g)``. The touchdown impact is not counted as braking: a parcel landing tilted
   meets the floor with an edge and tumbles over it, keeping much of its horizontal speed (the simulated
   rests lie 0.03–0.23 m beyond the landing at 1.5–1.7 m/s; ``d`` is 0.20–0.25 m there).
3. **Stops**: the slide ends where the parcel's footprint (in its landing orientation) meets the inside of
   a wall of the container it lands in, or where the parcel (swept along its path, :func:`obb_overlap`)
   meets an object already in the world (a parcel sorted before, at *its* predicted rest pose), at the
   speed ``√(s² − 2 μ g x)`` left after sliding ``x``.

A landing into a container is refused (:meth:`RestCheck.refusal`, applied to every release candidate
before the clearance checks) when the parcel meets a wall with more than ``WALL_ENERGY_FRACTION`` of the
kinetic energy that lifts its CoM from its lowest rest over the rim, ½ v² > f g (z_rim − z_rest), or an
object with more than ``OBJECT_ENERGY_FRACTION`` of it (a parcel lying there, against a wall, is a ramp).
Whatever it runs into, a parcel cannot rise over the rim without that energy: a necessary condition, far
from a sufficient one (a vertical wall turns none of the motion into height; the slide's speed ignores the
touchdown's braking). So a landing this bound refuses is **settled in the contact simulation**
(:func:`impactctl.skills.toss_probe.settle`: the container's floor and walls, the parcels already lying in it
as the bodies they are, each laid on its face nearest down where the plan put it), as landed and with its
horizontal velocity 5 % faster and turned ±5° (``SETTLE_VARIANTS``); the refusal stands unless in every one
all parcels come to rest inside and the tossed one's CoM, wherever its footprint meets a wall (falling from
the landing or after its touchdown), stays half its smallest edge below the rim (:func:`settling_problem`).
Throughput benchmark, seeds 7 and 9: every quick release the bound refused stayed in when re-simulated in
the whole cell, its CoM rising at the walls to 0.04–0.07 m (the rim 0.11 m over the floor). A landing the
bound lets through is not simulated (plans unchanged where the bound accepts). The toss then chooses another
release (a steeper or slower throw, a release nearer the target); when every release is refused for its
rest, the toss takes the best one without the check and warns. The prediction is reported as
``predicted_rest_position`` next to the measured ``rest_position`` (:mod:`impactctl.skills.toss_outcome`);
the plan puts the parcel there for the steps that follow.

**Touchdown rebound.** A parcel landing tilted meets the floor with an edge: the impact turns it flat, and the
second edge's impact turns the rotation back into an upward rebound of the CoM far larger than the material's
restitution gives (measured: 0.3–1.3 m/s up from 2.1–3.2 m/s down at tilts of 23–45°, restitution 0.1), keeping
85–100 % of the horizontal speed; a rebound flight that reaches a wall goes over it when its energy suffices.
:func:`touchdown_rebound` computes that flight with the simulation's own contact model (the parcel alone on a
floor plate at the support's height, PyBullet's 1 ms steps, the parcel's friction and restitution, the plate's
1 and 1 as in :mod:`impactctl.sim.world`), and :meth:`RestCheck.refusal` refuses a landing whose rebound flight
meets a container's wall (the footprint at the inner face) with its CoM's flight from there rising to the rim,
z + max(v_z, 0)² / (2 g) ≥ z_rim (over the floor): a vertical wall turns none of the horizontal motion into
height, but a parcel whose CoM comes over the rim's edge tips over it, outward. The prediction of the rest is
unchanged (the slide); the angular velocity at landing is not passed (taken as zero: at the one landing
measured both ways the rebound was 1.30 m/s with the spin, 1.35 m/s without).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from impactctl import scene
from impactctl.skills.ballistics import G
from impactctl.skills.toss_clearance import obb_overlap
from impactctl.skills.toss_probe import (
    PROBE_DT_S,
    REBOUND_HORIZON_S,
    Body,
    Lying,
    Rebound,
    Settling,
    settle,
    touchdown_rebound,
)
from impactctl.spatial import pose_to_matrix

#: A parcel may meet a container's wall (inside) with at most this fraction of the kinetic energy that would
#: lift its CoM from its lowest rest over the rim, ½ v² ≤ f g (z_rim − z_rest): a vertical wall turns none of
#: the motion into height, the parcel stops there.
WALL_ENERGY_FRACTION = 1.0
#: The same for meeting an object already in the container: a parcel lying there is a ramp, which turns part
#: of the motion into height.
OBJECT_ENERGY_FRACTION = 0.5
#: How every refusal of :meth:`RestCheck.refusal` starts.
REFUSAL = "the parcel landing at"
#: Spacing of the samples of the parcel's path from the landing plane to its rest [m].
PATH_STEP_M = 0.01
#: A landing the energy bound refuses is settled in the contact simulation as landed and with its horizontal
#: velocity (factor, turn [deg]) varied so: the refusal stands unless every one stays in (module doc).
SETTLE_VARIANTS = ((1.0, 0.0), (1.05, 5.0), (1.05, -5.0))
#: ... its CoM rising at a wall to within this fraction of the parcel's smallest edge of the rim counts as
#: leaving, and a footprint within ``WALL_CONTACT_M`` [m] of a wall's inner face as meeting it.
RIM_MARGIN_FRACTION = 0.5
WALL_CONTACT_M = 0.005


class ObjectSpecLike(Protocol):
    """A task file's object (:class:`impactctl.taskfile.models.ObjectSpec`): what the slide needs of it."""

    @property
    def size(self) -> Any: ...

    @property
    def friction(self) -> float: ...

    @property
    def restitution(self) -> float: ...

    @property
    def mass(self) -> float: ...

    def principal_inertia(self) -> tuple[float, float, float]: ...


class ObjectStateLike(Protocol):
    """The sequencer's state of an object (:class:`impactctl.skills.base.ObjectState`)."""

    @property
    def pose(self) -> Any: ...

    @property
    def held_by(self) -> tuple[str, ...]: ...


@dataclass(frozen=True)
class Container:
    """The inside of an open container: its frame (4x4, at the centre of the inner floor's top face), the
    inner half extents (x, y) [m], the height of its rim above the floor [m] and its name."""

    name: str
    frame: np.ndarray
    inner_half: np.ndarray
    depth: float

    def local(self, point: np.ndarray) -> np.ndarray:
        """``point`` [m] (world) in the container frame."""
        return self.frame[:3, :3].T @ (np.asarray(point, float) - self.frame[:3, 3])


@dataclass(frozen=True)
class Stop:
    """What ends a parcel's slide before friction does: a wall (``what``: the container's name) or an object
    already in the world (its name), and the parcel's horizontal speed when it meets it [m/s]."""

    what: str
    speed: float


@dataclass(frozen=True)
class RestPrediction:
    """Where a landed parcel comes to rest at the farthest (module doc): the CoM at touchdown [m], its
    horizontal speed then [m/s], the slide length on the floor [m], the CoM at rest [m], the path from the
    landing to the rest (CoM positions, (k, 3) [m]), the container it lands in (None: not over one) and what
    stops it (None: friction alone)."""

    touchdown: np.ndarray
    speed: float
    slide_m: float
    rest: np.ndarray
    path: np.ndarray
    container: Container | None
    stop: Stop | None


@dataclass(frozen=True)
class Obstacle:
    """An object already in the world that a sliding parcel may run into: name, pose (4x4), size [m] and, for
    the settling probe (:func:`impactctl.skills.toss_probe.settle`), its body (None: a static box there)."""

    name: str
    pose: np.ndarray
    size: np.ndarray
    body: Body | None = None


def container_under(point: np.ndarray, fixtures: Mapping[str, scene.FixtureLike]) -> Container | None:
    """The container whose inside is straight below ``point`` [m] (within its inner footprint, above its floor),
    or None."""
    p = np.asarray(point, float)
    for name, fx in fixtures.items():
        if fx.kind != "container" or fx.wall is None:
            continue
        T = pose_to_matrix(fx.pose)
        size, wall = np.asarray(fx.size, float), float(fx.wall)
        frame = T.copy()
        frame[:3, 3] = T[:3, 3] + T[:3, :3] @ np.array([0.0, 0.0, -0.5 * size[2] + wall])
        box = Container(str(name), frame, 0.5 * size[:2] - wall, float(size[2]) - wall)
        local = box.local(p)
        if np.all(np.abs(local[:2]) <= box.inner_half) and local[2] >= 0.0:
            return box
    return None


def footprint_half(rotation: np.ndarray, size: np.ndarray, frame: np.ndarray) -> np.ndarray:
    """Half extents (x, y) [m] of a box (edge lengths ``size``, orientation ``rotation``) along ``frame``'s
    horizontal axes."""
    R = frame[:3, :3].T @ np.asarray(rotation, float)
    return (np.abs(R) @ (0.5 * np.asarray(size, float)))[:2]


def predict_rest(landing_position: np.ndarray, landing_velocity: np.ndarray, rotation: np.ndarray,
                 size: np.ndarray, friction: float, fixtures: Mapping[str, scene.FixtureLike],
                 obstacles: Sequence[Obstacle] = ()) -> RestPrediction:
    """Where a parcel landing at ``landing_position`` [m] with ``landing_velocity`` [m/s] in orientation
    ``rotation`` comes to rest at the farthest (drop, slide, walls, ``obstacles``: module doc);
    ``friction``: the parcel's against its support."""
    p, v = np.asarray(landing_position, float), np.asarray(landing_velocity, float)
    size = np.asarray(size, float)
    z_rest = scene.rest_height(p, scene.vertical_half_extent(rotation, size), fixtures)
    vz = min(float(v[2]), 0.0)
    t_drop = (float(np.sqrt(vz * vz + 2.0 * G * max(float(p[2]) - z_rest, 0.0))) - abs(vz)) / G
    v_h = np.array([v[0], v[1], 0.0])
    s = float(np.linalg.norm(v_h))
    direction = v_h / s if s > 1e-12 else np.zeros(3)
    drift = s * t_drop
    slide = s * s / (2.0 * friction * G) if friction > 0.0 else (np.inf if s > 0.0 else 0.0)
    box = container_under(p, fixtures)
    room = np.inf if box is None or s == 0.0 else _room(box, p, direction, footprint_half(rotation, size, box.frame))
    travel = min(drift + slide, room)
    if not np.isfinite(travel):
        travel = drift  # frictionless and nothing stops it: reported at the touchdown
    # the path, every PATH_STEP_M: falling while x < drift, then on the floor; its speed sqrt(s² − 2 μ g x)
    x = np.linspace(0.0, travel, max(2, int(np.ceil(travel / PATH_STEP_M)) + 1))
    t = np.where(x < drift, x / max(s, 1e-12), t_drop)
    z = np.maximum(p[2] + vz * t - 0.5 * G * t * t, z_rest)
    path = np.column_stack([p[0] + x * direction[0], p[1] + x * direction[1], z])
    speed = np.sqrt(np.maximum(s * s - 2.0 * friction * G * np.maximum(x - drift, 0.0), 0.0))
    stop = None if room > drift + slide else Stop("" if box is None else box.name, float(speed[-1]))
    h = 0.5 * size  # touching a parcel at rest is no harm, running into it is
    R = np.asarray(rotation, float)
    for ob in obstacles:
        c, Rb, hb = ob.pose[:3, 3], ob.pose[:3, :3], 0.5 * ob.size
        reach = float(np.linalg.norm(h) + np.linalg.norm(hb))
        near = np.flatnonzero(np.sum((path - c) ** 2, axis=1) <= reach * reach)  # bounding spheres first
        hit = next((int(k) for k in near if obb_overlap(path[k], R, h, c, Rb, hb)), None)
        if hit is not None:
            stop = Stop(ob.name, float(speed[hit]))
            path, speed = path[:max(hit, 1)], speed[:max(hit, 1)]
    rest = path[-1].copy()
    rest[2] = z_rest
    touchdown = np.array([p[0] + drift * direction[0], p[1] + drift * direction[1], z_rest])
    return RestPrediction(touchdown, s, max(float(np.linalg.norm(rest[:2] - touchdown[:2])), 0.0)
                          if travel > drift else 0.0, rest, path, box, stop)


def _room(box: Container, start: np.ndarray, direction: np.ndarray, half: np.ndarray) -> float:
    """How far [m] a footprint of half extents ``half`` at ``start`` moves along ``direction`` before touching
    one of ``box``'s walls (0 when it already does)."""
    local = box.local(start)[:2]
    d = (box.frame[:3, :3].T @ direction)[:2]
    room = float("inf")
    for k in range(2):
        if abs(d[k]) > 1e-12:
            limit = (box.inner_half[k] - half[k]) * np.sign(d[k])
            room = min(room, (limit - local[k]) / d[k])
    return max(room, 0.0)


def rebound_at_wall(box: Container, rebound: Rebound, size: np.ndarray) -> tuple[float, float] | None:
    """Where ``rebound`` first meets a wall of ``box`` (its footprint at the inner face): the height over the
    floor [m] its CoM's flight from there rises to, z + max(v_z, 0)² / (2 g), and its horizontal distance from
    the rebound's start [m]; None when it meets none."""
    for pos, vel, R in zip(rebound.positions, rebound.velocities, rebound.rotations, strict=True):
        local = box.local(pos)
        if np.any(np.abs(local[:2]) + footprint_half(R, size, box.frame) > box.inner_half):
            apex = float(local[2]) + max(float(vel[2]), 0.0) ** 2 / (2.0 * G)
            return apex, float(np.linalg.norm(pos[:2] - rebound.positions[0, :2]))
    return None


class RestCheck:
    """Refuses release candidates whose parcel would not come to rest inside its container (module doc).

    Args:
        size: Parcel edge lengths [m]; friction: its coefficient against the support.
        fixtures: The task's fixtures (containers, tables).
        obstacles: Objects already in the world (their predicted or known poses) that stop a sliding parcel.
        wall_fraction, object_fraction: ``WALL_ENERGY_FRACTION`` and ``OBJECT_ENERGY_FRACTION`` by default.
        body: The parcel's mass, inertia, friction and restitution for its touchdown's rebound
            (:func:`touchdown_rebound`) and its settling (:func:`impactctl.skills.toss_probe.settle`); None:
            neither is simulated.
        settling: Whether the energy bound's refusals are settled in the contact simulation (with ``body``);
            False: the bound's refusals stand.
    """

    def __init__(self, size: np.ndarray, friction: float, fixtures: Mapping[str, scene.FixtureLike],
                 obstacles: Sequence[Obstacle] = (), wall_fraction: float = WALL_ENERGY_FRACTION,
                 object_fraction: float = OBJECT_ENERGY_FRACTION, body: Body | None = None,
                 settling: bool = True) -> None:
        self.size = np.asarray(size, float)
        self.body, self.settling = body, bool(settling)
        self.friction = float(friction)
        self.fixtures, self.obstacles = fixtures, tuple(obstacles)
        self.wall_fraction, self.object_fraction = float(wall_fraction), float(object_fraction)

    def predict(self, landing_position: np.ndarray, landing_velocity: np.ndarray,
                rotation: np.ndarray) -> RestPrediction:
        """:func:`predict_rest` of this parcel among the obstacles."""
        return predict_rest(landing_position, landing_velocity, rotation, self.size, self.friction, self.fixtures,
                            self.obstacles)

    def refusal(self, landing_position: np.ndarray, landing_velocity: np.ndarray,
                rotation: np.ndarray) -> str | None:
        """None when a landing into a container comes to rest inside it: its touchdown's rebound does not rise
        over a wall, and it meets a wall or an object on the way with less than ``wall_fraction`` /
        ``object_fraction`` of the energy that lifts its CoM over the rim or, when it meets one with more, it
        stays in when settled in the contact simulation (``settling``, module doc); else why not (landings not
        over a container: None)."""
        if not (np.all(np.isfinite(landing_position)) and np.all(np.isfinite(landing_velocity))
                and np.all(np.isfinite(rotation))):
            return (f"{REFUSAL} a non-finite state (position {np.asarray(landing_position).tolist()}, velocity "
                    f"{np.asarray(landing_velocity).tolist()}) cannot be checked")
        pred = self.predict(landing_position, landing_velocity, rotation)
        box, stop = pred.container, pred.stop
        if box is not None and self.body is not None:
            why = self._rebound_refusal(box, pred, landing_position, landing_velocity, rotation)
            if why is not None:
                return why
        if box is None or stop is None:
            return None
        wall = stop.what == box.name
        fraction = self.wall_fraction if wall else self.object_fraction
        lift = box.depth - 0.5 * float(np.min(self.size))  # the CoM's rise from its lowest rest to the rim [m]
        v_max = float(np.sqrt(2.0 * fraction * G * max(lift, 0.0)))
        if stop.speed <= v_max:
            return None
        settled = self.body is not None and self.settling
        unsettled: str | None = None
        if settled:  # the bound refuses: the contact simulation decides (module doc)
            unsettled = self._settling_refusal(box, landing_position, landing_velocity, rotation)
            if unsettled is None:
                return None
        what = f"a wall of {box.name}" if wall else stop.what
        return (f"{REFUSAL} {pred.speed:.2f} m/s horizontally would meet {what} at {stop.speed:.2f} m/s "
                f"(> {v_max:.2f} m/s, {fraction:.0%} of the energy that lifts it over the rim of "
                f"{box.name}) {float(np.linalg.norm(pred.rest[:2] - np.asarray(landing_position, float)[:2])):.2f} m "
                "after its landing" + (f", and in the contact simulation {unsettled}" if settled else ""))

    def _settling_refusal(self, box: Container, landing_position: np.ndarray, landing_velocity: np.ndarray,
                          rotation: np.ndarray) -> str | None:
        """What goes wrong when the landing and each of its ``SETTLE_VARIANTS`` settle in ``box`` among the
        parcels lying in it (:func:`settling_problem`), or None when every one stays in (module doc)."""
        assert self.body is not None
        parts = [b for b in scene.scene_boxes(self.fixtures) if b.fixture == box.name]
        lying: list[Lying] = []
        for ob in self.obstacles:
            inside = container_under(ob.pose[:3, 3], self.fixtures)
            if inside is None or inside.name != box.name:
                continue
            if ob.body is None:  # no body known: a static box where it is
                parts.append(scene.SceneBox(ob.name, ob.name, np.asarray(ob.size, float), ob.pose))
            else:
                lying.append(Lying(ob.name, ob.body, ob.pose))
        v = np.asarray(landing_velocity, float)
        for gain, turn_deg in SETTLE_VARIANTS:
            c, s = np.cos(np.radians(turn_deg)), np.sin(np.radians(turn_deg))
            v_k = np.array([gain * (c * v[0] - s * v[1]), gain * (s * v[0] + c * v[1]), v[2]])
            run = settle(self.body, np.asarray(landing_position, float), v_k, rotation, parts, lying)
            why = settling_problem(box, run, self.size, RIM_MARGIN_FRACTION * float(np.min(self.size)))
            if why is not None:
                return why if gain == 1.0 and turn_deg == 0.0 else \
                    f"{why} (landing {gain - 1.0:+.0%} faster, turned {turn_deg:+g} deg)"
        return None


    def _rebound_refusal(self, box: Container, pred: RestPrediction, landing_position: np.ndarray,
                         landing_velocity: np.ndarray, rotation: np.ndarray) -> str | None:
        """Why the touchdown's rebound flight leaves ``box`` over a wall (module doc), or None."""
        assert self.body is not None
        floor_z = float(box.frame[2, 3])  # the container's inner floor (its frame is level: a container stands)
        rebound = touchdown_rebound(self.body, landing_position, landing_velocity, rotation, floor_z)
        met = rebound_at_wall(box, rebound, self.size)
        if met is None or met[0] < box.depth:
            return None
        apex, after = met
        v_up = float(np.max(rebound.velocities[:, 2]))
        return (f"{REFUSAL} {pred.speed:.2f} m/s horizontally would rebound at {v_up:.2f} m/s from its "
                f"touchdown and meet a wall of {box.name} {after:.2f} m on in the air, its CoM rising to "
                f"{apex:.3f} m over the floor, over the rim ({box.depth:.3f} m)")


def settling_problem(box: Container, run: Settling, size: np.ndarray, margin: float) -> str | None:
    """What keeps the settled landing ``run`` (:func:`impactctl.skills.toss_probe.settle`) from counting as
    staying in ``box``: not still at the horizon, a parcel's CoM at rest outside the inner footprint or above
    the rim, or the tossed parcel's CoM rising, where its footprint meets a wall, to within
    ``margin`` [m] of the rim, z + max(v_z, 0)² / (2 g) ≥ depth − margin; None when nothing does."""
    if not run.still:
        return "does not come to rest within the probe's horizon"
    for name, end in [("it", run.positions[-1])] + [(k, e) for k, e in run.lying_ends.items()]:
        local = box.local(end)
        if np.any(np.abs(local[:2]) > box.inner_half) or local[2] > box.depth:
            return f"{name} comes to rest outside {box.name}"
    for pos, vel, R in zip(run.positions, run.velocities, run.rotations, strict=True):
        local = box.local(pos)
        if np.any(np.abs(local[:2]) + footprint_half(R, size, box.frame) >= box.inner_half - WALL_CONTACT_M):
            apex = float(local[2]) + max(float(vel[2]), 0.0) ** 2 / (2.0 * G)
            if apex >= box.depth - margin:
                return (f"its CoM rises to {apex:.3f} m over the floor at a wall of {box.name} (rim "
                        f"{box.depth:.3f} m, margin {margin:.3f} m)")
    return None


def body_of(spec: ObjectSpecLike) -> Body:
    """The :class:`Body` of a task file's object (size, mass, principal inertia, friction, restitution)."""
    size = np.asarray(spec.size, float)
    inertia = tuple(float(i) for i in spec.principal_inertia())
    return Body((float(size[0]), float(size[1]), float(size[2])), float(spec.mass),
                (inertia[0], inertia[1], inertia[2]), float(spec.friction), float(spec.restitution))


def rest_check(fixtures: Mapping[str, scene.FixtureLike], objects: Mapping[str, ObjectSpecLike],
               world: Mapping[str, ObjectStateLike], name: str) -> RestCheck:
    """The :class:`RestCheck` of tossing ``name`` (its task-file spec in ``objects``) into the world of
    ``world`` (the sequencer's object states): every other object not held is an obstacle, at its pose."""
    spec = objects[name]
    obstacles = [Obstacle(other, st.pose.as_matrix(), np.asarray(objects[other].size, float), body_of(objects[other]))
                 for other, st in world.items() if other != name and not st.held_by and other in objects]
    return RestCheck(np.asarray(spec.size, float), float(spec.friction), fixtures, obstacles, body=body_of(spec))


__all__ = ["OBJECT_ENERGY_FRACTION", "PATH_STEP_M", "PROBE_DT_S", "REBOUND_HORIZON_S", "REFUSAL",
           "RIM_MARGIN_FRACTION", "SETTLE_VARIANTS", "WALL_CONTACT_M", "WALL_ENERGY_FRACTION", "Body", "Container",
           "Obstacle", "Rebound", "RestCheck", "RestPrediction", "Stop", "body_of", "container_under",
           "footprint_half", "predict_rest", "rebound_at_wall", "rest_check", "settling_problem",
           "touchdown_rebound"]
