"""The static world of a task as boxes: fixtures split into collision boxes, and the ground.

One decomposition, one pose convention, used by the planner's collision model
(:mod:`impactctl.robot.collision`), the simulation (:mod:`impactctl.sim.world`) and ``validate``:

* A fixture's pose is the world pose of the centre of its **outer bounding box** (as in the task file).
* ``kind: box`` is one box. ``kind: container`` (open top) is a floor plate of thickness ``wall`` at the
  bottom of the bounding box and four walls of height ``size_z - wall`` standing on it; the ±x walls span
  the full depth, the ±y walls fit between them. The five boxes do not overlap and fill exactly the
  container's walls and floor.
* The **ground** is the plane z = :func:`ground_height`: z = 0 (where the bases stand) or, when a fixture
  reaches lower, the bottom of the lowest fixture. Everything below it is solid. The collision model uses a
  :data:`GROUND_SIZE` box whose top face is that plane; the arms' base links are not checked against it
  (they stand on it or on a table), as in the simulation.

Poses are 4x4 homogeneous transforms (:mod:`impactctl.spatial`).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from impactctl.spatial import pose_to_matrix, transform

#: Name of the ground in collision reports (``"arm/panda_link5 <-> ground"``).
GROUND = "ground"
#: A point may be this far below the ground before validation refuses it [m] (rounding in task files).
PLACEMENT_TOLERANCE = 1e-6
#: Edge lengths of the box that models the ground's solid half-space [m] (top face at the ground height).
GROUND_SIZE = (200.0, 200.0, 10.0)

__all__ = ["GROUND", "GROUND_SIZE", "SceneBox", "FixtureLike", "fixture_boxes", "scene_boxes", "ground_height",
           "ground_box", "below_ground", "point_in_fixtures", "box_contains", "placement_problems",
           "object_problems", "rest_height", "support_height", "vertical_half_extent"]


class FixtureLike(Protocol):
    """What this module reads of a fixture (``impactctl.taskfile.FixtureSpec`` satisfies it)."""

    @property
    def kind(self) -> str: ...

    @property
    def size(self) -> Any: ...

    @property
    def wall(self) -> float | None: ...

    @property
    def pose(self) -> Any: ...


@dataclass(frozen=True)
class SceneBox:
    """One static collision box.

    Attributes:
        name: ``fixture`` for a box fixture, ``fixture/floor``, ``fixture/wall+x`` ... for container parts.
        fixture: Name of the fixture the box belongs to (:data:`GROUND` for the ground).
        size: Full edge lengths (3,) [m].
        pose: World pose (4x4) of the box centre.
    """

    name: str
    fixture: str
    size: np.ndarray
    pose: np.ndarray

    @property
    def half_extents(self) -> np.ndarray:
        return 0.5 * self.size


def _container_parts(size: np.ndarray, wall: float) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """(suffix, edge lengths, centre in the bounding-box frame) of a container's floor and four walls [m]."""
    sx, sy, sz = (float(v) for v in size)
    w = float(wall)
    h = sz - w  # the walls stand on the floor plate
    zc = 0.5 * w  # centre height of the walls in the bounding-box frame
    return [("floor", np.array([sx, sy, w]), np.array([0.0, 0.0, -0.5 * sz + 0.5 * w])),
            ("wall+x", np.array([w, sy, h]), np.array([0.5 * (sx - w), 0.0, zc])),
            ("wall-x", np.array([w, sy, h]), np.array([-0.5 * (sx - w), 0.0, zc])),
            ("wall+y", np.array([sx - 2 * w, w, h]), np.array([0.0, 0.5 * (sy - w), zc])),
            ("wall-y", np.array([sx - 2 * w, w, h]), np.array([0.0, -0.5 * (sy - w), zc]))]


def fixture_boxes(name: str, kind: str, size: Any, pose: np.ndarray, wall: float | None = None) -> list[SceneBox]:
    """The collision boxes of one fixture whose bounding box is centred at world pose ``pose`` (4x4)."""
    size = np.asarray(size, dtype=float).reshape(3)
    T = np.asarray(pose, dtype=float)
    if kind == "box":
        return [SceneBox(name, name, size, T)]
    if kind != "container" or wall is None:
        raise ValueError(f"fixture {name}: kind {kind!r} (wall {wall}) is not a box or a container with a wall")
    R, p = T[:3, :3], T[:3, 3]
    return [SceneBox(f"{name}/{suffix}", name, part, transform(R, R @ centre + p))
            for suffix, part, centre in _container_parts(size, wall)]


def scene_boxes(fixtures: Mapping[str, FixtureLike]) -> list[SceneBox]:
    """The collision boxes of every fixture of a task (``task.fixtures``), in the task file's order."""
    out: list[SceneBox] = []
    for name, fx in fixtures.items():
        out += fixture_boxes(name, fx.kind, fx.size, pose_to_matrix(fx.pose), fx.wall)
    return out


#: A resting object's lowest point may be this far above the surface under its centre [m] (contact slop).
SUPPORT_TOLERANCE_M = 0.003


def ground_height(fixtures: Mapping[str, FixtureLike]) -> float:
    """Height of the ground plane [m]: 0, or the bottom of the lowest fixture when that is lower."""
    z = 0.0
    for fx in fixtures.values():
        T = pose_to_matrix(fx.pose)
        half = 0.5 * np.asarray(fx.size, dtype=float)
        z = min(z, float(T[2, 3] - np.abs(T[2, :3]) @ half))  # lowest corner of the rotated box
    return z


def ground_box(ground_z: float) -> SceneBox:
    """The ground as a :data:`GROUND_SIZE` box whose top face is the plane z = ``ground_z``."""
    size = np.array(GROUND_SIZE, dtype=float)
    return SceneBox(GROUND, GROUND, size, transform(np.eye(3), [0.0, 0.0, ground_z - 0.5 * size[2]]))


