"""End-to-end benchmark: plan and simulate every example task file, print the measured outcomes.

Usage: .venv/bin/python benchmarks/run.py [tasks/*.yaml ...] [--seed N] [--plan-only] [--repeat K]

Per task file: planning time (CPU time, ``time.process_time``, the median of ``--repeat`` plans after one warm-up
plan; wall time beside it), the motion's duration and the ratio planning CPU time / motion (issue #14: <= 1/25 for
tasks/box_grab_toss.yaml), simulated time, wall time of the simulation and its real-time factor, tracking errors
(max over steps; free-motion steps and contact steps separately), and the skills' outcomes (toss landing error and
speed error, box tilt, grab arrival time difference and hold). ``--compiled-nlp``: the release NLPs' functions as
compiled C (the same IPOPT iterates, see :mod:`impactctl.planning.nlp_library`). ``--plan-only`` skips the
simulation (the planning columns only). ``--parts`` (with ``--plan-only``) adds where each task's planning CPU time
goes: the inclusive CPU time and calls per plan of the parts in ``PARTS`` (nested calls of a part count once; parts
overlap, e.g. the release checks inside the toss skill; the 1 ms leg checks are those of every leg the sequencer
accepts and of every carry, skills' included). The machine's load average is printed first: CPU times of
a shared machine are still inflated by the load. Beside the median, ``--plan-only`` prints the least CPU time of
the ``--repeat`` plans and its ratio: the plans are the same computation (the same seed), so their spread is the
host's — on a virtual machine the same fixed work took 1.0-1.4x its least CPU time within seconds (docs/benchmarks.md,
session 10) — and the least is the one least disturbed by it (the reasoning of Python's ``timeit``).
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import functools
import glob
import importlib
import os
import statistics
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
from host_speed import measure as host_speed

from impactctl.judge import measurements
from impactctl.planning.nlp_library import COMPILE_ENV, compiled_enabled
from impactctl.planning.world_model import clear_checker_cache
from impactctl.robot import load_robot
from impactctl.sequencer import plan_task
from impactctl.sim.runner import run_sequence
from impactctl.taskfile import load_taskfile

CONTACT_SKILLS = {"box", "grab", "pick"}  # steps whose tracking includes an impact or a pressing contact

#: The parts ``--parts`` times: (label, module, attribute path of the function or method).
PARTS = (
    ("box skill", "impactctl.skills.box", "BoxSkill.plan"),
    ("grab skill", "impactctl.skills.grab", "GrabSkill.plan"),
    ("  grab contact states (IK)", "impactctl.skills.grab", "GrabSkill._contacts"),
    ("  grab lift carries", "impactctl.skills.grab_lift", "carry"),
    ("toss skill", "impactctl.skills.toss", "TossSkill.plan"),
    ("  release NLP solves (IPOPT)", "impactctl.skills.toss_nlp", "solve"),
    ("  two-arm release checks", "impactctl.skills.toss_two_arm", "TwoArmClearance.refusal"),
    ("  one-arm release checks", "impactctl.skills.toss_clearance", "ReleaseClearance.refusal"),
    ("sequencer legs", "impactctl.sequencer", "Sequencer._plan_step"),
    ("  BiRRT legs", "impactctl.sequencer", "Sequencer._birrt"),
    ("    BiRRT searches", "impactctl.planning.birrt", "BiRRT.plan"),
    ("    torque checks", "impactctl.sequencer", "torque_excess"),
    ("  two-arm carries / run-ups", "impactctl.sequencer", "Sequencer._carry"),
    ("  flow-on re-plans", "impactctl.sequencer", "Sequencer._flow_on"),
    ("  the step's checkers", "impactctl.sequencer", "Sequencer._checker"),
    ("IK (Arm.ik)", "impactctl.robot.model", "Arm.ik"),
    ("checker builds", "impactctl.planning.world_model", "build_planning_checker"),
    ("1 ms leg checks", "impactctl.planning.validity", "leg_collision"),
)


def in_contact(step) -> bool:
    """Steps whose tracking includes an impact or pads pressing a parcel (a two-arm toss carries it)."""
    return step.skill in CONTACT_SKILLS or (step.skill == "toss" and len(step.robots_used()) > 1)


def plan_timed(task, cell, seed: int | None, repeat: int, best: list[float] | None = None) -> tuple:
    """(plan, median CPU time [s], median wall time [s]) of ``repeat`` plans after one warm-up plan
    (imports, cached models and compiled solvers are not the planner's per-task cost; the collision checkers
    cached per world are, and are built anew for every timed plan); ``best`` receives the least CPU time
    (the module doc: the host's own speed moves the others)."""
    plan = plan_task(task, cell, seed=seed)
    cpu, wall = [], []
    for _ in range(repeat):
        clear_checker_cache()  # each timed plan builds its collision checkers, as a first plan does
        c0, w0 = time.process_time(), time.perf_counter()
        plan = plan_task(task, cell, seed=seed)
        cpu.append(time.process_time() - c0)
        wall.append(time.perf_counter() - w0)
    if best is not None:
        best.append(min(cpu))
    return plan, statistics.median(cpu), statistics.median(wall)


@contextlib.contextmanager
def timed_parts(cpu: dict[str, float], calls: collections.Counter) -> Iterator[None]:
    """While active, every part of ``PARTS`` adds its inclusive CPU time [s] to ``cpu`` and its calls to
    ``calls`` (a call inside a call of the same part counts once)."""
    undo: list[Callable[[], None]] = []
    for label, module, attr in PARTS:
        owner: Any = importlib.import_module(module)
        *path, name = attr.split(".")
        for part in path:
            owner = getattr(owner, part)
        original = getattr(owner, name)
        depth = [0]

        def wrapped(*args: Any, _f: Callable[..., Any] = original, _label: str = label, _depth: list[int] = depth,
                    **kwargs: Any) -> Any:
            if _depth[0]:
                return _f(*args, **kwargs)
            _depth[0] += 1
            c0 = time.process_time()
            try:
                return _f(*args, **kwargs)
            finally:
                cpu[_label] += time.process_time() - c0
                calls[_label] += 1
                _depth[0] -= 1

        setattr(owner, name, functools.wraps(original)(wrapped))
        undo.append(lambda o=owner, n=name, f=original: setattr(o, n, f))
    try:
        yield
    finally:
        for u in undo:
            u()


def parts_rows(path: str, seed: int | None, repeat: int) -> list[tuple[str, float, float]]:
    """(part, CPU time [s] per plan, calls per plan) of ``repeat`` plans of the task file (after a warm-up)."""
    task = load_taskfile(path)
    cell = load_robot(task.cell_path_or_name(), base_dir=task.base_dir)
    plan_task(task, cell, seed=seed)
    cpu: dict[str, float] = collections.defaultdict(float)
    calls: collections.Counter = collections.Counter()
    total = 0.0
    with timed_parts(cpu, calls):
        for _ in range(repeat):
            clear_checker_cache()
            c0 = time.process_time()
            plan_task(task, cell, seed=seed)
            total += time.process_time() - c0
    rows = [("whole plan", total / repeat, 1.0)]
    return rows + [(label, cpu[label] / repeat, calls[label] / repeat) for label, _, _ in PARTS if calls[label]]


def plan_row(path: str, seed: int | None, repeat: int) -> dict:
    task = load_taskfile(path)
    cell = load_robot(task.cell_path_or_name(), base_dir=task.base_dir)
    best: list[float] = []
    plan, cpu, wall = plan_timed(task, cell, seed, repeat, best)
    motion = plan.duration_s
    return {"task": path, "plan_cpu_s": cpu, "plan_s": wall, "motion_s": motion,
            "ratio": cpu / motion if motion > 0 else float("inf"), "plan_cpu_best_s": best[0],
            "ratio_best": best[0] / motion if motion > 0 else float("inf")}


def run_one(path: str, seed: int | None, repeat: int = 1) -> dict:
    task = load_taskfile(path)
    cell = load_robot(task.cell_path_or_name(), base_dir=task.base_dir)
    plan, t_plan_cpu, t_plan = plan_timed(task, cell, seed, repeat)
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
        "plan_s": t_plan, "plan_cpu_s": t_plan_cpu, "motion_s": plan.duration_s,
        "ratio": t_plan_cpu / plan.duration_s if plan.duration_s > 0 else float("inf"),
        "sim_s": res.simulated_time_s, "wall_s": t_sim, "rtf": res.simulated_time_s / t_sim,
        "eq_free": max((t["max_position_error_rad"] for t in free), default=None),
        "eqd_free": max((t["max_velocity_error_rad_s"] for t in free), default=None),
        "eq_contact": max((t["max_position_error_rad"] for t in contact), default=None),
        "landing": landing, "speed_err": speed_err,
        "tilt": [m.outcome.get("final_tilt_rad") for m in meas if task.steps[m.index].skill == "box"],
        "grab": [(m.outcome.get("arrival_time_difference_s"), m.outcome.get("held")) for m in meas
                 if task.steps[m.index].skill == "grab"],
        "failed": [f"step {m.index}: {m.message}" for m in meas if m.status != "ok"],
    }


