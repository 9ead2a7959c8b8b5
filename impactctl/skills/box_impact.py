"""The box impact with a real pad and a real arm: where the impulse acts, and how big it is (eqs. 13-16).

The pad is the flat face of the closed fingertips (the arm's collision boxes that reach the tool point's
plane, :func:`pad_face`): 17.5 × 30.4 mm on the Panda. The face it hits turns about the pivot O right after
the impact, so the face's normal velocity grows with the height above O while the (translating) pad's is
the same everywhere: the plastic contact persists only along the pad's **lowest edge**, which is where the
impulse acts (measured in PyBullet: the force at the two lowest corners). The skill therefore places the
pad's lowest edge at the impact point M and evaluates the arm's inertia at that point
(:func:`contact_inertia`, the point Jacobian J_C = J_v − [c]ₓ J_ω).

The impact (:func:`solve_impact`) is the velocity-level model of the simulated world (and of any rigid
contact solver): the parcel pinned at O has the mobility r rᵀ/I_O at C (r = ê × OC), the arm Λ_C⁻¹;
W = Λ_C⁻¹ + r rᵀ/I_O; the relative velocity pad − face c = c₀ − W J (c₀ the pad's velocity before, J the
impulse on the parcel). Plastic: c·û = 0 after. Coulomb with μ_pad: either the pad sticks (c = 0,
|J_t| ≤ μ_pad J_n) or it slides and J_t = μ_pad J_n ĉ_t (the friction on the face along the pad's slip
relative to it). J and ω = rᵀJ/I_O scale with |c₀|, so one solve per direction of approach gives the speed
that yields ω⁺ (eq. 18). The sticking approach along r (:mod:`impactctl.skills.boxing`) is one direction
of the family; a flatter approach needs less speed from the arm and leaves more weight on the pivot.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

if TYPE_CHECKING:
    from impactctl.robot.model import Arm

__all__ = ["ImpactSolution", "PadFace", "contact_inertia", "contact_jacobian", "pad_face", "solve_impact"]

#: Pad corners within this distance of the tool point's plane belong to the pad face [m].
PAD_PLANE_TOL = 1e-3
#: Corners within this height of the lowest one form the pad's lowest edge [m].
EDGE_TOL = 1e-3


@dataclass(frozen=True)
class PadFace:
    """The pad's corners (n, 2) in the tool frame's x-y plane [m] (the tool z-axis is the approach)."""

    corners: np.ndarray

    def edge(self, R_tool: np.ndarray) -> tuple[np.ndarray, float]:
        """For the tool orientation ``R_tool`` (world): the offset [m] from the tool point to the midpoint of
        the pad's lowest edge (world) and the pad's height above that edge [m]."""
        pts = self.corners @ np.asarray(R_tool, float)[:, :2].T  # (n, 3) world offsets
        z = pts[:, 2]
        low = pts[z <= z.min() + EDGE_TOL]
        return low.mean(axis=0), float(z.max() - z.min())

    def edge_half_length(self, R_tool: np.ndarray) -> float:
        """Half the length of the pad's lowest edge [m] for the tool orientation ``R_tool`` (world)."""
        pts = self.corners @ np.asarray(R_tool, float)[:, :2].T
        low = pts[pts[:, 2] <= pts[:, 2].min() + EDGE_TOL]
        return float(np.max(np.linalg.norm(low - low.mean(axis=0), axis=1)))


@lru_cache(maxsize=8)
def _pad_corners(arm: Arm) -> tuple[tuple[float, float], ...]:
    model, geom = arm.model, arm.geometry
    data = model.createData()
    pin.forwardKinematics(model, data, arm.home)
    tool = pin.updateFramePlacement(model, data, arm.tool_frame_id)
    last = model.njoints - 1
    pts: list[np.ndarray] = []
    for obj in geom.geometryObjects:
        half = getattr(obj.geometry, "halfSide", None)
        if obj.parentJoint != last or half is None:
            continue
        M = tool.actInv(data.oMi[obj.parentJoint] * obj.placement)
        for sx in (-1, 1):
            for sy in (-1, 1):
                for sz in (-1, 1):
                    pts.append(M.act(np.array([sx, sy, sz]) * np.asarray(half)))
    if not pts:
        return ((0.0, 0.0),)
    P = np.array(pts)
    face = P[P[:, 2] >= P[:, 2].max() - PAD_PLANE_TOL]
    return tuple((float(x), float(y)) for x, y in face[:, :2])


