"""Sweep benchmark: samples per second with 1 and 2 workers, and, under release-time jitter, the success
probability of every toss with the nominal release next to the robust one (``robustness``).

Usage: .venv/bin/python benchmarks/sweep.py [--task tasks/toss.yaml] [--samples 8] [--jitter-samples 40]
                                            [--jitter-s 0.01] [--seed S] [--skip-throughput]

1. Throughput: the same ``--samples`` samples (mass 5 %, friction 10 %, release jitter 5 ms) with the local
   executor at 1 and 2 workers; prints samples/s and the speed-up (and checks that both gave the same result).
2. Nominal vs robust: ``--jitter-samples`` samples with ``--jitter-s`` release-time error only, for the task
   as written and for the task with ``robustness: {release_jitter_s: --jitter-s}`` on every one-arm toss
   (both planned with the same seed). Per toss step: the judged success probability (landing within
   ``tolerance_m``, landing speed within ``speed_tolerance`` of the prediction) with its Wilson 95 % interval,
   the rate of landings inside the container's opening (tasks/toss.yaml: 0.3 m containers, 0.28 m inside),
   the measured horizontal landing std next to the predicted one and the sweep's ±30 % check.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from impactctl.pipeline import plan_file
from impactctl.spatial import rpy_to_matrix
from impactctl.sweep import Perturbation, SweepResult, run_sweep
from impactctl.taskfile import TaskFile


def throughput(path: Path, samples: int, seed: int | None) -> None:
    """Samples/s at 1 and 2 workers of one mixed perturbation."""
    planned = plan_file(path, seed)
    assert planned.plan is not None
    print(f"{path}: planned in {planned.planning_time_s:.2f} s, {planned.plan.duration_s:.2f} s of motion, "
          f"{os.cpu_count()} cores")
    mixed = Perturbation(release_jitter_s=0.005, mass_rel=0.05, friction_rel=0.1)
    rates, results = {}, {}
    for workers in (1, 2):
        t0 = time.perf_counter()
        result = run_sweep(path, samples=samples, perturbation=mixed, workers=workers, planned=planned)
        wall = time.perf_counter() - t0
        rates[workers] = samples / wall
        results[workers] = result.to_dict()["steps"]
        print(f"workers {workers}: {samples} samples in {wall:.1f} s = {rates[workers]:.2f} samples/s")
    print(f"speed-up 2 vs 1 workers: {rates[2] / rates[1]:.2f}x; identical results: {results[1] == results[2]}")


def robust_variant(path: Path, sigma: float, directory: Path) -> Path:
    """The task file with ``robustness: {release_jitter_s: sigma}`` on every one-arm toss step."""
    document = yaml.safe_load(path.read_text(encoding="utf-8"))
    for step in document["steps"]:
        if step.get("skill") == "toss" and "robot" in step:
            step["robustness"] = {"release_jitter_s": sigma}
    out = directory / f"{path.stem}_robust.yaml"
    out.write_text(yaml.safe_dump(document, sort_keys=False), encoding="utf-8")
    return out


def container_of(task: TaskFile, target: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(centre, rotation, inner half-extent x, y) of the container whose footprint holds ``target``."""
    for fixture in task.fixtures.values():
        if fixture.kind != "container":
            continue
        centre = np.asarray(fixture.pose.position, dtype=float)
        R = rpy_to_matrix(fixture.pose.rpy) if fixture.pose.rpy is not None else np.eye(3)
        inner = 0.5 * np.asarray(fixture.size[:2], dtype=float) - float(fixture.wall or 0.0)
        local = (R.T @ (target - centre))[:2]
        if np.all(np.abs(local) <= inner):
            return centre, R, inner
    return None


def in_container_rate(result: SweepResult, task: TaskFile, index: int, target: np.ndarray) -> float | None:
    """Fraction of the samples whose landing (the CoM crossing the rim plane) is inside the opening."""
    box = container_of(task, target)
    if box is None:
        return None
    centre, R, inner = box
    hits = 0
    for sample in result.sample_results:
        step = next(s for s in sample.steps if s.index == index)
        if step.landing_position is not None:
            local = (R.T @ (np.asarray(step.landing_position) - centre))[:2]
            hits += int(np.all(np.abs(local) <= inner))
    return hits / len(result.sample_results)


def jitter_rows(path: Path, samples: int, sigma: float, seed: int | None) -> dict[int, dict[str, Any]]:
    planned = plan_file(path, seed)
    result = run_sweep(path, samples=samples, perturbation=Perturbation(release_jitter_s=sigma), workers=2,
                       planned=planned)
    rows = {}
    for step in result.to_dict()["steps"]:
        if "landing_std_m" not in step:
            continue
        rate = in_container_rate(result, planned.task, step["index"], np.asarray(step["target_position"]))
        rows[step["index"]] = {**step, "in_container": rate, "planning_time_s": planned.planning_time_s}
    print(f"  {path.name}: planned in {planned.planning_time_s:.1f} s, {samples} samples in "
          f"{result.wall_time_s:.0f} s")
    return rows


def nominal_vs_robust(path: Path, samples: int, sigma: float, seed: int | None) -> None:
    """The nominal and the robust release of every toss of ``path`` under ``sigma`` [s] of release jitter."""
    print(f"\nrelease jitter {1e3 * sigma:.0f} ms, {samples} samples per variant:")
    with tempfile.TemporaryDirectory() as tmp:
        variants = {"nominal": path, "robust": robust_variant(path, sigma, Path(tmp))}
        rows = {name: jitter_rows(p, samples, sigma, seed) for name, p in variants.items()}
    print("| step | release | success [Wilson 95 %] | in container | measured std [m] | predicted std [m] | check |")
    print("|---|---|---|---|---|---|---|")
    for index in sorted(rows["nominal"]):
        for name in variants:
            step = rows[name].get(index)
            if step is None:
                continue
            lo, hi = step["success_ci95"]
            check = step.get("landing_std_check") or {}
            inside = step["in_container"]
            print(f"| {index} | {name} | {100 * step['success_probability']:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}] "
                  f"| {'—' if inside is None else f'{100 * inside:.1f} %'} "
                  f"| {check.get('measured_horizontal_std_m', float('nan')):.4f} "
                  f"| {check.get('predicted_horizontal_std_m', float('nan')):.4f} "
                  f"| {check.get('ratio', float('nan')):.2f}x {'pass' if check.get('pass') else 'FAIL'} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--task", default="tasks/toss.yaml")
    parser.add_argument("--samples", type=int, default=8)
    parser.add_argument("--jitter-samples", type=int, default=40)
    parser.add_argument("--jitter-s", type=float, default=0.01)
    parser.add_argument("--seed", type=int, default=None)
    parser.add_argument("--skip-throughput", action="store_true", help="only the nominal vs robust comparison")
    args = parser.parse_args()
    path = Path(args.task)
    if not args.skip_throughput:
        throughput(path, args.samples, args.seed)
    nominal_vs_robust(path, args.jitter_samples, args.jitter_s, args.seed)


if __name__ == "__main__":
    main()
