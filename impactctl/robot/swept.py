"""A conservative swept-volume bound for a collision checker: how far any geometry can have moved between
two configurations, and checks at an inflated margin that certify every configuration that close.

Bound. A point x on a link carried by revolute joint k moves, when joint j ≤ k (on its chain) turns, at
|∂x/∂q_j| = |a_j × (x - o_j)| ≤ |x - o_j| ≤ r_j, where r_j is the *reach* of joint j: the largest distance
from its origin o_j to any point of any geometry it carries (through the joints after it). Integrating
along the straight joint-space segment from q to q' gives, for every point of every geometry of one arm,

    |x(q') - x(q)| ≤ Σ_j r_j |q'_j - q_j|                                            (1)

and along a sequence of samples the triangle inequality lets the per-step bounds add up (a cumulative
bound L(k), :meth:`SweptBound.cumulative`). The reach is configuration independent: the distance between
successive joint origins is the norm of the joint placement's translation whatever the joint angles, and
a geometry's points lie within |placement translation| + (the radius of its local AABB's farthest corner)
of its joint's origin, so

    r_j = max over joints k carried by j (k = j included) of  Σ_{i on the chain j→k} |t_i| + reach_k.   (2)

Certificate. Let every geometry of arm a have moved at most δ_a from configuration q_c to q_s. The distance
between two geometries shrinks by at most the sum of their displacements: ≤ δ_a against the scenery (or an
arm held still), ≤ 2 δ_a within arm a, ≤ δ_a + δ_b between arms a and b. :meth:`SweptBound.is_clear_by`
checks q_c with the security margin of every pair raised by c (one moving geometry) or 2c (two moving
geometries). If q_c passes, each pair is at least margin + c (resp. + 2c) apart there, so at any q_s with
max_a δ_a ≤ c it is still at least ``margin`` apart: q_s is collision-free under the checker's own margin.
Nothing that collides at q_s can pass (the check is conservative; a refused certificate only means the
samples must be looked at more closely, :func:`impactctl.planning.validity.leg_collision`).
"""

from __future__ import annotations

import itertools
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import coal
import numpy as np
import pinocchio as pin

if TYPE_CHECKING:
    from impactctl.robot.collision import CollisionChecker

__all__ = ["SweptBound", "clear_inflated", "direct_reach", "joint_reach", "local_radius"]


def local_radius(geometry: coal.CollisionGeometry) -> float:
    """Largest distance from a geometry's own origin to any of its points [m]: |half extents| for a box,
    the farthest corner of the local AABB otherwise (conservative)."""
    if isinstance(geometry, coal.Box):
        return float(np.linalg.norm(np.asarray(geometry.halfSide)))
    g = geometry.clone()
    g.computeLocalAABB()
    box = g.aabb_local
    corner = np.maximum(np.abs(np.asarray(box.min_)), np.abs(np.asarray(box.max_)))
    return float(np.linalg.norm(corner))


def direct_reach(geometry: pin.GeometryModel, njoints: int, kinds: Sequence[str] | None = None,
                 skip: str = "") -> np.ndarray:
    """Per joint id, the largest distance from its origin to a point of a geometry attached to it directly
    [m] (geometries whose ``kinds`` entry is ``skip`` left out)."""
    direct = np.zeros(njoints)
    for k, obj in enumerate(geometry.geometryObjects):
        if obj.parentJoint == 0 or (kinds is not None and kinds[k] == skip):
            continue
        r = float(np.linalg.norm(obj.placement.translation)) + local_radius(obj.geometry)
        direct[obj.parentJoint] = max(direct[obj.parentJoint], r)
    return direct


def joint_reach(model: pin.Model, direct: np.ndarray) -> np.ndarray:
    """r_j of eq. (2) per joint id of ``model`` [m] (0 for the universe) from the direct reaches of
    :func:`direct_reach`: the largest distance from joint j's origin to any point it carries."""
    reach = np.array(direct, dtype=float)
    for k in range(model.njoints - 1, 0, -1):  # children have larger ids than their parents
        parent = model.parents[k]
        if parent > 0:
            reach[parent] = max(reach[parent], reach[k] + float(np.linalg.norm(model.jointPlacements[k].translation)))
    reach[0] = 0.0
    return reach


#: Geometry data at an inflated margin per bound, least recently used first out, with the clearance its margins
#: are set for and its broad phase. Native and growing with the world's objects (a few MB with 45 parcels on a
#: table), they are kept for the few checkers in use, not for every checker alive (a cached checker whose entry
#: went rebuilds it once); a bound's certificates at another clearance set the margins anew
#: (``GeometryData.setSecurityMargins``, microseconds) instead of building another geometry data (a millisecond).
#: The broad phase is the naive one, as the checker's (the same answers; no tree to build and keep), built anew
#: whenever the margins change.
INFLATED_CACHE_SIZE = 2


@dataclass
class _Inflated:
    """A bound's inflated geometry data, the clearance [m] its margins are set for (None: not yet) and the broad
    phase over it at those margins."""

    data: pin.GeometryData
    clearance: float | None = None
    broad: object = None


