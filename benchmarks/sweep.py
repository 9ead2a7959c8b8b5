"""Sweep benchmark: samples per second with 1 and 2 workers, and the success probability of the tosses of
a task under release-time jitter.

Usage: .venv/bin/python benchmarks/sweep.py [--task tasks/toss.yaml] [--samples 8] [--jitter-samples 100]
                                            [--jitter-s 0.01] [--seed 0]

1. Throughput: the same ``--samples`` samples (mass 5 %, friction 10 %, release jitter 5 ms) with the local
   executor at 1 and 2 workers; prints samples/s and the speed-up (and checks that both gave the same result).
2. Jitter: ``--jitter-samples`` samples with ``--jitter-s`` release-time error only; per toss step the success
   probability, its Wilson 95 % interval and the landing dispersion (tasks/toss.yaml: 0.3 m containers).
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

from impactctl.pipeline import plan_file
from impactctl.sweep import Perturbation, run_sweep


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="tasks/toss.yaml")
    parser.add_argument("--samples", type=int, default=8)
    parser.add_argument("--jitter-samples", type=int, default=100)
    parser.add_argument("--jitter-s", type=float, default=0.01)
    parser.add_argument("--seed", type=int, default=None)
    args = parser.parse_args()
    path = Path(args.task)
    planned = plan_file(path, args.seed)
    print(f"{path}: planned in {planned.planning_time_s:.2f} s, {planned.plan.duration_s:.2f} s of motion, "
          f"{os.cpu_count()} cores")

    mixed = Perturbation(release_jitter_s=0.005, mass_rel=0.05, friction_rel=0.1)
    rates, results = {}, {}
    for workers in (1, 2):
        t0 = time.perf_counter()
        result = run_sweep(path, samples=args.samples, perturbation=mixed, workers=workers, planned=planned)
        wall = time.perf_counter() - t0
        rates[workers] = args.samples / wall
        results[workers] = result.to_dict()["steps"]
        print(f"workers {workers}: {args.samples} samples in {wall:.1f} s = {rates[workers]:.2f} samples/s")
    print(f"speed-up 2 vs 1 workers: {rates[2] / rates[1]:.2f}x; identical results: {results[1] == results[2]}")

    jitter = Perturbation(release_jitter_s=args.jitter_s)
    result = run_sweep(path, samples=args.jitter_samples, perturbation=jitter, workers=2, planned=planned)
    print(f"\nrelease jitter {1e3 * args.jitter_s:.0f} ms, {args.jitter_samples} samples "
          f"({result.wall_time_s:.0f} s):")
    for step in result.to_dict()["steps"]:
        if "landing_std_m" not in step:
            continue
        lo, hi = step["success_ci95"]
        std = step["landing_std_m"]
        print(f"  step {step['index']} {step['skill']}: success {100 * step['success_probability']:.1f} % "
              f"[{100 * lo:.1f}, {100 * hi:.1f}], landing std ({std[0]:.4f}, {std[1]:.4f}) m, "
              f"p95 radius {step['landing_p95_radius_m']:.4f} m")


if __name__ == "__main__":
    main()
