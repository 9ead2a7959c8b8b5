"""Fidelity families of a grab then a two-arm toss into targets of the cooperative workspace, on and off the
symmetry plane."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from fidelity_common import Context, TaskCase

#: A table (top at z = 0, the bases' height) in front of both arms, the parcel on it.
TABLE = {"kind": "box", "size": [0.25, 0.36, 0.02], "pose": {"position": [0.375, 0.0, -0.01]}}
TABLE_EDGE_X = 0.50  # [m] its far edge
TABLE_HALF_Y = 0.18  # [m] its side edges
#: A bin is this much wider than the parcel's longest edge (it turns in flight; the rim is 7.5 cm away).
BIN_ROOM_M = 0.15
#: The floor beyond the table, 0.3 m below its top, where free tosses land.
FLOOR = {"kind": "box", "size": [1.0, 1.6, 0.02], "pose": {"position": [1.02, 0.0, -0.31]}}
#: Height of the landing layer [m]: a bin's rim below the table top, beyond its far edge.
LAYER_Z = -0.10
#: Samples of the cooperative workspace the targets are drawn from (a property of the cell: fixed seed).
WORKSPACE_SAMPLES = 1200

_TARGET_CELLS: dict[str, np.ndarray] = {}


def target_cells() -> np.ndarray:
    """Centres (x, y) [m] of the interior cells (all 8 neighbours occupied) of dual_panda's cooperative
    tossing workspace at ``LAYER_Z`` beyond the table (computed once)."""
    if "cells" not in _TARGET_CELLS:
        from impactctl.robot import load_robot
        from impactctl.skills.cooperative_workspace import cooperative_workspace

        cell = load_robot("dual_panda")
        ws = cooperative_workspace([cell.arms["left"], cell.arms["right"]], np.random.default_rng(0),
                                   LAYER_Z, LAYER_Z + 0.05, 0.1, samples=WORKSPACE_SAMPLES, velocities_per_sample=16)
        occ = ws.occupancy[0]
        inner = occ.copy()
        for di in (-1, 0, 1):
            for dj in (-1, 0, 1):
                inner[1:-1, 1:-1] &= occ[1 + di:occ.shape[0] - 1 + di, 1 + dj:occ.shape[1] - 1 + dj]
        inner[[0, -1], :] = False
        inner[:, [0, -1]] = False
        i, j = np.nonzero(inner)
        xy = np.stack([ws.origin[0] + (i + 0.5) * ws.resolution, ws.origin[1] + (j + 0.5) * ws.resolution], axis=1)
        _TARGET_CELLS["cells"] = xy[xy[:, 0] >= TABLE_EDGE_X + 0.12]
        _TARGET_CELLS["resolution"] = np.array(ws.resolution)
    return _TARGET_CELLS["cells"]


def _parcel(rng: np.random.Generator) -> dict:
    """A parcel a user would grab with two pads: 8-15 cm deep, 12-24 cm between the pads, 11-18 cm tall."""
    size = [rng.uniform(0.08, 0.15), rng.uniform(0.12, 0.24), rng.uniform(0.11, 0.18)]
    mass = float(round(rng.uniform(0.2, 1.0), 3))
    x = rng.uniform(0.33, 0.42)
    y = rng.uniform(-0.06, 0.06)
    yaw = rng.uniform(-0.2, 0.2)
    s = [round(float(v), 3) for v in size]
    return {"size": s, "mass": mass, "friction": 0.6, "restitution": 0.1,
            "pose": {"position": [round(x, 3), round(y, 3), round(0.5 * s[2], 4)], "rpy": [0.0, 0.0, round(yaw, 3)]}}


def _target(rng: np.random.Generator, off_plane: bool, min_x: float) -> np.ndarray | None:
    """A target in an interior cell of the cooperative workspace, at least ``min_x`` ahead: on the symmetry
    plane (y = 0, both cells beside it inside) or at least 0.15 m off it (anywhere in its cell); None when
    no such cell is that far ahead."""
    cells = target_cells()
    h = 0.5 * float(_TARGET_CELLS["resolution"])
    cells = cells[cells[:, 0] >= min_x]
    if off_plane:
        pick = cells[np.abs(cells[:, 1]) - h >= 0.15]
        if len(pick) == 0:
            return None
        c = pick[int(rng.integers(len(pick)))]
        xy = c + rng.uniform(-h, h, size=2)
    else:
        plus = {round(float(x), 4) for x, y in cells if abs(y - h) < 1e-9}
        minus = {round(float(x), 4) for x, y in cells if abs(y + h) < 1e-9}
        xs = sorted(plus & minus)
        if not xs:
            return None
        xy = np.array([xs[int(rng.integers(len(xs)))] + rng.uniform(-h, h), 0.0])
    return np.array([round(float(xy[0]), 3), round(float(xy[1]), 3), LAYER_Z], dtype=float)


def _bin_side(target: np.ndarray) -> float:
    """The widest square bin centred on ``target`` whose footprint stays clear of the table's [m]."""
    return 2.0 * max(float(target[0]) - TABLE_EDGE_X, abs(float(target[1])) - TABLE_HALF_Y) - 0.02