_INFLATED: OrderedDict[int, _Inflated] = OrderedDict()
_TOKENS = itertools.count()


def clear_inflated() -> None:
    """Forget the inflated-margin geometry data of every bound (they are rebuilt on the next use)."""
    _INFLATED.clear()


class SweptBound:
    """Eq. (1)-(2) for the planned joints of a :class:`~impactctl.robot.collision.CollisionChecker`, and its
    certificate at inflated margins (module doc). Built from the checker's current geometry: rebuild it
    when the geometry changes (the checker does, see ``CollisionChecker.swept``)."""

    def __init__(self, checker: CollisionChecker) -> None:
        # what the certificate reads of the checker, not the checker itself: the checker holds this bound, and
        # a reference back would make a cycle that keeps both (and the native geometry data of the inflated
        # margins, several MB) alive until a full garbage collection (benchmarks/long.py's memory growth)
        self._model, self._pin_data, self._geometry = checker.model, checker.data, checker.geometry
        self._margin = float(checker.margin)
        model = checker.model
        direct = direct_reach(checker.geometry, model.njoints, [o[0] for o in checker._owner], skip="arm")
        for name in checker.arm_names:  # the arms' own meshes: measured once per arm (Arm.geometry_reach)
            arm = checker.cell.arms[name]
            for j, r in enumerate(arm.geometry_reach):
                if j > 0:
                    jid = model.getJointId(f"{name}/{arm.model.names[j]}")
                    direct[jid] = max(direct[jid], r)
        reach = joint_reach(model, direct)
        joint_of_q = {int(model.joints[j].idx_q): j for j in range(1, model.njoints) if model.joints[j].nq == 1}
        planned = checker._planned_idx
        #: r_j per stacked planned joint [m]
        self.radii = np.array([reach[joint_of_q[int(i)]] for i in planned])
        sizes = [checker.cell.arms[a].nq for a in checker.arm_names]
        self.slices = [slice(int(s), int(s + n)) for s, n in zip(np.cumsum([0, *sizes[:-1]]), sizes, strict=True)]
        moving = set(checker.arm_names)
        objs = checker.geometry.geometryObjects
        moves = np.array([kind in ("arm", "held") and arm in moving and objs[k].parentJoint != 0
                          for k, (kind, arm) in enumerate(checker._owner)], dtype=bool)
        pairs = np.array([(cp.first, cp.second) for cp in checker.geometry.collisionPairs], dtype=int).reshape(-1, 2)
        self._both_moving = moves[pairs[:, 0]] & moves[pairs[:, 1]]
        self._pairs = pairs
        self._n_geometries = len(objs)
        self._token = next(_TOKENS)  # this bound's share of the inflated-margin cache (_INFLATED)

    def cumulative(self, Q: np.ndarray) -> np.ndarray:
        """(n_arms, N) L_a(k): bound (1) on how far any geometry of planned arm a has moved from row 0 of Q
        (N, n) to row k, summed step by step along the rows [m] (non-decreasing)."""
        steps = np.abs(np.diff(Q, axis=0)) * self.radii  # (N-1, n)
        per_arm = np.stack([steps[:, s].sum(axis=1) for s in self.slices])
        return np.concatenate([np.zeros((len(self.slices), 1)), np.cumsum(per_arm, axis=1)], axis=1)

    def is_clear_by(self, q_full: np.ndarray, clearance: float) -> bool:
        """Whether the full configuration is collision-free with every pair's margin raised by ``clearance``
        [m] (twice that for two moving geometries): the certificate of the module doc."""
        gdata, broad = self._data(clearance)
        return not pin.computeCollisions(self._model, self._pin_data, broad, q_full, True)

    def _data(self, clearance: float) -> tuple[pin.GeometryData, object]:
        """The bound's inflated geometry data with every pair's margin at the checker's + ``clearance`` [m]
        (twice that for two moving geometries), and its broad phase."""
        clearance = float(clearance)
        entry = _INFLATED.get(self._token)
        if entry is None:
            entry = _INFLATED[self._token] = _Inflated(pin.GeometryData(self._geometry))
            for req in entry.data.collisionRequests:
                req.enable_contact = False
            while len(_INFLATED) > INFLATED_CACHE_SIZE:
                _INFLATED.popitem(last=False)
        else:
            _INFLATED.move_to_end(self._token)
        if entry.clearance != clearance:
            margins = np.zeros((self._n_geometries, self._n_geometries))
            first, second = self._pairs[:, 0], self._pairs[:, 1]
            margins[first, second] = margins[second, first] = (
                self._margin + np.where(self._both_moving, 2.0, 1.0) * clearance)
            # per pair k, the margin at (first, second): no Python loop over the requests
            entry.data.setSecurityMargins(self._geometry, margins, True, False)
            entry.broad = pin.BroadPhaseManager_NaiveCollisionManager(self._model, self._geometry, entry.data)
            entry.clearance = clearance
        return entry.data, entry.broad