def support_height(point: Any, fixtures: Mapping[str, FixtureLike], extra: Sequence[SceneBox] = ()) -> float:
    """Height [m] of the highest static surface at or below ``point`` [m] straight underneath it: the top of a
    fixture box (a table, a container's floor) whose footprint contains the point, else the ground. Where a
    parcel that lands at ``point`` comes to rest (straight down; a rest on a wall's rim is not modelled)."""
    p = np.asarray(point, dtype=float).reshape(3)
    best = ground_height(fixtures)
    for box in [*scene_boxes(fixtures), *extra]:
        R, c, h = box.pose[:3, :3], box.pose[:3, 3], box.half_extents
        reach = np.abs(R) @ h  # the box's axis-aligned half extents
        top = float(c[2] + reach[2])
        if np.all(np.abs(p[:2] - c[:2]) <= reach[:2]) and best < top <= p[2] + 1e-9:
            best = top
    return best


def box_contains(box: SceneBox, point: Any, margin: float = 0.0) -> bool:
    """Whether ``point`` [m] is inside ``box`` grown by ``margin`` [m] on every side."""
    local = box.pose[:3, :3].T @ (np.asarray(point, dtype=float) - box.pose[:3, 3])
    return bool(np.all(np.abs(local) <= box.half_extents + margin))


def point_in_fixtures(point: Any, fixtures: Mapping[str, FixtureLike] | Iterable[SceneBox],
                      margin: float = 0.0) -> str | None:
    """Name of the first collision box (a fixture, or a container's floor/wall) containing ``point``, or None.

    The inside of an open container is free space: a point there is not *in* the fixture.
    """
    boxes = scene_boxes(fixtures) if isinstance(fixtures, Mapping) else list(fixtures)
    return next((b.name for b in boxes if box_contains(b, point, margin)), None)


def below_ground(point: Any, fixtures: Mapping[str, FixtureLike], margin: float = 0.0) -> float | None:
    """How far ``point`` [m] is below the ground (+ ``margin``) of a task with these fixtures, or None."""
    depth = ground_height(fixtures) + margin - float(np.asarray(point, dtype=float).reshape(3)[2])
    return depth if depth > 0 else None


def placement_problems(what: str, point: Any, fixtures: Mapping[str, FixtureLike],
                       depth: float = 0.0) -> list[str]:
    """Why ``point`` [m] cannot be where ``what`` is (a landing target, a resting object's centre), as
    messages naming the obstacle and the fix; empty when it is in free space.

    ``depth`` [m]: how far the thing reaches below ``point`` (half an object's height): its lowest point
    must not be under the ground either. Used by ``validate`` (exit 2 before any planning).
    """
    p = np.asarray(point, dtype=float).reshape(3)
    problems = []
    under = below_ground(p - np.array([0.0, 0.0, depth]), fixtures, margin=-PLACEMENT_TOLERANCE)
    if under is not None:
        problems.append(f"{what} at z = {p[2]:.3f} m is {under:.3f} m below the ground (z = "
                        f"{ground_height(fixtures):.3f} m); raise it above the ground")
    inside = point_in_fixtures(p, fixtures)
    if inside is not None:
        problems.append(f"{what} {np.round(p, 3).tolist()} is inside fixture {inside}; move it into free "
                        "space (an open container's inside is free)")
    return problems


def vertical_half_extent(rotation: Any, size: Any) -> float:
    """Half the height [m] of a box of edge lengths ``size`` [m] in orientation ``rotation`` (3x3)."""
    return float((np.abs(np.asarray(rotation, dtype=float)) @ (0.5 * np.asarray(size, dtype=float)))[2])


def rest_height(point: Any, half_height: float, fixtures: Mapping[str, FixtureLike]) -> float:
    """CoM height [m] of an object of vertical half extent ``half_height`` [m] resting straight below ``point``
    [m]: the top of the surface under it (:func:`support_height`) plus its half height."""
    return support_height(point, fixtures) + float(half_height)


def object_problems(name: str, size: Any, pose: Any, fixtures: Mapping[str, FixtureLike],
                    others: Mapping[str, tuple[Any, Any]] | None = None) -> list[str]:
    """:func:`placement_problems` of a resting object (box of edge lengths ``size`` [m] at task-file ``pose``):
    its centre in free space, its lowest corner not under the ground, and the object *supported*: the surface
    straight under its centre (:func:`support_height`: a fixture's top whose footprint contains the centre, else
    the ground) within ``SUPPORT_TOLERANCE_M`` of its lowest point. An object whose centre overhangs a table's
    edge tips off it in the simulation, so the planner may not take it as resting there. ``others``: the other
    resting objects, name -> (size, pose), which support it too (a parcel stacked on a parcel)."""
    T = pose_to_matrix(pose)
    depth = vertical_half_extent(T[:3, :3], size)
    problems = placement_problems(f"object {name!r}", T[:3, 3], fixtures, depth=depth)
    if problems:
        return problems
    bottom = float(T[2, 3]) - depth
    stack = [SceneBox(other, other, np.asarray(o_size, dtype=float), pose_to_matrix(o_pose))
             for other, (o_size, o_pose) in (others or {}).items() if other != name]
    support = support_height(T[:3, 3], fixtures, stack)
    if bottom - support > SUPPORT_TOLERANCE_M:
        problems.append(f"object {name!r} at {np.round(T[:3, 3], 3).tolist()} is not supported: its lowest point is at "
                        f"z = {bottom:.3f} m, the surface under its centre at z = {support:.3f} m; put its centre over "
                        f"a fixture's top (a table, a container's floor) or set its height to rest on what is below")
    return problems
