"""The cooperative tossing workspace of two arms holding one parcel (Algorithm 3 for a two-arm toss).

The launch states are those the two-arm release NLP (:mod:`impactctl.skills.toss_nlp`) can reach, sampled
grasp-consistently:

1. A parcel ``grasp_width`` [m] wide between the pads (the grab's grasp: each tool's z-axis the inward
   normal of the parcel face nearer its base, along the line between the bases) is placed at a random
   position in front of the arms, turned by a random rotation of at most ``DUAL_TURN_MAX`` (the release's
   turn from its grasp orientation), each tool at one of four turns about its pad normal. Both arms' IK
   (one solution each) gives a grasp-consistent configuration; samples either arm cannot reach are dropped.
2. Per configuration, launch velocities of the parcel (a translation, no spin): a random rising direction
   d (d_z >= 0, as the NLP's release), both arms' minimum-norm joint velocities q̇_i = J_i⁺ [d; 0], scaled
   to the largest speed within the NLP's two-arm bounds — |q̇| <= DUAL_QD_FRACTION q̇_max, the tool speed
   limits, the run-up room q ± q̇|q̇| / (2 ROOM_FRACTION q̈_max) inside the position limits, and the run-up
   dip z - v_z τ / 2 >= ``support_z`` + ``lift_m`` (τ = max |q̇| / (ROOM_FRACTION q̈_max)) — then a random
   fraction of it (uniform in the ball of speeds).
3. Landings per height layer on the 2-D grid, as for one arm (:func:`impactctl.skills.workspace.landing_grid`).

The minimum-norm choice and the fixed grasp make this an inner approximation of what the NLP reaches.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np

from impactctl.errors import ImpactError
from impactctl.skills.geometry import matrix_to_se3, tool_orientations, transform, unit
from impactctl.skills.toss_nlp import DUAL_QD_FRACTION, DUAL_TURN_MAX, Q_MARGIN, ROOM_FRACTION
from impactctl.skills.workspace import TossWorkspace, landing_grid, layer_heights
from impactctl.spatial import exp3

if TYPE_CHECKING:
    from impactctl.robot.model import Arm

__all__ = ["GRASP_WIDTH_M", "cooperative_launches", "cooperative_workspace"]

#: Width of the parcel between the pads [m] (the grab's parcel in tasks/box_grab_toss.yaml).
GRASP_WIDTH_M = 0.20
#: Height of the parcel's CoM above its support once grabbed and lifted [m] (lower launches are not sampled).
LIFT_M = 0.15
#: Sampled parcel positions: x ahead of the bases, z above the support [m].
X_RANGE = (0.15, 0.85)
Z_RANGE = (LIFT_M, 0.75)


def _grasp(arms: Sequence[Arm], p: np.ndarray, R: np.ndarray, d: np.ndarray, width: float,
           rng: np.random.Generator) -> list[np.ndarray] | None:
    """Both arms' IK for the parcel at (p, R): tool i on the face nearer its base, z-axis inward."""
    qs = []
    for sign, arm in zip((1.0, -1.0), arms, strict=True):
        n = sign * (R @ d)  # inward normal of this arm's face
        pad = p - 0.5 * width * n
        R_tool = tool_orientations(n, R @ np.array([0.0, 0.0, -1.0]), 4)[int(rng.integers(4))]
        sol = arm.ik(matrix_to_se3(transform(R_tool, pad)), rng, n_solutions=1, max_restarts=3, q_seed=arm.home)
        if not sol:
            return None
        qs.append(sol[0])
    return qs


