"""The planner's collision model of a task's world at the start of a leg: the simulation's world, exactly.

:func:`planning_checker` builds the :class:`~impactctl.robot.collision.CollisionChecker` for a leg from
the world state the leg starts in. It contains what the simulation contains
(:mod:`impactctl.sim.world`):

* the ground plane at :func:`impactctl.scene.ground_height` (the arms' base links excepted, as in the
  simulation) and the fixtures split by :func:`impactctl.scene.scene_boxes`;
* the arms the leg does not move, held still where they are;
* free objects at their current poses, except those the step manipulates (it touches them on purpose);
* held objects at their **true size**, inflated like everything else by the planning margin.

A held object still resting on a support at the leg's start (the leg right after a suction attach or a
grasp, whose start is that contact) is exempt from collision with *that* support's box for the leg (the
floor plate of a container, the table, the ground: :meth:`CollisionChecker.resting_contacts`), the
contact the simulation resolves by lifting the object off it. Any other contact of a held object (a wall
beside it, a box under it it was pushed into) is a collision.
"""

from __future__ import annotations

import weakref
from collections import OrderedDict
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from impactctl.planning.validity import forget_last_states
from impactctl.robot.collision import (
    AttachedObject,
    BoxGeometry,
    CollisionChecker,
    Fixture,
    clear_scenery_caches,
    fixture_geometries,
    resting_contacts_at,
)
from impactctl.scene import ground_height
from impactctl.spatial import matrix_to_se3

if TYPE_CHECKING:
    from impactctl.robot.cell import Cell
    from impactctl.taskfile import TaskFile

__all__ = ["PLANNING_MARGIN", "build_planning_checker", "clear_checker_cache", "planning_checker", "task_checker"]

#: Collision margin of the planning checks [m]: edges are checked every planner.edge_resolution_rad, and
#: between two checks a link moves up to about a centimetre; the margin keeps most of that clear (more
#: would refuse the low grasps of a parcel lying on the table).
PLANNING_MARGIN = 0.005


#: Checkers built per cell, by what they contain (:func:`_world_key`): the legs and skills of one step ask for
#: the same world several times. Bounded (least recently used first out); keyed weakly by the cell. A checker
#: with its swept certificates holds native geometry data growing with the objects in the world (about 11 MB
#: with 45 parcels on a table): 3 keep box_grab_toss's planning within 5 % of 8 (1.28 vs 1.21 s CPU) and a
#: 40-pair task's planning at +60 MB resident instead of +132 (benchmarks/long.py).
CACHE_SIZE = 3
_CACHE: weakref.WeakKeyDictionary[Cell, OrderedDict[tuple, CollisionChecker]] = weakref.WeakKeyDictionary()


def planning_checker(cell: Cell, arms: Sequence[str], world: Any, object_sizes: Mapping[str, Any],
                     fixtures: Sequence[Fixture], ground_z: float, margin: float,
                     exclude: Iterable[str] = ()) -> CollisionChecker:
    """Validity checker for a leg of ``arms`` starting in ``world``: a :meth:`CollisionChecker.view` of the
    checker built for that world (:func:`build_planning_checker`), cached per cell by everything it
    depends on (arms, the arms held still, free and held objects with their poses and grasps, fixtures,
    ground, margin, and the planned arms' configuration when an object is held: its resting contacts).
    A caller may change its view (``set_attached``) without affecting the cache or other callers.
    """
    key = _world_key(arms, world, object_sizes, fixtures, ground_z, margin, set(exclude))
    per_cell = _CACHE.setdefault(cell, OrderedDict())
    checker = per_cell.get(key)
    if checker is None:
        checker = build_planning_checker(cell, arms, world, object_sizes, fixtures, ground_z, margin, set(exclude))
        per_cell[key] = checker
        while len(per_cell) > CACHE_SIZE:
            per_cell.popitem(last=False)
    else:
        per_cell.move_to_end(key)
    return checker.view()


def clear_checker_cache() -> None:
    """Forget every cached checker (and its native geometry data): the sequencer does at the end of each plan
    (the cache serves the legs and skills of one plan; a long task's simulation then runs without them),
    benchmarks to time a plan from scratch; and what the checkers' builds keep of the scenery
    (:func:`impactctl.robot.collision.clear_scenery_caches`)."""
    _CACHE.clear()
    clear_scenery_caches()
    forget_last_states()


def _bytes(x: Any) -> bytes:
    return np.ascontiguousarray(np.asarray(x, dtype=float)).tobytes()


