"""Collision checking with coal (through Pinocchio): self, arm-arm, fixtures, free and held objects.

All arms of the cell are merged into one Pinocchio model (names prefixed ``arm/``) with one geometry
model holding the URDF collision meshes, the fixtures (split into boxes by :mod:`impactctl.scene`:
containers = a floor plate and four walls), the ground (a large box whose top face is the ground plane,
when ``ground_z`` is given) and the objects (boxes, free or held by a tool). Which pairs are checked:

* within an arm: every pair on different joints, minus the pairs the SRDF disables (adjacent links, ...);
* arm vs arm (if the cell's ``arm_arm_collision``): every link pair;
* arms and held objects vs fixtures, free objects and the ground, except the arms' base and first links
  against the ground (they stand on it; the simulation filters the same contacts);
* a held object vs everything except the links rigidly attached to its holders' last joints
  (link7, hand, fingers), which touch it by design, and the scenery named in its ``exempt`` (the support
  it rests on at the moment it is attached, see :func:`impactctl.planning.world_model.planning_checker`).

Pairs whose two geometries never move relative to each other (bases, fixtures, free objects, arms held
still) are checked once at construction instead of every call: a base standing on a fixture (its origin
within 2 cm of the fixture's top face, inside its footprint) is its support and allowed; any other such
intersection is a modelling error (RobotModelError). Planned joints are read from ``q_stacked`` in the
order of ``arm_names``; the other arms are obstacles at ``fixed_arms[name]`` or at home.
"""

from __future__ import annotations

import copy
import functools
import operator
import weakref
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import coal
import numpy as np
import pinocchio as pin

from impactctl.errors import RobotModelError
from impactctl.robot.cell import Cell
from impactctl.robot.model import Arm
from impactctl.robot.swept import Margins, SweptBound
from impactctl.sampling import bisection_order
from impactctl.scene import GROUND, FixtureLike, fixture_boxes, ground_box
from impactctl.spatial import matrix_to_se3, pose_to_se3, se3_to_matrix

SUPPORT_TOLERANCE = 0.02  # [m] a base origin this close to a fixture's top face stands on it
#: [m] a held object whose bottom is at most this far below a box's top face rests on it (attach/lift-off)
REST_TOLERANCE = 0.002


def _extreme_z(placement: pin.SE3, box: coal.Box, sign: float) -> float:
    """Highest (sign = 1) or lowest (sign = -1) world z of a box geometry at ``placement`` [m]."""
    reach = float(np.abs(placement.rotation[2, :]) @ np.asarray(box.halfSide))
    return float(placement.translation[2]) + sign * reach


def _size(name: str, size: Any, n: int = 3) -> np.ndarray:
    arr = np.asarray(size, dtype=float).reshape(-1)
    if arr.shape != (n,) or not np.isfinite(arr).all() or np.any(arr <= 0):
        raise RobotModelError(f"{name}: size must be {n} finite values > 0 [m], got {arr.tolist()}")
    return arr


def _pose(name: str, pose: Any) -> pin.SE3:
    if not isinstance(pose, pin.SE3):
        raise RobotModelError(f"{name}: pose must be a pinocchio.SE3, got {type(pose).__name__}")
    if not (np.isfinite(pose.translation).all() and np.isfinite(pose.rotation).all()):
        raise RobotModelError(f"{name}: pose is not finite")
    return pose


@dataclass(frozen=True)
class BoxGeometry:
    """A box: edge lengths ``size`` [m] and the world pose of its centre (a fixture or a free object)."""

    name: str
    size: np.ndarray
    pose: pin.SE3

    def __post_init__(self) -> None:
        object.__setattr__(self, "size", _size(self.name, self.size))
        _pose(self.name, self.pose)

    def parts(self) -> list[tuple[str, np.ndarray, pin.SE3]]:
        return [(self.name, self.size, self.pose)]


@dataclass(frozen=True)
class ContainerGeometry:
    """An open-top container: outer ``size`` [m], wall and floor thickness ``wall`` [m].

    ``pose`` is the world pose of the centre of the container's outer bounding box (the task file's
    convention); the parts are those of :func:`impactctl.scene.fixture_boxes`.
    """

    name: str
    size: np.ndarray
    wall: float
    pose: pin.SE3

    def __post_init__(self) -> None:
        object.__setattr__(self, "size", _size(self.name, self.size))
        _pose(self.name, self.pose)
        sx, sy, sz = self.size
        if not (np.isfinite(self.wall) and 0 < self.wall < min(sx, sy, 2 * sz) / 2):
            raise RobotModelError(f"{self.name}: wall = {self.wall} m must be > 0 and thinner than half the size")

    def parts(self) -> list[tuple[str, np.ndarray, pin.SE3]]:
        """The floor plate and four walls (name, size, pose), computed once per container (its five
        re-orthonormalised poses, ~0.3 ms, were asked by every checker build) and handed out as fresh copies."""
        key = (self.name, self.size.tobytes(), self.pose.homogeneous.tobytes(), float(self.wall))
        known = _CONTAINER_PARTS.get(key)
        if known is None:
            boxes = fixture_boxes(self.name, "container", self.size, se3_to_matrix(self.pose), self.wall)
            known = tuple((b.name, np.array(b.size, dtype=float), matrix_to_se3(b.pose)) for b in boxes)
            if len(_CONTAINER_PARTS) >= CONTAINER_PARTS_SIZE:
                _CONTAINER_PARTS.clear()
            _CONTAINER_PARTS[key] = known
        return [(name, size.copy(), pin.SE3(pose)) for name, size, pose in known]


