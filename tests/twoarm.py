"""What the two-arm tests of tests/skills and tests/planning share: a grab → two-arm toss off the symmetry
plane and a squeeze regulator with both dual_panda pads pressing one parcel at home."""

from __future__ import annotations

import numpy as np

from impactctl.robot import load_robot
from impactctl.sim.squeeze import SqueezeRegulator

#: Grab a parcel from the table and toss it with both arms at a target 0.16 m off their symmetry plane.
OFF_PLANE_TOSS = """
cell: dual_panda
objects:
  parcel: {size: [0.13, 0.22, 0.14], mass: 0.34, friction: 0.6, restitution: 0.1,
           pose: {position: [0.39, -0.03, 0.07], rpy: [0.0, 0.0, -0.1]}}
fixtures:
  table: {kind: box, size: [0.25, 0.6, 0.02], pose: {position: [0.375, 0.0, -0.01]}}
  floor: {kind: box, size: [1.0, 1.6, 0.02], pose: {position: [1.02, 0.0, -0.31]}}
steps:
  - {skill: grab, robots: [left, right], object: parcel, lift_height: 0.1}
  - {skill: toss, robots: [left, right], object: parcel, target: {position: [0.62, -0.16, -0.1]}, tolerance_m: 0.03}
"""


def squeeze_pair(force: float = 20.0) -> tuple[SqueezeRegulator, dict[str, slice], np.ndarray, np.ndarray]:
    """A regulator of the dual_panda pads pressing "parcel" with ``force`` [N] along the line between their
    tool points at home: (regulator, the arms' slices, the stacked home configuration, the left pad's normal)."""
    cell = load_robot("dual_panda")
    L, R = cell.arms["left"], cell.arms["right"]
    sl = {"left": slice(0, 7), "right": slice(7, 14)}
    reg = SqueezeRegulator({"left": L, "right": R}, sl, 1e-3)
    pL, pR = L.fk(L.home).translation, R.fk(R.home).translation
    n = (pR - pL) / np.linalg.norm(pR - pL)
    reg.start("left", "parcel", force, n, "right")
    reg.start("right", "parcel", force, -n, "left")
    return reg, sl, np.concatenate([L.home, R.home]), n
