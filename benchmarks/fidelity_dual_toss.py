"""Fidelity families of a grab then a two-arm toss into targets of the cooperative workspace, on and off the
symmetry plane."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from fidelity_common import Context, TaskCase

#: The dual_panda cell's table (top at z = 0) in front of both arms, as in tasks/box_grab_toss.yaml.
TABLE = {"kind": "box", "size": [0.43, 0.80, 0.02], "pose": {"position": [0.44, 0.0, -0.01]}}
#: The floor beyond the table, 0.3 m below its top, where free tosses land.
FLOOR = {"kind": "box", "size": [1.2, 1.6, 0.02], "pose": {"position": [1.26, 0.0, -0.31]}}
#: Height of the landing layer [m]: a bin's rim below the table top, beyond its far edge.
LAYER_Z = -0.10


def _parcel(rng: np.random.Generator) -> dict:
    """A parcel a user would grab with two pads: 8-15 cm deep, 12-24 cm between the pads, 11-18 cm tall."""
    size = [rng.uniform(0.08, 0.15), rng.uniform(0.12, 0.24), rng.uniform(0.11, 0.18)]
    mass = float(round(rng.uniform(0.2, 1.0), 3))
    x = rng.uniform(0.40, 0.52)
    y = rng.uniform(-0.06, 0.06)
    yaw = rng.uniform(-0.2, 0.2)
    s = [round(float(v), 3) for v in size]
    return {"size": s, "mass": mass, "friction": 0.6, "restitution": 0.1,
            "pose": {"position": [round(x, 3), round(y, 3), round(0.5 * s[2], 4)], "rpy": [0.0, 0.0, round(yaw, 3)]}}


def _target(rng: np.random.Generator, off_plane: bool) -> np.ndarray:
    """A target 0.8-0.9 m ahead at the layer height, on the symmetry plane or 0.15-0.3 m off it."""
    y = 0.0 if not off_plane else float(rng.choice([-1.0, 1.0]) * rng.uniform(0.15, 0.30))
    return np.array([round(rng.uniform(0.80, 0.90), 3), round(y, 3), LAYER_Z])


def _task(rng: np.random.Generator, target: np.ndarray, with_bin: bool) -> tuple[dict, dict]:
    parcel = _parcel(rng)
    fixtures: dict = {"table": TABLE, "floor": FLOOR}
    if with_bin:
        side = round(max(parcel["size"]) + rng.uniform(0.15, 0.25), 3)
        depth = 0.20
        fixtures["bin"] = {"kind": "container", "size": [side, side, depth], "wall": 0.01,
                           "pose": {"position": [float(target[0] + 0.5 * side - 0.04), float(target[1]),
                                                 float(round(target[2] - 0.5 * depth, 3))]}}
    toss: dict = {"skill": "toss", "robots": ["left", "right"], "object": "parcel",
                  "target": {"position": target.tolist()}, "tolerance_m": 0.03}
    steps = [{"skill": "grab", "robots": ["left", "right"], "object": "parcel", "lift_height": 0.10},
             toss,
             {"skill": "move", "robots": ["left", "right"],
              "q": [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785] * 2}]
    task = {"cell": "dual_panda", "objects": {"parcel": parcel}, "fixtures": fixtures, "steps": steps,
            "planner": {"seed": 0, "time_budget_s": 2.0}}
    return task, parcel


def family_dual_toss(rng: np.random.Generator, ctx: Context) -> TaskCase:
    """Grab a parcel from the table with both arms, toss it together at a target in the cooperative
    workspace (on or off the symmetry plane), into a bin half the time."""
    off = bool(rng.uniform() < 0.5)
    with_bin = bool(rng.uniform() < 0.5)
    target = _target(rng, off)
    task, parcel = _task(rng, target, with_bin)
    where = "bin" if with_bin else "free"
    return TaskCase("dual_toss", f"{parcel['size']} {parcel['mass']} kg -> {where} at {target.tolist()}", task)


#: Registered families: name -> generator ``(rng, ctx) -> TaskCase``.
FAMILIES: dict[str, Callable[[np.random.Generator, Context], TaskCase]] = {
    "dual_toss": family_dual_toss,
}