#: Static pairs found clear kept per cell at most (:attr:`_MergedArms.static_clear`).
STATIC_CLEAR_SIZE = 4096
#: Containers' parts by everything they depend on (name, size, pose, wall), at most this many kept.
CONTAINER_PARTS_SIZE = 64
_CONTAINER_PARTS: dict[tuple[str, bytes, bytes, float], tuple[tuple[str, np.ndarray, pin.SE3], ...]] = {}


@dataclass(frozen=True)
class AttachedObject:
    """A box of edge lengths ``size`` [m] held by ``arm``'s tool; ``tool_T_object``: its centre in the tool frame."""

    name: str
    size: np.ndarray
    arm: str
    tool_T_object: pin.SE3 = field(default_factory=pin.SE3.Identity)
    #: Scenery geometries (fixture parts such as ``table`` or ``bin/floor``, free objects,
    #: :data:`impactctl.scene.GROUND`) whose contact with this object is not checked: what it rests on
    #: while it is lifted off (:meth:`CollisionChecker.resting_contacts`).
    exempt: tuple[str, ...] = ()
    #: Other arms holding it too (a dual-arm grasp): their last links touch it by design, as the holder's do.
    co_holders: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "size", _size(self.name, self.size))
        _pose(self.name, self.tool_T_object)


Fixture = BoxGeometry | ContainerGeometry


def fixture_geometries(fixtures: Mapping[str, FixtureLike]) -> list[Fixture]:
    """The collision geometry of a task's fixtures (``task.fixtures``), poses as in the task file."""
    out: list[Fixture] = []
    for name, fx in fixtures.items():
        se3 = pose_to_se3(fx.pose)
        if fx.kind == "container":
            out.append(ContainerGeometry(name, np.asarray(fx.size, dtype=float), float(fx.wall or 0.0), se3))
        else:
            out.append(BoxGeometry(name, np.asarray(fx.size, dtype=float), se3))
    return out


def _prefixed(arm: Arm, prefix: str) -> tuple[pin.Model, pin.GeometryModel]:
    model, geom = arm.model.copy(), arm.geometry.copy()
    for i in range(model.njoints):
        model.names[i] = f"{prefix}/{model.names[i]}"
    for frame in model.frames:
        frame.name = f"{prefix}/{frame.name}"
    for obj in geom.geometryObjects:
        obj.name = f"{prefix}/{obj.name}"
    return model, geom


@dataclass(frozen=True)
class _Part:
    """What the pair filter reads of one geometry object: its name, parent joint and (kind, owner)."""

    name: str
    parent_joint: int
    owner: tuple[str, str]


@dataclass(frozen=True)
class _MergedArms:
    """A cell's arms merged into one model (names prefixed ``arm/``) and one geometry model, what every checker of
    the cell starts from (built once per cell): the joint carrying each arm's tool, the joints standing on the
    ground (the universe and each arm's first joint), each arm's first index in the merged configuration, the
    SRDF-filtered self pairs by name, and the arms' own pair list, filled on first use (it depends on the cell
    alone: the SRDF's pairs within an arm, every pair between arms when the cell checks arm against arm)."""

    model: pin.Model
    geometry: pin.GeometryModel
    tool_joint: dict[str, int]
    standing: frozenset[int]
    first_q: dict[str, int]
    self_pairs: frozenset[frozenset[str]]
    #: The merged geometry's own collision pairs (k, 2) (the arms' SRDF pairs, which every checker's geometry keeps).
    own_pairs: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), dtype=np.intp))
    #: What the pair filter reads of each of the merged geometry's objects (the first of every checker's geometry).
    parts: tuple[_Part, ...] = ()
    arm_pairs: list[np.ndarray] = field(default_factory=list)
    #: Static pairs (a base link and a fixture part or free object) found clear or a support, by both geometries
    #: and placements (:meth:`CollisionChecker._check_static`): the same scenery is checked once per cell.
    static_clear: set[tuple] = field(default_factory=set)


