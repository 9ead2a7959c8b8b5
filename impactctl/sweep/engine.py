"""A Monte Carlo sweep of a task: plan once, execute N perturbed samples, summarise per step.

``run_sweep(path, samples=N, seed=S, ...)`` plans the task file once (seed ``S``, default the file's
``planner.seed``), then simulates sample ``i`` with the draws of ``SeedSequence(S, spawn_key=(i,))``
(:mod:`impactctl.sweep.perturbation`) and summarises every step:

* ``success_probability`` and its Wilson 95 % interval ``success_ci95``;
* for steps that measure a landing (``landing_position`` and a predicted ``target_position``): the mean
  landing offset from the target, the per-axis standard deviation, the 95th-percentile horizontal radius
  and the horizontal 95 % ellipse (:mod:`impactctl.sweep.statistics`);
* for tosses whose plan records the landing along the planned motion around the release (one-arm tosses):
  ``predicted_landing_std_m``, the landing std it predicts under the sweep's ``--release-jitter-s``, and
  ``landing_std_check``, the measured horizontal std against it (passes within ±30 %,
  :func:`impactctl.sweep.statistics.dispersion_check`);
* for every boolean measured outcome field (``tilted`` of a box, ``held`` of a grab, ...): its rate,
  as ``<field>_rate``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from impactctl.errors import ImpactError, PlanningError
from impactctl.pipeline import PlannedTask, plan_file
from impactctl.plan_types import SequencePlan
from impactctl.skills.release_motion import predicted_std_m
from impactctl.sweep.executors import Executor, run_samples
from impactctl.sweep.perturbation import Perturbation
from impactctl.sweep.sample import SampleResult, SweepJob
from impactctl.sweep.statistics import DispersionCheck, LandingStats, dispersion_check, landing_stats, wilson_interval

__all__ = ["StepSummary", "SweepResult", "nominal_plan", "run_sweep", "summarise"]


class SweepInputError(ImpactError):
    """A sweep argument is out of range."""

    exit_code = 2


@dataclass(frozen=True)
class StepSummary:
    """One step over all samples (see the module docstring for the fields)."""

    index: int
    skill: str
    success_probability: float
    success_ci95: tuple[float, float]
    target_position: tuple[float, float, float] | None = None
    landing: LandingStats | None = None
    rates: dict[str, float] = field(default_factory=dict)
    predicted_std_m: tuple[float, float, float] | None = None
    std_check: DispersionCheck | None = None

    def to_dict(self) -> dict[str, Any]:
        """The step's JSON object (``landing_*`` fields only for steps that measure a landing)."""
        out: dict[str, Any] = {"index": self.index, "skill": self.skill,
                               "success_probability": self.success_probability,
                               "success_ci95": list(self.success_ci95)}
        if self.landing is not None:
            out.update(target_position=None if self.target_position is None else list(self.target_position),
                       landed=self.landing.count,
                       landing_offset_mean_m=_list(self.landing.offset_mean_m),
                       landing_std_m=_list(self.landing.std_m),
                       landing_p95_radius_m=self.landing.p95_radius_m,
                       landing_ellipse95_axes_m=_list(self.landing.ellipse_axes_m),
                       landing_ellipse95_angle_rad=self.landing.ellipse_angle_rad)
        if self.predicted_std_m is not None:
            out["predicted_landing_std_m"] = list(self.predicted_std_m)
            out["landing_std_check"] = None if self.std_check is None else self.std_check.to_dict()
        out.update({f"{name}_rate": rate for name, rate in sorted(self.rates.items())})
        return out


def _list(value: tuple[float, ...] | None) -> list[float] | None:
    return None if value is None else list(value)


@dataclass(frozen=True)
class SweepResult:
    """A finished sweep: its inputs, per-step summaries, the raw samples and how long it took."""

    task_file: str
    samples: int
    seed: int
    perturbation: Perturbation
    executor: str
    workers: int
    steps: tuple[StepSummary, ...]
    sample_results: tuple[SampleResult, ...]
    planning_time_s: float
    wall_time_s: float

    @property
    def failed_samples(self) -> int:
        """Samples whose simulation stopped with an error."""
        return sum(1 for s in self.sample_results if s.error is not None)

    def to_dict(self) -> dict[str, Any]:
        """The ``sweep --json`` / ``--out`` object (wall-clock fields last)."""
        errors = [{"sample": s.index, "error": s.error} for s in self.sample_results if s.error is not None]
        return {"task_file": self.task_file, "samples": self.samples, "seed": self.seed,
                "perturbation": {"release_jitter_s": self.perturbation.release_jitter_s,
                                 "mass_rel": self.perturbation.mass_rel,
                                 "friction_rel": self.perturbation.friction_rel,
                                 "restitution_rel": self.perturbation.restitution_rel},
                "executor": self.executor, "workers": self.workers,
                "steps": [s.to_dict() for s in self.steps], "sample_errors": errors,
                "planning_time_s": self.planning_time_s, "wall_time_s": self.wall_time_s,
                "samples_per_s": self.samples / self.wall_time_s if self.wall_time_s > 0 else None}


