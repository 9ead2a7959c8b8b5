"""Skill benchmarks: toss release-state solve time (cold/warm; two arms in mirror mode: the mirrored NLP against
the 28-variable one) and tossing-workspace time per layer.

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
    from impactctl.skills import toss_nlp, toss_release
    from impactctl.skills.ballistics import landing, landing_time
    from impactctl.skills.toss_release import ReleaseSolver, object_release_state

    forget_solves = getattr(toss_release, "forget_solves", lambda: None)  # (older code keeps no solves)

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
        forget_solves()  # IPOPT's own solves are timed, not the results kept from the solves before
        t0, c0 = time.perf_counter(), time.process_time()
        sol = ReleaseSolver([arm]).solve([arm.home.copy()], np.random.default_rng(1), *args)
        cold.append(time.perf_counter() - t0)
        cold_cpu.append(time.process_time() - c0)
        found += bool(sol.candidates)
        n_cands.append(len(sol.candidates))
        n_iter.append(getattr(sol, "iterations", np.nan))
        warm_solver.solve([arm.home.copy()], np.random.default_rng(1), *args)  # seeds `previous`
        forget_solves()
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


TWO_ARM_TASK = """
cell: dual_panda
objects:
  parcel: {size: [0.16, 0.2, 0.10], mass: 0.5, pose: {position: [0.58, 0.0, 0.05]}}
steps:
  - {skill: grab, robots: [left, right], object: parcel}
"""


def bench_two_arm_toss(n_targets: int = 10) -> dict:
    """CPU time of the two-arm release solve in mirror mode (dual_panda's mirror-image arms holding a parcel on
    their symmetry plane after a grab, targets on the plane with a desired landing velocity; every good
    candidate accepted): the mirrored NLP (``mirror=True``) and the 28-variable one (``mirror=False``)
    alternating per target, in one process."""
    from impactctl.robot import load_robot
    from impactctl.sequencer import initial_world
    from impactctl.skills import toss_release
    from impactctl.skills.base import SkillContext
    from impactctl.skills.grab import GrabSkill
    from impactctl.skills.toss_release import ReleaseSolver
    from impactctl.spatial import se3_to_matrix
    from impactctl.taskfile import parse_taskfile

    cell = load_robot("dual_panda")
    task = parse_taskfile(TWO_ARM_TASK)
    grab = GrabSkill().plan(task.steps[0], SkillContext(cell, task, initial_world(task, cell), 0,
                                                        np.random.default_rng(0)))
    q_l, q_r = grab.via_points[1].candidates[0].split([7, 7])
    T_obj = se3_to_matrix(cell.arms["left"].fk(q_l.q)) @ grab.objects_after["parcel"].tool_T_object["left"]
    grasps = [np.linalg.inv(se3_to_matrix(cell.arms[a].fk(s.q))) @ T_obj for a, s in (("left", q_l), ("right", q_r))]
    arms = [cell.arms["left"], cell.arms["right"]]
    rng = np.random.default_rng(0)
    targets = [(np.array([rng.uniform(0.70, 0.90), 0.0, rng.uniform(0.0, 0.2)]),
                np.array([rng.uniform(0.1, 0.4), 0.0, rng.uniform(-2.5, -1.5)])) for _ in range(n_targets)]
    inertia = np.array([0.002, 0.0015, 0.0025])
    out: dict[str, list[float]] = {f"{k}_{m}": [] for k in ("cpu", "solves", "found") for m in ("mirrored", "full")}
    for mirror in (True, False):  # build both NLPs before timing
        ReleaseSolver(arms).solve([q_l.q, q_r.q], np.random.default_rng(1), grasps[0], *targets[0], (1000.0, 0.0, 1.0),
                                  inertia, None, np.linalg.inv(grasps[1]), accept=lambda c: None, mirror=mirror)
    forget_solves = getattr(toss_release, "forget_solves", lambda: None)  # (older code keeps no solves)
    for target, v_land in targets:
        for mirror, label in ((True, "mirrored"), (False, "full")):
            forget_solves()  # (the warm-up solved targets[0] already: its kept results would be timed)
            c0 = time.process_time()
            sol = ReleaseSolver(arms).solve([q_l.q, q_r.q], np.random.default_rng(1), grasps[0], target, v_land,
                                            (1000.0, 0.0, 1.0), inertia, None, np.linalg.inv(grasps[1]),
                                            accept=lambda c: None, mirror=mirror)
            out[f"cpu_{label}"].append(time.process_time() - c0)
            out[f"solves_{label}"].append(sol.solves)
            out[f"found_{label}"].append(float(bool(sol.candidates)))
    res: dict = {"targets": n_targets}
    both = [k for k in range(n_targets) if out["found_mirrored"][k] and out["found_full"][k]]
    for label in ("mirrored", "full"):  # where both find a release (the others: the mirrored falls back to full)
        res[f"{label}_cpu_median_found_s"] = float(np.median([out[f"cpu_{label}"][k] for k in both])) if both else None
        res[f"{label}_solves_median_found"] = float(np.median([out[f"solves_{label}"][k] for k in both])) if both \
            else None
    for label in ("mirrored", "full"):
        res[f"{label}_found"] = int(sum(out[f"found_{label}"]))
        res[f"{label}_solves_median"] = float(np.median(out[f"solves_{label}"]))
        res[f"{label}_cpu_median_s"] = float(np.median(out[f"cpu_{label}"]))
        res[f"{label}_cpu_max_s"] = float(np.max(out[f"cpu_{label}"]))
    return res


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
    for name, res in (("toss", bench_toss(args.targets)), ("two-arm toss (mirror mode)", bench_two_arm_toss()),
                      ("workspace", bench_workspace())):
        print(f"[{name}]")
        for k, v in res.items():
            print(f"  {k}: {v:.4g}" if isinstance(v, float) else f"  {k}: {v}")


if __name__ == "__main__":
    main()
