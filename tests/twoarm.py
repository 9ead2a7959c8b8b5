"""What the two-arm tests of tests/skills and tests/planning share: a grab → two-arm toss off the symmetry
plane, both arms grabbing a parcel at the origin (:func:`grabbed`) and a squeeze regulator with both dual_panda
pads pressing one parcel at home."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from impactctl.robot import load_robot
from impactctl.sequencer import initial_world
from impactctl.sim.squeeze import SqueezeRegulator
from impactctl.skills.base import SkillContext
from impactctl.skills.geometry import inverse, se3_to_matrix
from impactctl.skills.grab import GrabSkill
from impactctl.taskfile import parse_taskfile

#: The dual_panda's arms, in the order of their stacked configuration.
ARMS = ("left", "right")

#: Both arms grab a parcel standing on the ground at the origin, between them.
GRAB_AT_ORIGIN = """
cell: dual_panda
objects:
  parcel: {size: [0.2, 0.1, 0.15], mass: 0.5, pose: {position: [0.0, 0.0, 0.075]}}
steps:
  - {skill: grab, robots: [left, right], object: parcel}
"""


@dataclass(frozen=True)
class Grabbed:
    """The grab of :data:`GRAB_AT_ORIGIN` planned with seed 0: the cell, the parcel's pose (4 x 4) and the grab's
    contact states (stacked, at rest after the squeeze), best first."""

    cell: Any
    T0: np.ndarray
    contacts: tuple[np.ndarray, ...]

    def grasps(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """Each arm's tool-to-parcel transform when the arms stand at ``q`` (stacked) holding the parcel at T0."""
        return {a: inverse(se3_to_matrix(self.cell.arms[a].fk(qa))) @ self.T0
                for a, qa in zip(ARMS, np.split(q, 2), strict=True)}


def grabbed() -> Grabbed:
    """Plan :data:`GRAB_AT_ORIGIN`'s grab (seed 0)."""
    cell = load_robot("dual_panda")
    task = parse_taskfile(GRAB_AT_ORIGIN)
    world = initial_world(task, cell)
    plan = GrabSkill().plan(task.steps[0], SkillContext(cell, task, world, 0, np.random.default_rng(0)))
    return Grabbed(cell, world.objects["parcel"].pose.as_matrix(), tuple(c.q for c in plan.via_points[0].candidates))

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