def _world_key(arms: Sequence[str], world: Any, object_sizes: Mapping[str, Any], fixtures: Sequence[Fixture],
               ground_z: float, margin: float, exclude: set[str]) -> tuple:
    """Everything :func:`build_planning_checker` reads, as a hashable value (arrays by their bytes)."""
    arms = tuple(arms)
    others = tuple((n, _bytes(r.q)) for n, r in sorted(world.robots.items()) if n not in arms)
    objects: list[tuple[Any, ...]] = []
    held = False
    for name, obj in sorted(world.objects.items()):
        size = _bytes(object_sizes[name])
        if obj.held_by:
            held = True
            grasps = tuple((a, _bytes(obj.tool_T_object[a])) for a in obj.held_by if a in obj.tool_T_object)
            objects.append((name, size, "held", tuple(obj.held_by), grasps))
        elif name not in exclude:
            objects.append((name, size, "free", _bytes(obj.pose.rotation), _bytes(obj.pose.position)))
    scenery = tuple((type(f).__name__, f.name, _bytes(f.size), _bytes(f.pose.homogeneous), getattr(f, "wall", None))
                    for f in fixtures)
    q0 = tuple(_bytes(world.robots[a].q) for a in arms) if held else ()
    return arms, others, tuple(objects), scenery, float(ground_z), float(margin), q0


def build_planning_checker(cell: Cell, arms: Sequence[str], world: Any, object_sizes: Mapping[str, Any],
                           fixtures: Sequence[Fixture], ground_z: float, margin: float,
                           exclude: Iterable[str] = ()) -> CollisionChecker:
    """Validity checker for a leg of ``arms`` starting in ``world``, built anew (see :func:`planning_checker`).

    Args:
        cell: The robot cell. arms: The planned arms, in the order of the stacked joint vector.
        world: The world state at the leg's start (:class:`impactctl.skills.base.WorldState`: ``robots``
            with ``q`` per arm, ``objects`` with ``pose``, ``held_by``, ``tool_T_object``).
        object_sizes: Edge lengths (3,) [m] of every object, by name (``task.objects[name].size``).
        fixtures: Fixture geometry (:func:`impactctl.robot.collision.fixture_geometries`).
        ground_z: Height of the ground plane [m] (:func:`impactctl.scene.ground_height`).
        margin: Planning margin [m]: geometries closer than this collide.
        exclude: Free objects that are not obstacles (the step manipulates them).
    """
    arms = list(arms)
    skip = set(exclude)
    fixed = {n: world.robots[n].q for n in cell.arm_names if n not in arms}
    free: list[BoxGeometry] = []
    held: list[AttachedObject] = []
    for name, obj in world.objects.items():
        size = np.asarray(object_sizes[name], dtype=float)
        if obj.held_by:
            holder = next((a for a in obj.held_by if a in arms or a in fixed), None)
            if holder is not None:
                held.append(AttachedObject(name, size, holder, matrix_to_se3(obj.tool_T_object[holder]),
                                           co_holders=tuple(a for a in obj.held_by if a != holder)))
        elif name not in skip:
            free.append(BoxGeometry(name, size, pin.SE3(np.asarray(obj.pose.rotation, dtype=float),
                                                       np.asarray(obj.pose.position, dtype=float))))
    if held:  # the supports its held objects rest on at the leg's start, exempted (probed without the arms' pairs)
        q0 = np.concatenate([np.asarray(world.robots[a].q, dtype=float) for a in arms])
        supports = resting_contacts_at(cell, arms, q0, [*fixtures, *free], held, fixed, margin, ground_z)
        held = [replace(o, exempt=supports.get(o.name, ())) for o in held] if supports else held
    return CollisionChecker(cell, arm_names=arms, fixtures=[*fixtures, *free], objects=held,
                            fixed_arms=fixed, margin=margin, ground_z=ground_z)


def task_checker(task: TaskFile, cell: Cell, world: Any, arms: Sequence[str], exclude: Iterable[str] = (),
                 margin: float = PLANNING_MARGIN) -> CollisionChecker:
    """:func:`planning_checker` for a task file's world: its fixtures, its ground, its objects' sizes.

    What the sequencer checks every leg with; skills can use it to drop candidates (IK solutions,
    release states) that collide before handing them to the planner, e.g.
    ``task_checker(ctx.task, ctx.cell, ctx.world, arms).first_collision(q)``.
    """
    return planning_checker(cell, arms, world, {n: o.size for n, o in task.objects.items()},
                            fixture_geometries(task.fixtures), ground_height(task.fixtures), margin, exclude)