def _max_speed(arms: Sequence[Arm], qs: Sequence[np.ndarray], d: np.ndarray, lift_floor: float, z: float) -> float:
    """Largest parcel speed [m/s] along the unit direction ``d`` within the NLP's two-arm bounds (step 2)."""
    s = min(a.ee_v_max for a in arms)
    rates = []
    for arm, q in zip(arms, qs, strict=True):
        lim = arm.limits
        qd = np.linalg.lstsq(arm.jacobian(q), np.concatenate([d, np.zeros(3)]), rcond=None)[0]
        with np.errstate(divide="ignore"):
            s = min(s, float(np.min(DUAL_QD_FRACTION * lim.v_max / np.maximum(np.abs(qd), 1e-12))))
            room = np.maximum(np.minimum(q - lim.q_min - Q_MARGIN, lim.q_max - Q_MARGIN - q), 0.0)
            s = min(s, float(np.min(np.sqrt(2.0 * ROOM_FRACTION * lim.a_max * room) / np.maximum(np.abs(qd), 1e-12))))
        rates.append(np.abs(qd) / (ROOM_FRACTION * lim.a_max))
    if d[2] > 1e-9:  # the run-up dip: z - v_z tau / 2 >= lift_floor, with tau = s max(rates), v_z = s d_z
        k = 0.5 * d[2] * float(np.max(np.concatenate(rates)))
        s = min(s, float(np.sqrt(max(z - lift_floor, 0.0) / k)))
    return max(s, 0.0)


def cooperative_launches(arms: Sequence[Arm], rng: np.random.Generator, samples: int = 2000,
                         velocities_per_sample: int = 16, grasp_width: float = GRASP_WIDTH_M,
                         support_z: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Grasp-consistent launch states (steps 1-2): parcel positions (n, 3) and velocities (n, 3) [m, m/s].

    Args:
        arms: The two arms. samples: Parcel poses tried. grasp_width: Parcel width between the pads [m].
        support_z: Height of the surface the parcel is grabbed from [m] (default: the bases' height).
    """
    if len(arms) != 2:
        raise ImpactError(f"a cooperative workspace needs two arms, got {len(arms)}")
    if samples < 1 or velocities_per_sample < 1:
        raise ImpactError(f"samples = {samples} and velocities_per_sample = {velocities_per_sample} must be >= 1")
    b0, b1 = (np.asarray(a.base.translation, float) for a in arms)
    d = b1 - b0
    d[2] = 0.0
    d = unit(d, "line between the arm bases")
    ahead = np.cross([0.0, 0.0, 1.0], d)  # horizontal, normal to the bases' line
    if float(ahead @ np.array([1.0, 0.0, 0.0])) < 0:
        ahead = -ahead
    z0 = float(0.5 * (b0[2] + b1[2]) if support_z is None else support_z)
    mid = 0.5 * (b0 + b1)
    half = 0.5 * float(np.linalg.norm((b1 - b0)[:2]))
    P, V = [], []
    for _ in range(samples):
        p = mid + rng.uniform(*X_RANGE) * ahead + rng.uniform(-half, half) * d
        p[2] = z0 + rng.uniform(*Z_RANGE)
        axis = unit(rng.normal(size=3), "rotation axis")
        R = exp3(rng.uniform(0.0, DUAL_TURN_MAX) * axis)
        qs = _grasp(arms, p, R, d, grasp_width, rng)
        if qs is None:
            continue
        for _ in range(velocities_per_sample):
            v = unit(rng.normal(size=3), "launch direction")
            v[2] = abs(v[2])
            speed = _max_speed(arms, qs, v, z0 + LIFT_M, float(p[2])) * rng.uniform() ** (1.0 / 3.0)
            P.append(p)
            V.append(speed * v)
    if not P:
        raise ImpactError("no parcel pose in front of the arms is reachable by both",
                          hint="check the cell: the arms must share a work area")
    return np.array(P), np.array(V)


def cooperative_workspace(arms: Sequence[Arm], rng: np.random.Generator, z_min: float = -0.7, z_max: float = 0.5,
                          step: float = 0.1, samples: int = 2000, velocities_per_sample: int = 16,
                          resolution: float = 0.05, grasp_width: float = GRASP_WIDTH_M,
                          progress: Callable[[int, int], None] | None = None) -> TossWorkspace:
    """The tossing workspace of ``arms`` (two) holding one parcel together, per height layer (module doc)."""
    if not (np.isfinite(resolution) and resolution > 0):
        raise ImpactError(f"resolution = {resolution} must be > 0")
    zs = layer_heights(z_min, z_max, step)
    p0, v0 = cooperative_launches(arms, rng, samples, velocities_per_sample, grasp_width)
    center = np.mean([arm.base.translation[:2] for arm in arms], axis=0)
    return landing_grid(zs, p0, v0, p0, center, resolution, rng, progress)
