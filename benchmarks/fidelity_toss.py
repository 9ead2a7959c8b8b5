"""Fidelity families of single-arm tosses: free, into a container, picked from a table then tossed."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from fidelity_common import BASE_CLEARANCE_M, GROUND_Z, Context, TaskCase, home_collision


def _parcel(rng: np.random.Generator) -> dict:
    size = rng.uniform(0.04, 0.15, size=3).round(3)
    return {"size": size.tolist(), "mass": float(round(rng.uniform(0.05, 1.5), 3))}


def _target(rng: np.random.Generator, ctx: Context, min_z: float,
            min_radius: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """A landing point of the workspace samples at least ``min_z`` high and ``min_radius`` from the base."""
    idx = np.flatnonzero((ctx.targets[:, 2] >= min_z) & (np.linalg.norm(ctx.targets[:, :2], axis=1) >= min_radius))
    i = int(rng.choice(idx))
    return ctx.targets[i].round(3), ctx.velocities[i].round(2)


def _toss_step(rng: np.random.Generator, target: np.ndarray, v_land: np.ndarray) -> dict:
    step: dict = {"skill": "toss", "robot": "panda", "object": "p", "target": {"position": target.tolist()},
                  "tolerance_m": 0.03}
    if rng.uniform() < 0.4:
        step["landing_velocity"] = v_land.tolist()
    if rng.uniform() < 0.25:
        step["target"]["rpy"] = [0.0, 0.0, float(round(rng.uniform(-np.pi, np.pi), 2))]
    return step


def family_toss_free(rng: np.random.Generator, ctx: Context) -> TaskCase:
    """A held parcel tossed anywhere in the workspace above the ground, no fixtures."""
    obj = _parcel(rng)
    min_z = GROUND_Z + 0.5 * float(np.linalg.norm(obj["size"])) + 0.02
    target, v = _target(rng, ctx, min_z)
    step = _toss_step(rng, target, v)
    task = {"cell": "panda", "objects": {"p": {**obj, "held_by": "panda"}}, "steps": [step]}
    return TaskCase("toss_free", f"{obj['size']} {obj['mass']} kg -> {target.tolist()}", task)


def family_toss_container(rng: np.random.Generator, ctx: Context) -> TaskCase:
    """A held parcel tossed into an open container whose opening is centred on the target."""
    obj = _parcel(rng)
    inner = float(max(obj["size"][:2])) + rng.uniform(0.12, 0.25)
    depth = float(round(rng.uniform(0.10, 0.2), 3))
    side = round(inner + 0.02, 3)
    for _ in range(200):  # a bin the arm does not stand in at home (fidelity_common.home_collision)
        target, v = _target(rng, ctx, GROUND_Z + depth, min_radius=BASE_CLEARANCE_M + side / np.sqrt(2))
        bin_ = {"kind": "container", "size": [side, side, depth], "wall": 0.01,
                "pose": {"position": [float(target[0]), float(target[1]), float(round(target[2] - 0.5 * depth, 3))]}}
        task = {"cell": "panda", "objects": {"p": {**obj, "held_by": "panda"}}, "fixtures": {"bin": bin_},
                "steps": [{"skill": "toss", "robot": "panda", "object": "p", "target": {"position": target.tolist()}}]}
        if home_collision(task) is None:
            break
    task["steps"] = [_toss_step(rng, target, v)]
    return TaskCase("toss_container", f"{obj['size']} {obj['mass']} kg -> bin at {target.tolist()}", task)


def family_pick_toss(rng: np.random.Generator, ctx: Context) -> TaskCase:
    """Pick a parcel from a table in front of the arm, then toss it (into a container half the time)."""
    obj = _parcel(rng)
    obj["size"][2] = float(min(obj["size"][2], 0.10))
    ang = rng.uniform(-0.6, 0.6)
    r = rng.uniform(0.40, 0.60)
    table = {"kind": "box", "size": [0.40, 0.60, 0.02],
             "pose": {"position": [0.5, 0.0, -0.01]}}
    # the whole footprint on the table, 1 cm in from its edges (a user does not put a parcel over the edge;
    # validate refuses an unsupported one): the draw clamped, so the other cases stay as they were
    half = 0.5 * np.asarray(obj["size"][:2]) + 0.01
    xy = [float(round(np.clip(r * np.cos(ang), 0.3 + half[0], 0.7 - half[0]), 3)),
          float(round(np.clip(r * np.sin(ang), -0.3 + half[1], 0.3 - half[1]), 3))]
    obj["pose"] = {"position": [*xy, round(0.5 * obj["size"][2], 4)]}
    fixtures: dict = {"table": table}
    min_z = GROUND_Z + 0.5 * float(np.linalg.norm(obj["size"])) + 0.02
    with_bin = rng.uniform() < 0.5
    side = round(float(max(obj["size"][:2])) + 0.2, 3)
    reach = (BASE_CLEARANCE_M + side / np.sqrt(2)) if with_bin else 0.0
    depth = 0.12
    for _ in range(200):  # a target (and its bin) away from the table, the bin clear of the arm at home
        target, v = _target(rng, ctx, min_z, min_radius=reach)
        pad = side / 2 if with_bin else 0.0
        if 0.3 - pad <= target[0] <= 0.7 + pad and abs(target[1]) <= 0.3 + pad:
            continue
        if not with_bin:
            break
        fixtures["bin"] = {"kind": "container", "size": [side, side, depth], "wall": 0.01,
                           "pose": {"position": [float(target[0]), float(target[1]),
                                                 float(round(target[2] - 0.5 * depth, 3))]}}
        if home_collision({"cell": "panda", "objects": {"p": obj}, "fixtures": fixtures,
                           "steps": [{"skill": "pick", "robot": "panda", "object": "p"}]}) is None:
            break
    steps = [{"skill": "pick", "robot": "panda", "object": "p"}, _toss_step(rng, target, v)]
    task = {"cell": "panda", "objects": {"p": obj}, "fixtures": fixtures, "steps": steps}
    return TaskCase("pick_toss", f"pick at {xy}, {obj['size']} {obj['mass']} kg -> {target.tolist()}", task)


#: Registered families: name -> generator ``(rng, ctx) -> TaskCase``.
FAMILIES: dict[str, Callable[[np.random.Generator, Context], TaskCase]] = {
    "toss_free": family_toss_free,
    "toss_container": family_toss_container,
    "pick_toss": family_pick_toss,
}
