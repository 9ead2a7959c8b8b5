"""Fidelity families of tilting a box by one impulse (sizes, masses and frictions a user would have).

``box_table``: one Panda and a tall parcel (the kind one boxes onto its side: height 12-30 cm, depth
along the push 35-80 % of the height, width 6-30 cm) standing on a table in front of it, 0.1-2 kg,
table friction 0.5-1.0, restitution 0-0.3 or the default, 0.45-0.85 m from the base and up to ±45° to
the side, turned so that one of its faces roughly faces the arm (yaw within ±0.35 rad of that, or the push
direction stated along the parcel's axis); the impact height and the energy margin at their defaults or
stated. Nothing is chosen to suit a particular case; what the skill's conditions refuse is refused (exit 2).
A refusal counts as a non-success: none is classed "infeasible by physics", since no bound independent of
the skill's method excludes the refused parcels (docs/skills_contact.md, "What limits the heavy parcels
near the base").
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from fidelity_common import Context, TaskCase

TABLE_TOP_Z = 0.0  # [m] the table's top (the cell's base stands at z = 0 beside it)


def _parcel(rng: np.random.Generator) -> dict:
    """Size (x = depth along the push, y = width, z = height), mass, friction, maybe restitution."""
    h = rng.uniform(0.12, 0.30)
    size = np.array([rng.uniform(0.35, 0.80) * h, rng.uniform(0.06, 0.30), h]).round(3)
    obj: dict = {"size": size.tolist(), "mass": float(round(rng.uniform(0.1, 2.0), 3)),
                 "friction": float(round(rng.uniform(0.5, 1.0), 2))}
    if rng.uniform() < 0.5:
        obj["restitution"] = float(round(rng.uniform(0.0, 0.3), 2))
    return obj


def family_box_table(rng: np.random.Generator, ctx: Context) -> TaskCase:
    """A tall parcel on a table in front of one Panda, boxed once (module doc)."""
    obj = _parcel(rng)
    r = rng.uniform(0.45, 0.85)
    ang = rng.uniform(-np.pi / 4, np.pi / 4)
    xy = [float(round(r * np.cos(ang), 3)), float(round(r * np.sin(ang), 3))]
    yaw = float(round(ang + rng.uniform(-0.35, 0.35) + np.pi * int(rng.integers(2)), 2))  # x-axis ~ radial
    obj["pose"] = {"position": [*xy, round(TABLE_TOP_Z + 0.5 * obj["size"][2], 4)], "rpy": [0.0, 0.0, yaw]}
    table = {"kind": "box", "size": [0.80, 1.40, 0.02], "pose": {"position": [0.65, 0.0, TABLE_TOP_Z - 0.01]}}
    step: dict = {"skill": "box", "robot": "panda", "object": "p"}
    if rng.uniform() < 0.3:  # a stated push direction: the parcel's x-axis, outwards
        axis = np.array([np.cos(yaw), np.sin(yaw)])
        axis = axis if axis @ np.array(xy) >= 0 else -axis
        step["push_direction"] = axis.round(3).tolist()
    if rng.uniform() < 0.4:
        step["impact_height_ratio"] = float(round(rng.uniform(0.6, 0.9), 2))
    if rng.uniform() < 0.4:
        step["energy_margin"] = float(round(rng.uniform(0.05, 0.4), 2))
    task = {"cell": "panda", "objects": {"p": obj}, "fixtures": {"table": table}, "steps": [step]}
    desc = (f"{obj['size']} {obj['mass']} kg mu {obj['friction']} at {xy} yaw {yaw}"
            + "".join(f" {k} {v}" for k, v in step.items() if k not in ("skill", "robot", "object")))
    return TaskCase("box_table", desc, task)


#: Registered families: name -> generator ``(rng, ctx) -> TaskCase``.
FAMILIES: dict[str, Callable[[np.random.Generator, Context], TaskCase]] = {
    "box_table": family_box_table,
}