_MERGED: weakref.WeakKeyDictionary[Cell, _MergedArms] = weakref.WeakKeyDictionary()


def _merged_arms(cell: Cell) -> _MergedArms:
    """The cell's :class:`_MergedArms` (built on first use)."""
    merged = _MERGED.get(cell)
    if merged is not None:
        return merged
    model = geom = None
    for name in cell.arm_names:  # all arms: the unplanned ones are obstacles
        m, g = _prefixed(cell.arms[name], name)
        if model is None:
            model, geom = m, g
        else:
            model, geom = pin.appendModel(model, m, geom, g, 0, pin.SE3.Identity())
    assert model is not None and geom is not None  # a cell has at least one arm
    tool_joint, first_q, self_pairs = {}, {}, set()
    for name in cell.arm_names:
        arm = cell.arms[name]
        joint = arm.model.frames[arm.tool_frame_id].parentJoint
        tool_joint[name] = int(model.getJointId(f"{name}/{arm.model.names[joint]}"))
        first_q[name] = int(model.joints[model.getJointId(f"{name}/{arm.model.names[1]}")].idx_q)
        g = arm.geometry
        for cp in g.collisionPairs:
            a, b = g.geometryObjects[cp.first].name, g.geometryObjects[cp.second].name
            self_pairs.add(frozenset((f"{name}/{a}", f"{name}/{b}")))
    # joints whose links stand on the ground (the universe and every arm's first joint): not checked against
    # it, as the simulation filters the base links' ground contacts
    standing = frozenset({0} | {int(model.getJointId(f"{name}/{cell.arms[name].model.names[1]}"))
                                for name in cell.arm_names})
    own = np.array([(cp.first, cp.second) for cp in geom.collisionPairs], dtype=np.intp).reshape(-1, 2)
    parts = tuple(_Part(o.name, int(o.parentJoint), ("arm", o.name.split("/", 1)[0])) for o in geom.geometryObjects)
    merged = _MergedArms(model, geom, tool_joint, standing, first_q, frozenset(self_pairs), own, parts)
    _MERGED[cell] = merged
    return merged


def _arm_pairs(checker: CollisionChecker, parts: Sequence[_Part]) -> np.ndarray:
    """The pairs (k, 2) (i, j), i < j, among the arms' own geometries (``parts``, the first of every checker's
    geometry) that the checker's pair filter wants: within an arm the SRDF's, between arms every one when the cell
    checks arm against arm. They depend on the cell alone (cached with its merged arms)."""
    merged = _merged_arms(checker.cell)
    if not merged.arm_pairs:
        merged.arm_pairs.append(np.array([(i, j) for i in range(len(parts)) for j in range(i + 1, len(parts))
                                          if checker._pair_wanted(parts[i], parts[j])], dtype=np.intp).reshape(-1, 2))
    return merged.arm_pairs[0]


def clear_scenery_caches() -> None:
    """Forget what was kept of a task's scenery (containers' parts, grounds, static pairs found clear), as
    :func:`impactctl.planning.world_model.clear_checker_cache` does at the end of a plan: each plan computes them
    once, as the first did."""
    _CONTAINER_PARTS.clear()
    _ground.cache_clear()
    for merged in list(_MERGED.values()):
        merged.static_clear.clear()


def _add_scenery(geom: pin.GeometryModel, owner: list[tuple[str, str]], cell: Cell, ground_z: float | None,
                 fixtures: Sequence[Fixture], free: Sequence[BoxGeometry], attached: Sequence[AttachedObject]) -> None:
    """Add the ground, the fixtures' parts, the free objects and the held objects to ``geom`` (and their (kind,
    owner) to ``owner``), in that order: what every checker's geometry holds after the arms'."""
    model = _merged_arms(cell).model
    if ground_z is not None:
        ground_size, placement = _ground(ground_z)
        geom.addGeometryObject(pin.GeometryObject(GROUND, 0, 0, pin.SE3(placement), coal.Box(*ground_size)))
        owner.append(("ground", GROUND))
    for fixture in fixtures:
        for part, size, pose in fixture.parts():
            geom.addGeometryObject(pin.GeometryObject(part, 0, 0, pose, coal.Box(*size)))
            owner.append(("fixture", fixture.name))
    for box in free:
        geom.addGeometryObject(pin.GeometryObject(box.name, 0, 0, box.pose, coal.Box(*box.size)))
        owner.append(("free", box.name))
    for obj in attached:
        if obj.arm not in cell.arms:
            raise RobotModelError(f"object {obj.name} is held by unknown arm {obj.arm!r}",
                                  hint=f"arms: {cell.arm_names}")
        arm = cell.arms[obj.arm]
        tool = arm.model.frames[arm.tool_frame_id]
        joint = model.getJointId(f"{obj.arm}/{arm.model.names[tool.parentJoint]}")
        geom.addGeometryObject(pin.GeometryObject(obj.name, joint, 0, tool.placement * obj.tool_T_object,
                                                  coal.Box(*obj.size)))
        owner.append(("held", obj.arm))


