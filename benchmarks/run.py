"""End-to-end benchmark: plan and simulate every example task file, print the measured outcomes.

Usage: .venv/bin/python benchmarks/run.py [tasks/*.yaml ...] [--seed N]

Per task file: planning time, simulated time, wall time of the simulation and its real-time factor,
tracking errors (max over steps; free-motion steps and contact steps separately), and the skills'
outcomes (toss landing error and speed error, box tilt, grab arrival time difference and hold).
"""

from __future__ import annotations

import argparse
import glob
import statistics
import time
from pathlib import Path

import numpy as np

from impactctl.judge import measurements
from impactctl.robot import load_robot
from impactctl.sequencer import plan_task
from impactctl.sim.runner import run_sequence
from impactctl.taskfile import load_taskfile

CONTACT_SKILLS = {"box", "grab", "pick"}  # steps whose tracking includes an impact or a pressing contact


def in_contact(step) -> bool:
    """Steps whose tracking includes an impact or pads pressing a parcel (a two-arm toss carries it)."""
    return step.skill in CONTACT_SKILLS or (step.skill == "toss" and len(step.robots_used()) > 1)


def run_one(path: str, seed: int | None) -> dict:
    task = load_taskfile(path)
    cell = load_robot(task.cell_path_or_name(), base_dir=task.base_dir)
    t0 = time.perf_counter()
    plan = plan_task(task, cell, seed=seed)
    t_plan = time.perf_counter() - t0
    t0 = time.perf_counter()
    res = run_sequence(task, cell, plan)
    t_sim = time.perf_counter() - t0
    meas = measurements(task, plan, res)
    free = [m.tracking for m in meas if not in_contact(task.steps[m.index])]
    contact = [m.tracking for m in meas if in_contact(task.steps[m.index])]
    toss = [(m, task.steps[m.index], plan.steps[m.index].prediction) for m in meas
            if task.steps[m.index].skill == "toss"]
    landing = [m.outcome.get("landing_error_m") for m, _, _ in toss]
    speed_err = []
    for m, _, pred in toss:
        v, want = m.outcome.get("landing_velocity"), pred.get("desired_landing_velocity")
        if v is not None and want is not None:
            speed_err.append(abs(np.linalg.norm(v) - np.linalg.norm(want)) / np.linalg.norm(want))
    return {
        "task": path, "ok": sum(m.status == "ok" for m in meas), "steps": len(meas),
        "plan_s": t_plan, "sim_s": res.simulated_time_s, "wall_s": t_sim, "rtf": res.simulated_time_s / t_sim,
        "eq_free": max((t["max_position_error_rad"] for t in free), default=None),
        "eqd_free": max((t["max_velocity_error_rad_s"] for t in free), default=None),
        "eq_contact": max((t["max_position_error_rad"] for t in contact), default=None),
        "landing": landing, "speed_err": speed_err,
        "tilt": [m.outcome.get("final_tilt_rad") for m in meas if task.steps[m.index].skill == "box"],
        "grab": [(m.outcome.get("arrival_time_difference_s"), m.outcome.get("held")) for m in meas
                 if task.steps[m.index].skill == "grab"],
        "failed": [f"step {m.index}: {m.message}" for m in meas if m.status != "ok"],
    }


def fmt(x, spec=".2e"):
    return "—" if x is None else format(x, spec)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="*", default=sorted(glob.glob(str(Path(__file__).parents[1] / "tasks" / "*.yaml"))))
    ap.add_argument("--seed", type=int, default=None)
    args = ap.parse_args()
    rows = [run_one(f, args.seed) for f in args.files]
    print(f"{'task':28s} {'ok':>5s} {'plan[s]':>8s} {'sim[s]':>7s} {'wall[s]':>8s} {'x RT':>5s} "
          f"{'|e_q| free':>10s} {'|e_qd| free':>11s} {'|e_q| contact':>13s}")
    for r in rows:
        print(f"{Path(r['task']).name:28s} {r['ok']:>2d}/{r['steps']:<2d} {r['plan_s']:8.2f} {r['sim_s']:7.2f} "
              f"{r['wall_s']:8.2f} {r['rtf']:5.2f} {fmt(r['eq_free']):>10s} {fmt(r['eqd_free']):>11s} "
              f"{fmt(r['eq_contact']):>13s}")
    landing = [x for r in rows for x in r["landing"] if x is not None]
    speed = [x for r in rows for x in r["speed_err"]]
    print()
    if landing:
        print(f"toss landing error: median {1e3 * statistics.median(landing):.2f} mm, max {1e3 * max(landing):.2f} mm "
              f"over {len(landing)} tosses; landing speed error max {100 * max(speed, default=0):.1f} %")
    for r in rows:
        for tilt in r["tilt"]:
            print(f"{Path(r['task']).name}: box final tilt {fmt(tilt, '.4f')} rad")
        for dt, held in r["grab"]:
            print(f"{Path(r['task']).name}: grab arrival difference {fmt(None if dt is None else 1e3 * dt, '.1f')} ms, "
                  f"held {held}")
        for f in r["failed"]:
            print(f"{Path(r['task']).name}: FAILED {f}")


if __name__ == "__main__":
    main()
