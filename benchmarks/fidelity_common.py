"""What the fidelity benchmark's families share: the generated case, the tossing-workspace context and the
cell's constants (see :mod:`fidelity`)."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import yaml

if TYPE_CHECKING:
    from impactctl.robot import Cell

ROOT = Path(__file__).resolve().parent.parent
HOME_Q = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
GROUND_Z = 0.0  # [m] the simulation's ground plane (where the base stands)
BASE_CLEARANCE_M = 0.25  # [m] a container's corners stay this far from the arm's base axis


@dataclass(frozen=True)
class TaskCase:
    """One generated task file: its family, a short description and the YAML content."""

    family: str
    description: str
    task: dict


@dataclass(frozen=True)
class Context:
    """What families share: the single-arm tossing workspace (occupied cell centres per layer)."""

    targets: np.ndarray  # (n, 3) [m] landing points of the sampled launches
    velocities: np.ndarray  # (n, 3) [m/s] their landing velocities


def build_context(rng: np.random.Generator, samples: int = 600) -> Context:
    """Launch samples of the Panda's tossing workspace (Algorithm 3) landing above the ground."""
    from impactctl.robot import load_robot
    from impactctl.skills.ballistics import landing_times
    from impactctl.skills.workspace import reachable_workspace

    cell = load_robot("panda")
    reach = reachable_workspace(list(cell.arms.values()), rng, samples=samples, velocities_per_sample=12)
    p0, v0 = reach.launches
    keep = p0[:, 2] > 0.15  # a release well above the ground
    p0, v0 = p0[keep], v0[keep]
    z = rng.uniform(GROUND_Z + 0.10, 0.6, size=p0.shape[0])
    t = np.array([landing_times(p0[i:i + 1], v0[i:i + 1], z[i])[0] for i in range(p0.shape[0])])
    ok = np.isfinite(t) & (t > 0.15)
    t, p0, v0, z = t[ok], p0[ok], v0[ok], z[ok]
    land = p0 + v0 * t[:, None] + 0.5 * np.array([0.0, 0.0, -9.81]) * t[:, None] ** 2
    vel = v0 + np.array([0.0, 0.0, -9.81]) * t[:, None]
    r = np.linalg.norm(land[:, :2], axis=1)
    ok = (r > 0.35) & (r < 1.3)
    return Context(land[ok], vel[ok])


@lru_cache(maxsize=1)
def _panda() -> Cell:
    from impactctl.robot import load_robot

    return load_robot("panda")


def home_collision(task: dict) -> str | None:
    """What the arm at home collides with in the world of a generated single-arm ``task`` (the planner's own
    checker, :func:`impactctl.planning.world_model.planning_checker`, with its margin), or None. A user places
    a container where the arm can start: a case whose bin encloses the hand at home is not one they would
    write (the run refuses it: "panda starts this step in collision"). None, too, when the task does not
    parse (the run reports that)."""
    from impactctl.errors import ImpactError
    from impactctl.planning.world_model import PLANNING_MARGIN, planning_checker
    from impactctl.robot.collision import fixture_geometries
    from impactctl.scene import ground_height
    from impactctl.sequencer import initial_world
    from impactctl.taskfile.check import parse_taskfile

    try:
        tf = parse_taskfile(yaml.safe_dump(task, sort_keys=False))
    except ImpactError:
        return None
    cell = _panda()
    checker = planning_checker(cell, ("panda",), initial_world(tf, cell), {n: o.size for n, o in tf.objects.items()},
                               fixture_geometries(tf.fixtures), ground_height(tf.fixtures), PLANNING_MARGIN)
    where = checker.first_collision(np.asarray(cell.arms["panda"].home, dtype=float))
    return None if where is None else str(where)