@functools.lru_cache(maxsize=16)
def _ground(ground_z: float) -> tuple[tuple[float, ...], pin.SE3]:
    """The ground box's size and placement at ``ground_z`` (:func:`impactctl.scene.ground_box`), computed once
    per height; the caller copies the placement."""
    g = ground_box(ground_z)
    return tuple(float(x) for x in g.size), matrix_to_se3(g.pose)


def _resting(model: pin.Model, data: pin.Data, geometry: pin.GeometryModel, geom_data: pin.GeometryData,
             owner: Sequence[tuple[str, str]], q_full: np.ndarray) -> dict[str, tuple[str, ...]]:
    """:meth:`CollisionChecker.resting_contacts` over ``geometry``'s pairs at the full configuration ``q_full``."""
    pin.computeCollisions(model, data, geometry, geom_data, q_full, False)
    objs = geometry.geometryObjects
    found: dict[str, set[str]] = {}
    for k, res in enumerate(geom_data.collisionResults):
        if not res.isCollision():
            continue
        cp = geometry.collisionPairs[k]
        for held, other in ((cp.first, cp.second), (cp.second, cp.first)):
            if owner[held][0] != "held" or owner[other][0] not in ("fixture", "free", "ground"):
                continue
            bottom = _extreme_z(geom_data.oMg[held], objs[held].geometry, -1.0)
            top = _extreme_z(geom_data.oMg[other], objs[other].geometry, 1.0)
            if bottom >= top - REST_TOLERANCE:
                found.setdefault(objs[held].name, set()).add(objs[other].name)
    return {name: tuple(sorted(v)) for name, v in found.items()}


def resting_contacts_at(cell: Cell, arm_names: Sequence[str], q_stacked: Any, fixtures: Sequence[Fixture],
                        objects: Sequence[BoxGeometry | AttachedObject], fixed_arms: Mapping[str, Any],
                        margin: float, ground_z: float | None) -> dict[str, tuple[str, ...]]:
    """What :meth:`CollisionChecker.resting_contacts` of the checker ``CollisionChecker(cell, arm_names, fixtures,
    objects, fixed_arms, margin, ground_z)`` answers at ``q_stacked``, without building that checker: the pairs of
    its moving held objects with the scenery only (the same geometries, placements, margins and pair orientation,
    hence the same narrow-phase answers), a few dozen pairs instead of the arms' hundreds."""
    merged = _merged_arms(cell)
    model = merged.model
    geom = pin.GeometryModel()
    owner: list[tuple[str, str]] = []
    free = [o for o in objects if isinstance(o, BoxGeometry)]
    attached = [o for o in objects if isinstance(o, AttachedObject)]
    _add_scenery(geom, owner, cell, ground_z, fixtures, free, attached)
    moving = set(arm_names)
    names = [o.name for o in geom.geometryObjects]
    exempt = {o.name: set(o.exempt) for o in attached}
    for j, (kind, holder) in enumerate(owner):
        if kind != "held" or holder not in moving:
            continue  # held by an arm held still: never moves against the scenery, no pair
        for i in range(j):
            if owner[i][0] in ("fixture", "free", "ground") and names[i] not in exempt[names[j]]:
                geom.addCollisionPair(pin.CollisionPair(i, j))
    geom_data = pin.GeometryData(geom)
    for req in geom_data.collisionRequests:
        req.security_margin = float(margin)
    q_full = np.zeros(model.nq)
    for name in cell.arm_names:
        arm = cell.arms[name]
        q_full[merged.first_q[name]:merged.first_q[name] + arm.nq] = fixed_arms.get(name, arm.home)
    q = np.asarray(q_stacked, dtype=float)
    offset = 0
    for name in arm_names:
        n = cell.arms[name].nq
        q_full[merged.first_q[name]:merged.first_q[name] + n] = q[offset:offset + n]
        offset += n
    return _resting(model, model.createData(), geom, geom_data, owner, q_full)


