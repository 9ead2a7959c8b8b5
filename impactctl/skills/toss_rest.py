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
Whatever it runs into, a parcel cannot rise over the rim without that energy. The toss then chooses another
release (a steeper or slower throw, a release nearer the target); when every release is refused for its
rest, the toss takes the best one without the check and warns. The prediction is reported as
``predicted_rest_position`` next to the measured ``rest_position`` (:mod:`impactctl.skills.toss_outcome`);
the plan puts the parcel there for the steps that follow.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from impactctl import scene
from impactctl.skills.ballistics import G
from impactctl.skills.toss_clearance import obb_overlap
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


class ObjectSpecLike(Protocol):
    """A task file's object (:class:`impactctl.taskfile.models.ObjectSpec`): what the slide needs of it."""

    @property
    def size(self) -> Any: ...

    @property
    def friction(self) -> float: ...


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
    """An object already in the world that a sliding parcel may run into: name, pose (4x4), size [m]."""

    name: str
    pose: np.ndarray
    size: np.ndarray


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


class RestCheck:
    """Refuses release candidates whose parcel would not come to rest inside its container (module doc).

    Args:
        size: Parcel edge lengths [m]; friction: its coefficient against the support.
        fixtures: The task's fixtures (containers, tables).
        obstacles: Objects already in the world (their predicted or known poses) that stop a sliding parcel.
        wall_fraction, object_fraction: ``WALL_ENERGY_FRACTION`` and ``OBJECT_ENERGY_FRACTION`` by default.
    """

    def __init__(self, size: np.ndarray, friction: float, fixtures: Mapping[str, scene.FixtureLike],
                 obstacles: Sequence[Obstacle] = (), wall_fraction: float = WALL_ENERGY_FRACTION,
                 object_fraction: float = OBJECT_ENERGY_FRACTION) -> None:
        self.size = np.asarray(size, float)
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
        """None when a landing into a container comes to rest inside it, meeting a wall or an object on the way
        with less than ``wall_fraction`` / ``object_fraction`` of the energy that lifts its CoM over the rim;
        else why not (landings not over a container: None)."""
        pred = self.predict(landing_position, landing_velocity, rotation)
        box, stop = pred.container, pred.stop
        if box is None or stop is None:
            return None
        wall = stop.what == box.name
        fraction = self.wall_fraction if wall else self.object_fraction
        lift = box.depth - 0.5 * float(np.min(self.size))  # the CoM's rise from its lowest rest to the rim [m]
        v_max = float(np.sqrt(2.0 * fraction * G * max(lift, 0.0)))
        if stop.speed <= v_max:
            return None
        what = f"a wall of {box.name}" if wall else stop.what
        return (f"{REFUSAL} {pred.speed:.2f} m/s horizontally would meet {what} at {stop.speed:.2f} m/s "
                f"(> {v_max:.2f} m/s, {fraction:.0%} of the energy that lifts it over the rim of "
                f"{box.name}) {float(np.linalg.norm(pred.rest[:2] - np.asarray(landing_position, float)[:2])):.2f} m "
                "after its landing")


def rest_check(fixtures: Mapping[str, scene.FixtureLike], objects: Mapping[str, ObjectSpecLike],
               world: Mapping[str, ObjectStateLike], name: str) -> RestCheck:
    """The :class:`RestCheck` of tossing ``name`` (its task-file spec in ``objects``) into the world of
    ``world`` (the sequencer's object states): every other object not held is an obstacle, at its pose."""
    spec = objects[name]
    obstacles = [Obstacle(other, st.pose.as_matrix(), np.asarray(objects[other].size, float))
                 for other, st in world.items() if other != name and not st.held_by and other in objects]
    return RestCheck(np.asarray(spec.size, float), float(spec.friction), fixtures, obstacles)


__all__ = ["OBJECT_ENERGY_FRACTION", "PATH_STEP_M", "REFUSAL", "WALL_ENERGY_FRACTION", "Container", "Obstacle",
           "RestCheck", "RestPrediction", "Stop", "container_under", "footprint_half", "predict_rest", "rest_check"]