def summarise(plan: SequencePlan, results: list[SampleResult],
              release_jitter_s: float = 0.0) -> tuple[StepSummary, ...]:
    """Per-step summaries of the sample results (``release_jitter_s``: the sweep's σ_t [s], for the
    predicted landing std)."""
    n = len(results)
    summaries = []
    for record in plan.steps:
        rows = [next(s for s in r.steps if s.index == record.index) for r in results]
        successes = sum(1 for s in rows if s.ok)
        target = record.prediction.get("target_position")
        measures_landing = "predicted_landing_position" in record.prediction
        landing = None
        target_position = None
        if target is not None and measures_landing:
            target_position = tuple(float(v) for v in target)
            landing = landing_stats([s.landing_position for s in rows if s.landing_position is not None],
                                    target_position)
        names = sorted({k for s in rows for k in s.flags})
        rates = {k: sum(1 for s in rows if s.flags.get(k)) / n for k in names} if n else {}
        predicted, check = _predicted_std(record.data, landing, release_jitter_s)
        summaries.append(StepSummary(record.index, record.skill, successes / n if n else 0.0,
                                     wilson_interval(successes, n), target_position, landing, rates,  # type: ignore[arg-type]
                                     predicted, check))
    return tuple(summaries)


def _predicted_std(data: dict[str, Any], landing: LandingStats | None, release_jitter_s: float
                   ) -> tuple[tuple[float, float, float] | None, DispersionCheck | None]:
    """The plan's landing std under the sweep's release jitter (its landing curve along the planned motion,
    :func:`impactctl.skills.toss_robust.predicted_std_m`) and its check against the measured one."""
    if landing is None or release_jitter_s <= 0:
        return None, None
    std = predicted_std_m(data, release_jitter_s)
    if std is None:
        return None, None
    predicted = (float(std[0]), float(std[1]), float(std[2]))
    check = None if landing.std_m is None or landing.count < 2 else dispersion_check(predicted, landing.std_m)
    return predicted, check


def run_sweep(path: str | Path, *, samples: int, seed: int | None = None, perturbation: Perturbation,
              executor: Executor = "local", workers: int = 1, address: str | None = None,
              planned: PlannedTask | None = None,
              progress: Callable[[int, int], None] | None = None) -> SweepResult:
    """Plan ``path`` once and simulate ``samples`` perturbed executions of it.

    Args:
        path: Task file.
        samples: Number of samples N (≥ 1).
        seed: Planning seed and sweep seed (default: the file's ``planner.seed``).
        perturbation: What each sample perturbs and by how much.
        executor: ``local`` (process pool) or ``ray``.
        workers: Worker processes / Ray actors (≥ 1).
        address: An existing Ray cluster's address (``ray`` only).
        planned: The :func:`impactctl.pipeline.plan_file` result when the caller already planned (skips
            planning).
        progress: Called with (done, total) after each sample.

    Raises:
        TaskFileError: The task file is invalid (exit 2). PlanningError: no plan (exit 1).
        ExecutorError: The executor cannot run (exit 2).
    """
    if samples < 1:
        raise SweepInputError(f"--samples must be >= 1, got {samples}", hint="e.g. --samples 100")
    if workers < 1:
        raise SweepInputError(f"--workers must be >= 1, got {workers}", hint="e.g. --workers 2")
    if planned is None:
        planned = plan_file(path, seed)
    plan = nominal_plan(planned)
    job = SweepJob(planned.task, plan, perturbation, planned.seed)
    wall0 = time.perf_counter()
    results = run_samples(job, range(samples), executor=executor, workers=workers, address=address,
                          progress=progress)
    wall = time.perf_counter() - wall0
    summaries = summarise(plan, results, perturbation.release_jitter_s)
    return SweepResult(str(path), samples, planned.seed, perturbation, executor, workers, summaries, tuple(results),
                       planned.planning_time_s, wall)


def nominal_plan(planned: PlannedTask) -> SequencePlan:
    """The plan every sample executes; a task that did not plan cannot be swept (exit 1, the failed step)."""
    if planned.plan is not None:
        return planned.plan
    failure = planned.failure
    message = ("planning failed" if failure is None
               else f"steps[{failure.step_index}] ({failure.skill}): {failure.message}")
    raise PlanningError(f"{message}; nothing to sweep", hint=None if failure is None else failure.hint,
                        status=None if failure is None else failure.status)