def pad_face(arm: Arm) -> PadFace:
    """The pad of ``arm``: the corners of its tool-link collision boxes in the plane of the foremost ones
    (the closed fingertips of the Panda); a point pad when the arm has no such boxes."""
    return PadFace(np.array(_pad_corners(arm)))


def contact_jacobian(arm: Arm, q: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """J_C = J_v − [offset]ₓ J_ω (3, n): the velocity of the point ``offset`` [m] (world) from the tool point."""
    J = arm.jacobian(q)
    c = np.asarray(offset, float)
    skew = np.array([[0.0, -c[2], c[1]], [c[2], 0.0, -c[0]], [-c[1], c[0], 0.0]])
    return np.asarray(J[:3] - skew @ J[3:])


def contact_inertia(arm: Arm, q: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """Λ_C = (J_C M⁻¹ J_Cᵀ)⁻¹ [kg]: the arm's translational operational-space inertia at the point
    ``offset`` [m] (world) from the tool point (:func:`contact_jacobian`)."""
    Jc = contact_jacobian(arm, q, offset)
    return np.asarray(np.linalg.inv(Jc @ np.linalg.solve(arm.mass_matrix(q), Jc.T)))


@dataclass(frozen=True)
class ImpactSolution:
    """The impulse J on the parcel [N s] (world), ω = rᵀJ/I_O [rad/s], whether the pad sticks, and the
    friction it uses |J_t|/J_n."""

    impulse: np.ndarray
    omega: float
    sticking: bool
    friction_used: float


def solve_impact(mobility_arm: np.ndarray, r: np.ndarray, inertia_pivot: float, c0: np.ndarray,
                 normal: np.ndarray, mu: float, samples: int = 720) -> ImpactSolution | None:
    """The plastic Coulomb impact of the module doc for the pad velocity ``c0`` [m/s] (the face at rest):
    ``mobility_arm`` Λ_C⁻¹ [1/kg], ``r`` = ê × OC [m], ``normal`` û (into the face), μ_pad ``mu``.
    None when the pad does not press (c₀·û ≤ 0 or no impulse with J_n > 0)."""
    u = np.asarray(normal, float)
    c0 = np.asarray(c0, float)
    W = np.asarray(mobility_arm, float) + np.outer(r, r) / inertia_pivot
    if not float(c0 @ u) > 0:
        return None
    J = np.linalg.solve(W, c0)
    Jn = float(J @ u)
    if Jn > 0 and np.linalg.norm(J - Jn * u) <= mu * Jn * (1 + 1e-9):
        return ImpactSolution(J, float(r @ J) / inertia_pivot, True, float(np.linalg.norm(J - Jn * u)) / Jn)
    # sliding: J = J_n (û + μ s), s the unit slip direction in the face's plane, c·û = 0, c_t ∥ s
    t1 = np.array([0.0, 0.0, 1.0]) - u[2] * u
    t1 /= np.linalg.norm(t1)
    t2 = np.cross(u, t1)
    best: tuple[float, np.ndarray] | None = None
    lo, hi = 0.0, 2.0 * np.pi
    for _ in range(3):  # coarse scan, then two refinements around the best angle
        phi = np.linspace(lo, hi, samples, endpoint=False)
        s = np.cos(phi)[:, None] * t1 + np.sin(phi)[:, None] * t2
        a = u + mu * s
        Wa = a @ W.T
        un = Wa @ u
        ok = un > 1e-12
        jn = np.where(ok, float(c0 @ u) / np.where(ok, un, 1.0), 0.0)
        c = c0 - jn[:, None] * Wa
        ct = c - (c @ u)[:, None] * u
        norm = np.linalg.norm(ct, axis=1)
        score = np.where(ok & (jn > 0), np.einsum("ij,ij->i", ct, s) / np.maximum(norm, 1e-15), -np.inf)
        k = int(np.argmax(score))
        if not np.isfinite(score[k]):
            return None
        best = (float(jn[k]), a[k])
        step = (hi - lo) / samples
        lo, hi = float(phi[k] - 2 * step), float(phi[k] + 2 * step)
    assert best is not None
    J = best[0] * best[1]
    return ImpactSolution(J, float(r @ J) / inertia_pivot, False, mu)

