"""A leg whose reached via-point state asks a joint for more than its torque limit, even planned slower, is
planned again to the via-point's other states before the step is refused (a fidelity case at seed 5: a
1.341 kg parcel tossed behind the arm failed with "needs 1.04 x the torque limit of panda_joint5")."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from impactctl.pipeline import plan_file
from impactctl.planning.torque import HeldLoad, torque_excess

HEAVY_TOSS_BEHIND = """
cell: panda
objects:
  p: {size: [0.043, 0.06, 0.1], mass: 1.341, pose: {position: [0.4, 0.23, 0.05]}}
fixtures:
  table: {kind: box, size: [0.4, 0.6, 0.02], pose: {position: [0.5, 0.0, -0.01]}}
  bin: {kind: container, size: [0.26, 0.26, 0.12], wall: 0.01, pose: {position: [-0.782, -0.024, 0.244]}}
steps:
  - {skill: pick, robot: panda, object: p}
  - {skill: toss, robot: panda, object: p, target: {position: [-0.782, -0.024, 0.304], rpy: [0.0, 0.0, -2.9]},
     tolerance_m: 0.03}
"""


def test_the_leg_into_a_release_goes_to_a_state_the_torques_allow(tmp_path: Path) -> None:
    path = tmp_path / "heavy.yaml"
    path.write_text(HEAVY_TOSS_BEHIND, encoding="utf-8")
    planned = plan_file(path, 5)
    assert planned.success and planned.plan is not None, planned.failure
    arm = planned.cell.arms["panda"]
    leg = next(p for p in planned.plan.pieces["panda"] if p.step_index == 1 and p.phase.startswith("release"))
    spec = planned.task.objects["p"]
    grasp = np.asarray(planned.plan.steps[0].data["tool_T_object"]["panda"], float)
    load = HeldLoad("panda", spec.mass, np.asarray(spec.principal_inertia(), float), grasp)
    assert torque_excess([arm], leg.trajectory, [load], fraction=1.0) is None
