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

from collections.abc import Sequence
from typing import TYPE_CHECKING

import coal
import numpy as np
import pinocchio as pin

if TYPE_CHECKING:
    from impactctl.robot.collision import CollisionChecker

__all__ = ["Margins", "SweptBound", "direct_reach", "joint_reach", "local_radius"]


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


class Margins:
    """The security margins of a checker's one geometry data: the checker's own (clearance 0, what its validity
    queries read) or a certificate's, every pair's raised by a clearance c (2 c for two moving geometries).

    The certificates and the plain queries share the geometry data and its broad phase (the naive manager
    recomputes its objects' inflation from the current margins at every query): switching costs one
    ``GeometryData.setSecurityMargins`` (microseconds, the per-clearance maps kept) where a second geometry data
    per bound cost a millisecond to build. Every query sets the margins it needs first (:meth:`use`); the values
    set are exactly those a geometry data built for that clearance alone holds (the margins only: nothing else of
    a collision request changes, ``sync_distance_upper_bound`` off).
    """

    def __init__(self, geometry: pin.GeometryModel, data: pin.GeometryData, margin: float, pairs: np.ndarray,
                 both_moving: np.ndarray) -> None:
        """``pairs``: (k, 2) every collision pair (first, second) of the geometry; ``both_moving``: (k,) per pair,
        whether both its geometries move with the planned arms."""
        self._geometry, self._data, self._margin = geometry, data, float(margin)
        index = np.asarray(pairs, dtype=np.intp).reshape(-1, 2)
        self._first, self._second = index[:, 0], index[:, 1]
        self._factor = np.where(np.asarray(both_moving, dtype=bool), 2.0, 1.0)
        self._n = len(geometry.geometryObjects)
        self._maps: dict[float, np.ndarray] = {}
        #: The clearance [m] the margins are set for (None: not set yet).
        self.clearance: float | None = None
        self.use(0.0)

    def use(self, clearance: float) -> None:
        """Set every pair's margin to the checker's + ``clearance`` [m] (twice that for two moving geometries)."""
        if clearance == self.clearance:
            return
        margins = self._maps.get(clearance)
        if margins is None:
            margins = np.zeros((self._n, self._n))
            # per pair k, the margin at (first, second): no Python loop over the requests
            margins[self._first, self._second] = margins[self._second, self._first] = (
                self._margin + self._factor * clearance)
            self._maps[clearance] = margins
        self._data.setSecurityMargins(self._geometry, margins, True, False)
        self.clearance = clearance


class SweptBound:
    """Eq. (1)-(2) for the planned joints of a :class:`~impactctl.robot.collision.CollisionChecker`, and its
    certificate at inflated margins (module doc). Built from the checker's current geometry: rebuild it
    when the geometry changes (the checker does, see ``CollisionChecker.swept``)."""

    def __init__(self, checker: CollisionChecker) -> None:
        # what the certificate reads of the checker, not the checker itself: the checker holds this bound, and
        # a reference back would make a cycle that keeps both (and their native geometry data) alive until a
        # full garbage collection (benchmarks/long.py's memory growth)
        self._model, self._pin_data = checker.model, checker.data
        self._broad, self._margins = checker._broad, checker._margins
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

    def cumulative(self, Q: np.ndarray) -> np.ndarray:
        """(n_arms, N) L_a(k): bound (1) on how far any geometry of planned arm a has moved from row 0 of Q
        (N, n) to row k, summed step by step along the rows [m] (non-decreasing)."""
        steps = np.abs(np.diff(Q, axis=0)) * self.radii  # (N-1, n)
        per_arm = np.stack([steps[:, s].sum(axis=1) for s in self.slices])
        return np.concatenate([np.zeros((len(self.slices), 1)), np.cumsum(per_arm, axis=1)], axis=1)

    def is_clear_by(self, q_full: np.ndarray, clearance: float) -> bool:
        """Whether the full configuration is collision-free with every pair's margin raised by ``clearance``
        [m] (twice that for two moving geometries): the certificate of the module doc."""
        self._margins.use(float(clearance))
        return not pin.computeCollisions(self._model, self._pin_data, self._broad, q_full, True)