class CollisionChecker:
    """Validity of stacked configurations of ``arm_names`` in a cell with fixtures and objects.

    Args:
        cell: The loaded cell.
        arm_names: Planned arms, in the order of ``q_stacked`` (default: all arms of the cell).
        fixtures: Static geometry (:class:`BoxGeometry`, :class:`ContainerGeometry`).
        objects: Free :class:`BoxGeometry` objects and held :class:`AttachedObject` objects.
        fixed_arms: ``{arm: q}`` for arms not planned, held still (obstacles). Others not planned: at home.
        margin: Security margin [m]: geometries closer than this count as colliding.
        ground_z: Height of the ground plane [m] (:func:`impactctl.scene.ground_height`); None: no ground.
    """

    def __init__(self, cell: Cell, arm_names: Sequence[str] | None = None, fixtures: Sequence[Fixture] = (),
                 objects: Sequence[BoxGeometry | AttachedObject] = (), fixed_arms: dict | None = None,
                 margin: float = 0.0, ground_z: float | None = None) -> None:
        self.cell = cell
        self.arm_names = cell._select(arm_names)
        fixed_arms = dict(fixed_arms or {})
        for name, q in fixed_arms.items():
            if name in self.arm_names:
                raise RobotModelError(f"arm {name} is both planned and fixed")
            if name not in cell.arms:
                raise RobotModelError(f"cell {cell.name} has no arm {name!r}", hint=f"arms: {cell.arm_names}")
            fixed_arms[name] = cell.arms[name].check_q(q, f"fixed_arms[{name}]")
        if not (np.isfinite(margin) and margin >= 0):
            raise RobotModelError(f"margin = {margin} must be finite and >= 0 [m]")
        self.margin = float(margin)
        if ground_z is not None and not np.isfinite(ground_z):
            raise RobotModelError(f"ground_z = {ground_z} must be finite [m] (or None: no ground)")
        self.ground_z = None if ground_z is None else float(ground_z)
        self._fixed = fixed_arms
        self.fixtures = list(fixtures)
        self._free = [o for o in objects if isinstance(o, BoxGeometry)]
        self._attached = [o for o in objects if isinstance(o, AttachedObject)]
        self.limits = cell.limits(self.arm_names)
        self._build_arms()
        self._rebuild()

    # ------------------------------------------------------------------ construction
    def _build_arms(self) -> None:
        cell = self.cell
        merged = _merged_arms(cell)
        model = merged.model
        self.model, self._arm_geom = model, merged.geometry
        self.data = model.createData()
        self._q_full = np.zeros(model.nq)
        idx_of = {}
        for name in cell.arm_names:
            arm = cell.arms[name]
            idx = np.arange(merged.first_q[name], merged.first_q[name] + arm.nq)
            if name in self.arm_names:
                idx_of[name] = idx
            else:
                self._q_full[idx] = self._fixed.get(name, arm.home)
        # q_stacked is in the order of arm_names, whatever the cell's order
        self._planned_idx = np.concatenate([idx_of[name] for name in self.arm_names])
        self._identity = bool(self._planned_idx.size == model.nq and np.all(self._planned_idx == np.arange(model.nq)))
        self._lo, self._hi = self.limits.q_min, self.limits.q_max
        self._lo_list, self._hi_list = self._lo.tolist(), self._hi.tolist()  # floats: is_valid's limit test
        self._tool_joint = merged.tool_joint
        self._standing = merged.standing
        self._self_pairs = merged.self_pairs

    def _rebuild(self) -> None:
        geom = self._arm_geom.copy()
        model = self.model
        merged = _merged_arms(self.cell)
        # (kind, owner) per geometry object: kind in arm/fixture/ground/free/held
        owner: list[tuple[str, str]] = [part.owner for part in merged.parts]
        _add_scenery(geom, owner, self.cell, self.ground_z, self.fixtures, self._free, self._attached)
        self._held_exempt = {o.name: set(o.exempt) for o in self._attached}
        self._held_tools = {o.name: {self._tool_joint[a] for a in (o.arm, *o.co_holders) if a in self._tool_joint}
                            for o in self._attached}
        self._owner = owner
        moving = {name for name in self.arm_names}
        objs = geom.geometryObjects
        static_pairs: list[tuple[int, int]] = []
        pairs: list[tuple[int, int]] = []
        # names and parent joints read once (each access to geometryObjects[k] builds a Python wrapper), the arms'
        # with the cell's merged arms
        n_arm = len(merged.parts)  # the arms' own pairs: the same in every checker of the cell
        parts = [*merged.parts, *(_Part(objs[k].name, int(objs[k].parentJoint), owner[k])
                                  for k in range(n_arm, len(owner)))]
        moves = [self._moves(part, moving) for part in parts]
        moves_at = np.array(moves, dtype=bool)
        # the arms' own pairs with a moving geometry (those of an arm held still never are _check_static's)
        arm_ij = _arm_pairs(self, parts[:n_arm])
        arm_ij = arm_ij[moves_at[arm_ij[:, 0]] | moves_at[arm_ij[:, 1]]]
        for j in range(n_arm, len(parts)):  # pairs with the scenery and the objects, in the same (i, j) order
            for i in range(j):
                if self._pair_wanted(parts[i], parts[j]):
                    (pairs if moves[i] or moves[j] else static_pairs).append((i, j))
        static_pairs.sort()
        self._check_static(geom, parts, static_pairs)
        # the geometry's pairs, in (first, second) order: the moving ones and the arms' own ones it was copied with
        # (those of an arm held still too), set at once (a pair added one by one is looked for among those there)
        wanted = np.zeros((len(parts), len(parts)), dtype=bool)
        for ij in (merged.own_pairs, arm_ij, np.array(pairs, dtype=np.intp).reshape(-1, 2)):
            wanted[ij[:, 0], ij[:, 1]] = True
        geom.setCollisionPairs(wanted, True)
        index = np.transpose(np.nonzero(wanted))  # row by row: the order setCollisionPairs adds them in
        self.geometry = geom
        self.geom_data = pin.GeometryData(geom)  # no contact points (GeometryData's requests, unlike coal's default)
        # every pair's margin: the checker's, or a swept certificate's (inflated), switched on the one geometry data
        self._margins = Margins(geom, self.geom_data, self.margin, index, moves_at[index[:, 0]] & moves_at[index[:, 1]])
        # Broad phase: the naive manager (every pair's AABBs, no tree to update) answers exactly as the dynamic
        # AABB tree and is faster at these sizes (the cell scene, 20 geometries: 11 against 17 us a query;
        # 65 geometries, 45 parcels on a table: 24 against 38 us; docs/benchmarks.md, cellfast)
        self._broad = pin.BroadPhaseManager_NaiveCollisionManager(model, geom, self.geom_data)
        self.n_pairs = len(arm_ij) + len(pairs)
        self._swept: list[SweptBound] = []  # built on first use for this geometry, shared with its views
        #: The 1 ms leg checks answered against this geometry (impactctl.planning.validity.leg_collision), by the
        #: legs' samples, shared with its views: a leg a skill checked is not checked again by the sequencer.
        self.checked_legs: dict[bytes, Any] = {}

    def _moves(self, part: _Part, moving: set[str]) -> bool:
        return part.owner[0] in ("arm", "held") and part.owner[1] in moving and part.parent_joint != 0

    def _pair_wanted(self, a: _Part, b: _Part) -> bool:
        oa, ob = a.owner, b.owner
        kinds = {oa[0], ob[0]}
        if oa[0] == "arm" and ob[0] == "arm":
            if oa[1] == ob[1]:
                return frozenset((a.name, b.name)) in self._self_pairs
            return self.cell.description.arm_arm_collision
        if kinds <= {"fixture", "free", "ground"}:
            return False  # static scenery never moves relative to itself
        if "ground" in kinds and "arm" in kinds:
            arm_obj = a if oa[0] == "arm" else b
            return arm_obj.parent_joint not in self._standing
        if "held" in kinds:
            held, other = (a, b) if oa[0] == "held" else (b, a)
            if other.owner[0] == "arm" and other.parent_joint in self._held_tools.get(held.name, ()):
                return False  # the holders' last links carry it
            if other.owner[0] != "arm" and other.name in self._held_exempt.get(held.name, ()):
                return False  # its support, while it is lifted off
        return True

    def _check_static(self, geom: pin.GeometryModel, parts: Sequence[_Part],
                      static_pairs: list[tuple[int, int]]) -> None:
        """Pairs that never move relative to each other: checked once; only a base on its support may touch. The
        pairs checked are those of a base link and a fixture or free object (both on the universe joint, placed
        where their placement says): any other static pair, an arm held still touching things, is not this
        checker's business."""
        scenery = ({"arm", "fixture"}, {"arm", "free"})
        static_pairs = [(i, j) for i, j in static_pairs if parts[i].parent_joint == 0 and parts[j].parent_joint == 0
                        and {parts[i].owner[0], parts[j].owner[0]} in scenery]
        objs = geom.geometryObjects
        req, res = coal.CollisionRequest(), coal.CollisionResult()
        known = _merged_arms(self.cell).static_clear
        for i, j in static_pairs:
            a, b = objs[i], objs[j]
            # a base link's geometry is its name's (the cell's), the scenery's a box: both placed once and for all
            key = (a.name, b.name, a.placement.homogeneous.tobytes(), b.placement.homogeneous.tobytes(),
                   np.asarray(b.geometry.halfSide).tobytes() if isinstance(b.geometry, coal.Box) else None)
            if key[-1] is not None and key in known:
                continue  # checked in another world of the cell: clear, or a base on its support
            res.clear()
            Xi = coal.Transform3s(a.placement.rotation, a.placement.translation)
            Xj = coal.Transform3s(b.placement.rotation, b.placement.translation)
            if not coal.collide(a.geometry, Xi, b.geometry, Xj, req, res) \
                    or self._is_support(a, b, parts[i].owner, parts[j].owner):
                if key[-1] is not None:
                    if len(known) >= STATIC_CLEAR_SIZE:
                        known.clear()
                    known.add(key)
                continue
            raise RobotModelError(f"{a.name} intersects {b.name} whatever the arms do",
                                  hint="move the fixture/object, or the arm's base (a base may only stand on "
                                       "the top face of a fixture)")

    def _is_support(self, a: pin.GeometryObject, b: pin.GeometryObject, oa: tuple[str, str],
                    ob: tuple[str, str]) -> bool:
        if {oa[0], ob[0]} != {"arm", "fixture"}:
            return False
        arm_obj, fix_obj, arm_name = (a, b, oa[1]) if oa[0] == "arm" else (b, a, ob[1])
        if arm_obj.parentJoint != 0 or not isinstance(fix_obj.geometry, coal.Box):
            return False
        base = self.cell.arms[arm_name].base
        local = fix_obj.placement.actInv(base.translation)
        half = np.asarray(fix_obj.geometry.halfSide)
        return bool(np.all(np.abs(local[:2]) <= half[:2]) and abs(local[2] - half[2]) <= SUPPORT_TOLERANCE)

    # ------------------------------------------------------------------ views and updates between steps
    def view(self) -> CollisionChecker:
        """A checker answering exactly as this one, sharing its built geometry (no rebuild): what a cache
        hands out. Changing a view (:meth:`set_attached`, :meth:`set_objects`, :meth:`set_fixed_arms`)
        rebuilds that view alone; this checker and its other views keep their world."""
        other = copy.copy(self)
        other._fixed = dict(self._fixed)
        other.fixtures = list(self.fixtures)
        other._free = list(self._free)
        other._attached = list(self._attached)
        return other

    def set_objects(self, objects: Sequence[BoxGeometry | AttachedObject]) -> None:
        """Replace all objects (free boxes and held objects)."""
        self._free = [o for o in objects if isinstance(o, BoxGeometry)]
        self._attached = [o for o in objects if isinstance(o, AttachedObject)]
        self._rebuild()

    def set_attached(self, attached: Sequence[AttachedObject]) -> None:
        """Replace the held objects, keeping the free ones."""
        self._attached = list(attached)
        self._rebuild()

    def set_fixed_arms(self, fixed_arms: dict) -> None:
        """Move the arms held still (obstacles) to new configurations."""
        for name, q in fixed_arms.items():
            if name in self.arm_names or name not in self.cell.arms:
                raise RobotModelError(f"{name!r} is not an unplanned arm of cell {self.cell.name}")
            self._fixed[name] = self.cell.arms[name].check_q(q, f"fixed_arms[{name}]")
        self._build_arms()
        self._rebuild()

    # ------------------------------------------------------------------ queries
    def _full(self, q_stacked: Any) -> np.ndarray:
        q = np.asarray(q_stacked, dtype=float)
        if q.shape != self._planned_idx.shape:
            raise RobotModelError(f"q has shape {q.shape}, expected {self._planned_idx.shape} for arms "
                                  f"{self.arm_names}")
        if self._identity:
            return q
        self._q_full[self._planned_idx] = q
        return self._q_full

    def _in_limits(self, q: np.ndarray) -> bool:
        # on Python floats, compared by map (no generator frame): numpy's two comparisons and two reductions
        # cost a tenth of the planner's collision query. False for NaN (every comparison with NaN is).
        x = q.tolist()
        return all(map(operator.le, self._lo_list, x)) and all(map(operator.le, x, self._hi_list))

    def is_valid(self, q_stacked: Any) -> bool:
        """Within joint limits and collision-free (raises RobotModelError on NaN/inf or a wrong shape)."""
        q = np.asarray(q_stacked, dtype=float)
        q_full = self._full(q)
        if not self._in_limits(q):
            if not np.isfinite(q).all():
                raise RobotModelError(f"q = {q.tolist()} is not finite")
            return False
        if self._margins.clearance:
            self._margins.use(0.0)  # after a swept certificate: the checker's own margins
        return not pin.computeCollisions(self.model, self.data, self._broad, q_full, True)

    def first_invalid_row(self, Q: Any) -> int | None:
        """Index of the first row of ``Q`` (k, dof) that :meth:`is_valid` refuses, rows checked in order and
        none after it; None when all pass. The same answers (and the same error on NaN/inf) as calling
        :meth:`is_valid` row by row, without its per-call conversions: the planner's edge checks."""
        Q = np.asarray(Q, dtype=float)
        if Q.ndim != 2 or Q.shape[1] != self._planned_idx.size:
            raise RobotModelError(f"Q has shape {Q.shape}, expected (k, {self._planned_idx.size}) for arms "
                                  f"{self.arm_names}")
        inside = ((Q >= self._lo) & (Q <= self._hi)).all(axis=1)  # False for NaN
        if self._identity:
            rows = Q
        else:
            rows = np.repeat(self._q_full[None], Q.shape[0], axis=0)
            rows[:, self._planned_idx] = Q
        self._margins.use(0.0)
        model, data, broad, collide = self.model, self.data, self._broad, pin.computeCollisions
        for k, ok in enumerate(inside.tolist()):
            if not ok:
                if not np.isfinite(Q[k]).all():
                    raise RobotModelError(f"q = {Q[k].tolist()} is not finite")
                return k
            if collide(model, data, broad, rows[k], True):
                return k
        return None

    # ------------------------------------------------------------------ swept checks (impactctl.robot.swept)
    @property
    def swept(self) -> SweptBound:
        """The swept-volume bound of the current geometry (:class:`impactctl.robot.swept.SweptBound`)."""
        if not self._swept:
            self._swept.append(SweptBound(self))
        return self._swept[0]

    def rows_in_limits(self, Q: np.ndarray) -> np.ndarray:
        """(N,) whether each row of Q (N, n stacked joints) is within the joint position limits (False for NaN)."""
        return np.all((self._lo <= Q) & (Q <= self._hi), axis=1)

    def displacement_bounds(self, Q: np.ndarray) -> np.ndarray:
        """(n_arms, N) bound on how far any geometry of each planned arm has moved from row 0 of Q to row k
        [m] (:meth:`impactctl.robot.swept.SweptBound.cumulative`, eq. (1))."""
        return self.swept.cumulative(np.asarray(Q, dtype=float))

    def is_clear_by(self, q_stacked: Any, clearance: float) -> bool:
        """Collision-free with every margin raised by ``clearance`` [m] (2x for two moving geometries): every
        configuration whose geometries moved at most ``clearance`` from this one is collision-free
        (:mod:`impactctl.robot.swept`). Joint limits are not part of it (:meth:`rows_in_limits`)."""
        return self.swept.is_clear_by(self._full(q_stacked), clearance)

    def first_collision(self, q_stacked: Any) -> str | None:
        """``'a <-> b'`` for the first colliding pair (or the violated joint limit), None if q is valid."""
        q = np.asarray(q_stacked, dtype=float)
        q_full = self._full(q)
        if not self._in_limits(q):
            k = int(np.flatnonzero((q < self.limits.q_min) | (q > self.limits.q_max))[0])
            return (f"joint limit: {self.limits.names[k]} = {q[k]:.4f} outside "
                    f"[{self.limits.q_min[k]}, {self.limits.q_max[k]}]")
        self._margins.use(0.0)
        if not pin.computeCollisions(self.model, self.data, self.geometry, self.geom_data, q_full, True):
            return None
        for k, res in enumerate(self.geom_data.collisionResults):
            if res.isCollision():
                cp = self.geometry.collisionPairs[k]
                objs = self.geometry.geometryObjects
                return f"{objs[cp.first].name} <-> {objs[cp.second].name}"
        return None

    def resting_contacts(self, q_stacked: Any) -> dict[str, tuple[str, ...]]:
        """Per held object, the scenery boxes it rests on at q: the fixture parts, free objects and ground
        it touches (within the margin) whose top face its bottom lies on (within :data:`REST_TOLERANCE`).

        A held object touching anything else (a wall beside it, a box it is pushed into) is not resting.
        """
        q_full = self._full(np.asarray(q_stacked, dtype=float))
        self._margins.use(0.0)
        return _resting(self.model, self.data, self.geometry, self.geom_data, self._owner, q_full)

    def edge_valid(self, q_a: Any, q_b: Any, resolution: float = 0.02) -> bool:
        """Whether the straight joint-space segment q_a -> q_b is valid, sampled every ``resolution`` [rad].

        Checks q_b, then the interior in bisection order, then q_a; consecutive checked configurations
        differ by at most ``resolution`` in every joint.
        """
        if not (np.isfinite(resolution) and resolution > 0):
            raise RobotModelError(f"resolution = {resolution} must be > 0 [rad]")
        qa, qb = np.asarray(q_a, dtype=float), np.asarray(q_b, dtype=float)
        n = max(1, int(np.ceil(np.abs(qb - qa).max() / resolution)))
        if not self.is_valid(qb):
            return False
        for k in bisection_order(n):
            if not self.is_valid(qa + (qb - qa) * (k / n)):
                return False
        return self.is_valid(qa)

    def path_valid(self, Q: Any, resolution: float = 0.02) -> bool:
        """Whether every straight segment between consecutive rows of Q (m, n) is valid."""
        Q = np.asarray(Q, dtype=float)
        if Q.ndim != 2 or Q.shape[0] < 1:
            raise RobotModelError(f"Q must be an (m, n) array of configurations, got shape {Q.shape}")
        if Q.shape[0] == 1:
            return self.is_valid(Q[0])
        return all(self.edge_valid(Q[i], Q[i + 1], resolution) for i in range(Q.shape[0] - 1))

