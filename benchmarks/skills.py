"""Skill benchmarks: toss release-state solve time (cold/warm) and tossing-workspace time per layer.

Run: .venv/bin/python benchmarks/skills.py [--targets 20]
Other skills may add their own sections (functions ``bench_<skill>``) below.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np


def bench_toss(n_targets: int = 20) -> dict:
    """Median/max wall time of a full multi-start release solve: cold (fresh solver) and warm (reused).

    The CPU time of this process (``*_cpu_*``) is reported too: on a shared machine the wall time grows
    with the load, the CPU time much less. Runs against older code too (``PYTHONPATH=/tmp/old``)."""
    from impactctl.robot import load_robot
    from impactctl.skills import toss_nlp
    from impactctl.skills.ballistics import landing, landing_time
    from impactctl.skills.toss_release import ReleaseSolver, object_release_state

    arm = load_robot("panda").arms["panda"]
    grasp = np.eye(4)
    grasp[2, 3] = 0.05
    inertia = np.array([5e-4, 8e-4, 1.1e-3])
    t0 = time.perf_counter()
    toss_nlp.cached_nlp(toss_nlp.register_arms([arm]), False)
    if hasattr(toss_nlp, "QUICK_MAX_ITER"):  # (absent in older code: runs against it for a "before")
        toss_nlp.cached_nlp(toss_nlp.register_arms([arm]), False, toss_nlp.QUICK_MAX_ITER)
    build = time.perf_counter() - t0
    rng = np.random.default_rng(0)
    targets = []
    lim = arm.limits
    while len(targets) < n_targets:  # reachable targets: landings of random feasible releases
        q = rng.uniform(lim.q_min + 0.07, lim.q_max - 0.07)
        qd = rng.uniform(-0.8 * lim.v_max, 0.8 * lim.v_max)
        tw = arm.twist(q, qd)
        qd = qd / max(1.0, np.linalg.norm(tw[:3]) / 1.6, np.linalg.norm(tw[3:]) / 2.4)
        T, twist, _, _ = object_release_state([arm], [q], [qd], grasp)
        z = rng.uniform(-0.3, 0.3)
        if (landing_time(T[:3, 3], twist[:3], z) or 0) > 0.15:
            targets.append(landing(T[:3, 3], twist[:3], z))
    cold, warm, cold_cpu, warm_cpu, found, n_cands, n_iter = [], [], [], [], 0, [], []
    warm_solver = ReleaseSolver([arm])
    for L in targets:
        args = (grasp, L.position, L.velocity, (1000.0, 0.0, 1.0), inertia, None)
        t0, c0 = time.perf_counter(), time.process_time()
        sol = ReleaseSolver([arm]).solve([arm.home.copy()], np.random.default_rng(1), *args)
        cold.append(time.perf_counter() - t0)
        cold_cpu.append(time.process_time() - c0)
        found += bool(sol.candidates)
        n_cands.append(len(sol.candidates))
        n_iter.append(getattr(sol, "iterations", np.nan))
        warm_solver.solve([arm.home.copy()], np.random.default_rng(1), *args)  # seeds `previous`
        t0, c0 = time.perf_counter(), time.process_time()
        warm_solver.solve([arm.home.copy()], np.random.default_rng(1), *args)
        warm.append(time.perf_counter() - t0)
        warm_cpu.append(time.process_time() - c0)
    nlp = toss_nlp.cached_nlp(toss_nlp.register_arms([arm]), False)
    x = np.concatenate(warm_solver.previous[-1:])[0] if warm_solver.previous else None
    single = []
    if x is not None:
        L = targets[-1]
        p = toss_nlp.pack_parameters(L.position, L.velocity, (1000, 0, 1), grasp, inertia, np.eye(3))
        for _ in range(20):
            t0 = time.perf_counter()
            toss_nlp.solve(nlp, x, p, exact_position=True)
            single.append(time.perf_counter() - t0)
    return {"nlp_build_s": build, "targets": n_targets, "found": found,
            "candidates_median": float(np.median(n_cands)),
            "cold_ipopt_iterations_median": float(np.median(n_iter)),
            "cold_median_s": float(np.median(cold)), "cold_max_s": float(np.max(cold)),
            "cold_cpu_median_s": float(np.median(cold_cpu)),
            "warm_median_s": float(np.median(warm)), "warm_max_s": float(np.max(warm)),
            "warm_cpu_median_s": float(np.median(warm_cpu)),
            "single_warm_ipopt_solve_median_s": float(np.median(single)) if single else None}


def bench_workspace(samples: int = 2000, velocities: int = 16) -> dict:
    """Algorithm 3 on the single Panda: reachable sampling time and time per height layer."""
    from impactctl.robot import load_robot
    from impactctl.skills import workspace

    arm = load_robot("panda").arms["panda"]
    t0 = time.perf_counter()
    workspace.reachable_workspace([arm], np.random.default_rng(0), samples, velocities)
    reach = time.perf_counter() - t0
    t0 = time.perf_counter()
    ws = workspace.tossing_workspace([arm], np.random.default_rng(0), -0.7, 0.5, 0.1, samples, velocities)
    total = time.perf_counter() - t0
    n = ws.z_layers.size
    return {"samples": samples, "velocities": velocities, "launches": ws.n_launches, "layers": n,
            "reachable_s": reach, "total_s": total, "per_layer_s": (total - reach) / n}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--targets", type=int, default=20)
    args = ap.parse_args()
    print(f"load average (1, 5, 15 min): {', '.join(f'{x:.2f}' for x in os.getloadavg())} on {os.cpu_count()} cores")
    for name, res in (("toss", bench_toss(args.targets)), ("workspace", bench_workspace())):
        print(f"[{name}]")
        for k, v in res.items():
            print(f"  {k}: {v:.4g}" if isinstance(v, float) else f"  {k}: {v}")


if __name__ == "__main__":
    main()
