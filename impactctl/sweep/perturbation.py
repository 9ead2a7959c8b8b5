"""What a Monte Carlo sample changes in the executed world, and how it is drawn.

The plan is computed once, for the nominal task; each sample executes it in a world that differs from the
nominal one the way a real cell does (the paper's open problem, sec. VIII):

* **release timing** — the gripper or suction cup lets go ``ε ~ N(0, σ_t)`` [s] later than planned (one draw
  per release event);
* **object mass and inertia** — scaled together by ``1 + δ_m``, ``δ_m ~ N(0, σ_m)`` (the shape is known, the
  contents are not), per object;
* **friction** and **restitution** — scaled by ``1 + δ``, per object (restitution clipped to [0, 1]).

Relative draws are truncated at ``MIN_SCALE`` so that no sample has a non-physical (≤ 0) value. The tracking
controller keeps the *nominal* model (it cannot know the true mass): only the simulated world changes.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from impactctl.errors import ImpactError
from impactctl.plan_types import SequencePlan
from impactctl.skills.payloads import ReleaseData, release_delay_s
from impactctl.taskfile import TaskFile

__all__ = ["MIN_SCALE", "Perturbation", "SampleDraw", "draw_sample", "perturbed_plan",
           "perturbed_task"]

#: Smallest scale factor a relative draw may give (a truncated normal: mass, friction, restitution > 0).
MIN_SCALE = 0.05


class PerturbationError(ImpactError):
    """A perturbation parameter is out of range (negative or not finite)."""

    exit_code = 2


@dataclass(frozen=True)
class Perturbation:
    """Standard deviations of the executed world's deviations from the nominal one.

    Attributes:
        release_jitter_s: Release-time error σ_t [s] (≥ 0).
        mass_rel: Relative mass (and inertia) error σ_m [-] (≥ 0).
        friction_rel: Relative friction error [-] (≥ 0).
        restitution_rel: Relative restitution error [-] (≥ 0).
    """

    release_jitter_s: float = 0.0
    mass_rel: float = 0.0
    friction_rel: float = 0.0
    restitution_rel: float = 0.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise PerturbationError(f"--{f.name.replace('_', '-')} must be a finite value >= 0, got {value}",
                                        hint="a standard deviation cannot be negative; 0 turns the perturbation off")


@dataclass(frozen=True)
class SampleDraw:
    """The draws of one sample.

    Attributes:
        index: Sample index in the sweep.
        release_offsets_s: Per release event (in plan order), the release-time error [s].
        mass_scale, friction_scale, restitution_scale: Per object name, the factor applied [-].
    """

    index: int
    release_offsets_s: tuple[float, ...]
    mass_scale: dict[str, float]
    friction_scale: dict[str, float]
    restitution_scale: dict[str, float]


def _scale(rng: np.random.Generator, sigma: float) -> float:
    return max(MIN_SCALE, 1.0 + sigma * float(rng.standard_normal())) if sigma > 0 else 1.0


def draw_sample(index: int, rng: np.random.Generator, spec: Perturbation, task: TaskFile,
                plan: SequencePlan) -> SampleDraw:
    """Draw one sample's deviations. The order of draws is fixed (releases, then objects by name), so a
    sample depends only on its own generator."""
    releases = [e for e in plan.events if e.kind == "release"]
    offsets = tuple(spec.release_jitter_s * float(rng.standard_normal()) if spec.release_jitter_s > 0 else 0.0
                    for _ in releases)
    mass, friction, restitution = {}, {}, {}
    for name in sorted(task.objects):
        mass[name] = _scale(rng, spec.mass_rel)
        friction[name] = _scale(rng, spec.friction_rel)
        restitution[name] = _scale(rng, spec.restitution_rel)
    return SampleDraw(index, offsets, mass, friction, restitution)


def perturbed_task(task: TaskFile, draw: SampleDraw) -> TaskFile:
    """The task as the simulated world sees it in this sample (objects changed, everything else nominal)."""
    objects = {}
    for name, spec in task.objects.items():
        k_m = draw.mass_scale.get(name, 1.0)
        update: dict[str, object] = {
            "mass": spec.mass * k_m,
            "friction": spec.friction * draw.friction_scale.get(name, 1.0),
            "restitution": min(1.0, spec.restitution * draw.restitution_scale.get(name, 1.0)),
        }
        if spec.inertia is not None:
            update["inertia"] = tuple(k_m * v for v in spec.inertia)
        objects[name] = spec.model_copy(update=update)
    changed = task.model_copy(update={"objects": objects})
    return changed.with_source(task.source, task.base_dir)


def perturbed_plan(plan: SequencePlan, draw: SampleDraw) -> SequencePlan:
    """The plan with each release happening ``release_offsets_s`` later (earlier when negative).

    The references are unchanged (the arm moves as planned); only the instant the tool lets go moves. A
    release cannot happen before its command time minus the command's own lead, so the command time moves
    earlier when the offset is more negative than the planned delay.
    """
    if not any(draw.release_offsets_s):
        return plan
    offsets = iter(draw.release_offsets_s)
    events = []
    for event in plan.events:
        if event.kind != "release":
            events.append(event)
            continue
        release_at = event.time_s + release_delay_s(event.data) + next(offsets)
        command_at = min(event.time_s, release_at)
        events.append(dataclasses.replace(event, time_s=command_at, data=ReleaseData(release_at - command_at)))
    events.sort(key=lambda e: e.time_s)
    return dataclasses.replace(plan, events=events)