def _task(rng: np.random.Generator, off_plane: bool, with_bin: bool) -> tuple[dict, dict, np.ndarray]:
    parcel = _parcel(rng)
    span = float(max(parcel["size"]))
    target = None
    for _ in range(40 if with_bin else 0):  # a target with room for a bin beside the table
        t = _target(rng, off_plane, TABLE_EDGE_X + 0.12)
        if t is not None and _bin_side(t) >= span + BIN_ROOM_M:
            target = t
            break
    if target is None:  # no room for a bin there: a free toss
        with_bin = False
        target = _target(rng, off_plane, TABLE_EDGE_X + 0.12)
    assert target is not None  # the workspace reaches beyond the table (checked by tests/skills/test_workspace.py)
    fixtures: dict = {"table": TABLE, "floor": FLOOR}
    if with_bin:
        side = round(float(min(_bin_side(target), span + 0.30)), 3)
        depth = 0.20
        fixtures["bin"] = {"kind": "container", "size": [side, side, depth], "wall": 0.01,
                           "pose": {"position": [float(target[0]), float(target[1]),
                                                 float(round(target[2] - 0.5 * depth, 3))]}}
    toss: dict = {"skill": "toss", "robots": ["left", "right"], "object": "parcel",
                  "target": {"position": target.tolist()}, "tolerance_m": 0.03}
    steps = [{"skill": "grab", "robots": ["left", "right"], "object": "parcel", "lift_height": 0.10},
             toss,
             {"skill": "move", "robots": ["left", "right"],
              "q": [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785] * 2}]
    task = {"cell": "dual_panda", "objects": {"parcel": parcel}, "fixtures": fixtures, "steps": steps,
            "planner": {"seed": 0, "time_budget_s": 2.0}}
    return task, parcel, target


def family_dual_toss(rng: np.random.Generator, ctx: Context) -> TaskCase:
    """Grab a parcel from the table with both arms, toss it together at a target in the cooperative
    workspace (on or off the symmetry plane), into a bin half the time."""
    off = bool(rng.uniform() < 0.5)
    with_bin = bool(rng.uniform() < 0.5)
    task, parcel, target = _task(rng, off, with_bin)
    with_bin = "bin" in task["fixtures"]
    where = "bin" if with_bin else "free"
    return TaskCase("dual_toss", f"{parcel['size']} {parcel['mass']} kg -> {where} at {target.tolist()}", task)


#: Registered families: name -> generator ``(rng, ctx) -> TaskCase``.
FAMILIES: dict[str, Callable[[np.random.Generator, Context], TaskCase]] = {
    "dual_toss": family_dual_toss,
}