def ratio(x: float) -> str:
    """A ratio planning time / motion as ``1/N``."""
    return "—" if not x > 0 or x == float("inf") else f"1/{1.0 / x:.1f}"


def fmt(x, spec=".2e"):
    return "—" if x is None else format(x, spec)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="*", default=sorted(glob.glob(str(Path(__file__).parents[1] / "tasks" / "*.yaml"))))
    ap.add_argument("--seed", type=int, default=None)
    ap.add_argument("--plan-only", action="store_true", help="plan only: the planning time and ratio columns")
    ap.add_argument("--repeat", type=int, default=3, help="plans timed per task (median) after one warm-up")
    ap.add_argument("--parts", action="store_true", help="with --plan-only: where the planning CPU time goes")
    ap.add_argument("--compiled-nlp", action="store_true",
                    help=f"IPOPT over compiled NLP functions ({COMPILE_ENV}=1, impactctl.planning.nlp_library; "
                         "the first use on a machine compiles each NLP, ~10-20 s, in the untimed warm-up)")
    args = ap.parse_args()
    if args.compiled_nlp:
        os.environ[COMPILE_ENV] = "1"
    print(f"NLP functions: {'compiled' if compiled_enabled() else 'interpreted (CasADi)'}")
    print(f"load average (1, 5, 15 min): {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(host_speed(3).describe())
    if args.plan_only:
        print(f"{'task':28s} {'plan cpu[s]':>11s} {'plan[s]':>8s} {'motion[s]':>9s} {'cpu/motion':>10s} "
              f"{'best cpu[s]':>11s} {'best ratio':>10s}")
        for f in args.files:
            r = plan_row(f, args.seed, args.repeat)
            print(f"{Path(f).name:28s} {r['plan_cpu_s']:11.3f} {r['plan_s']:8.3f} {r['motion_s']:9.3f} "
                  f"{ratio(r['ratio']):>10s} {r['plan_cpu_best_s']:11.3f} {ratio(r['ratio_best']):>10s}")
        for f in args.files if args.parts else ():
            print(f"\n{Path(f).name}: inclusive CPU time per plan (mean of {args.repeat})")
            for label, cpu, n in parts_rows(f, args.seed, args.repeat):
                print(f"  {label:32s} {cpu:7.3f} s  {n:6.1f} calls")
        return
    rows = [run_one(f, args.seed, args.repeat) for f in args.files]
    print(f"{'task':28s} {'ok':>5s} {'plan cpu[s]':>11s} {'motion[s]':>9s} {'cpu/motion':>10s} {'sim[s]':>7s} "
          f"{'wall[s]':>8s} {'x RT':>5s} {'|e_q| free':>10s} {'|e_qd| free':>11s} {'|e_q| contact':>13s}")
    for r in rows:
        print(f"{Path(r['task']).name:28s} {r['ok']:>2d}/{r['steps']:<2d} {r['plan_cpu_s']:11.3f} "
              f"{r['motion_s']:9.3f} {ratio(r['ratio']):>10s} {r['sim_s']:7.2f} "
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
