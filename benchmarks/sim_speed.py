"""Simulation speed: the runner's 1 kHz loop (PyBullet + tracking QP + events + monitors) against real time.

Two parts:

* ``--tasks`` (default ``tasks/toss.yaml tasks/box_grab_toss.yaml``): each task file is planned once (its
  own seed), then simulated ``--repeat`` times; per run the wall time and this process's CPU time of
  ``run_sequence`` (world build included) and of the tick loop alone. Reported: medians, real-time
  factors (simulated time / time), and the machine's load average, since the machine may be shared
  (wall-clock factors there are noisy; the CPU factor is what the code costs). Also the best run's CPU
  factor and every run's: the runs simulate the same plan bit for bit, so their spread is the host's (on a
  virtual machine the same fixed work took 1.0-1.4x its least CPU time within seconds, docs/benchmarks.md,
  session 10), and the best run is the one least disturbed by it (the reasoning of Python's ``timeit``).
* the synthetic move (``--cells``): 3 s of a smooth move of every joint, no contacts, on the panda and
  dual_panda cells, with the tracker's ``skip_unconstrained`` on and off.

``--parts`` adds, per task, where the loop's CPU time goes (thread CPU time of each part per tick), split
into the ticks on which the pads squeeze an object (the squeeze regulator active) and the others, each
skill monitor on its own.

``--floor`` adds, per task, the loop's PyBullet floor: one run with every PyBullet call the world makes from
the first tick on logged (function and arguments), then those calls alone replayed on a freshly built world,
``--repeat`` times — the same physics to the bit (every joint-state read of the replay equals the run's,
checked), with no controller, monitor or loop around it. Its real-time factor is what the simulation would
reach with every line of the tick's own code free: the ceiling of any faster controller on this host.

Run: .venv/bin/python benchmarks/sim_speed.py [--tasks FILE ...] [--repeat 3] [--parts] [--floor] [--cells]
"""

from __future__ import annotations

import argparse
import collections
import os
import statistics
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "sim"))
from host_speed import measure as host_speed  # noqa: E402
from simkit import CosineMove, simple_plan, task_text  # noqa: E402

from impactctl.robot import load_robot  # noqa: E402
from impactctl.sequencer import plan_task  # noqa: E402
from impactctl.sim import error_log, outcomes, reference, runner, squeeze, tracker, world  # noqa: E402
from impactctl.taskfile import load_taskfile, parse_taskfile  # noqa: E402

DEFAULT_TASKS = ("tasks/toss.yaml", "tasks/box_grab_toss.yaml")


def bench_cell(cell_name: str, duration: float = 3.0, skip: bool = True) -> None:
    cell = load_robot(cell_name)
    task = parse_taskfile(task_text(cell_name, settle=0.0))
    # every joint moves (up to 1.2 rad/s); the dual arms face each other, so they stay on their own side
    amp = np.array([0.4, -0.3, 0.4, 0.3, 0.4, 0.3, 0.4])
    trajs = {a: CosineMove(cell.arms[a].home, amp, [3.0, 2.5, 3.0, 2.0, 3.0, 2.5, 3.0], duration)
             for a in cell.arm_names}
    runner.SKIP_UNCONSTRAINED = skip
    t0 = time.perf_counter()
    res = runner.run_sequence(task, cell, simple_plan(cell, trajs))
    total = time.perf_counter() - t0
    runner.SKIP_UNCONSTRAINED = True
    tr = res.steps[0].tracking
    print(f"{cell_name:10s} skip_unconstrained={skip!s:5s}: {res.ticks_per_s:7.0f} ticks/s "
          f"({res.real_time_factor:.2f}x real time; {res.ticks / res.cpu_time_s:.0f} ticks per CPU s; "
          f"QP solved on {res.qp_solves}/{res.ticks} ticks; with world build {total:.2f} s)  "
          f"|e_q| <= {tr.max_position_error_rad:.2e} rad, |e_qd| <= {tr.max_velocity_error_rad_s:.2e} rad/s")


@dataclass
class PartTimes:
    """Thread CPU time [s] of the loop's parts, split by phase: ``squeeze`` (a tick on which the squeeze
    regulator holds a pad on an object) and ``other``; ``ticks`` counts the physics steps of each phase."""

    cpu: collections.Counter = field(default_factory=collections.Counter)  # (label, phase) -> s
    ticks: collections.Counter = field(default_factory=collections.Counter)  # phase -> physics steps


@contextmanager
def timed_parts() -> Iterator[PartTimes]:
    """Accumulate the thread CPU time [s] of the loop's parts while the block runs (wrappers ≈ 0.3 µs each),
    by phase (:class:`PartTimes`), each skill monitor on its own."""
    acc = PartTimes()
    regulators: list[squeeze.SqueezeRegulator] = []

    def phase() -> str:
        return "squeeze" if regulators and regulators[-1].active else "other"

    parts: list[tuple[Any, str, str]] = [
        (world.SimWorld, "step", "physics (stepSimulation)"), (tracker.Tracker, "step", "tracker (QP, eq. 23)"),
        (tracker.Tracker, "step_stacked", "tracker (QP, eq. 23)"),
        (outcomes.DivergenceGuard, "check", "divergence guard"), (reference.ExecutionReference, "fill", "references"),
        (reference.ExecutionReference, "fill_stacked", "references"),
        (world.SimWorld, "read_state_into", "read joint states"),
        (world.SimWorld, "apply_all_torques", "apply torques"),
        (runner._Run, "_fire", "events"),
        (squeeze.SqueezeRegulator, "apply", "squeeze regulator"),
        (world.SimWorld, "tool_normal_force", "pad force sensors (squeeze)"),
        (error_log.ErrorLog, "record", "tracking error log"),
        (error_log.ErrorLog, "record_stacked", "tracking error log"),
        (outcomes.WorldView, "tool_jacobian", "arm kinematics (squeeze)"),
    ]
    parts = [(cls, name, label) for cls, name, label in parts if hasattr(cls, name)]  # older code: fewer parts
    saved = [(cls, name, getattr(cls, name)) for cls, name, _ in parts]
    saved += [(runner._Run, "_monitor", runner._Run._monitor),
              (squeeze.SqueezeRegulator, "__init__", squeeze.SqueezeRegulator.__init__)]

    last: list[tuple[float, str]] = []  # (thread CPU time at the last physics step's start, its phase)

    def wrap(f: Callable, label: str) -> Callable:
        def g(*a: Any, **k: Any) -> Any:
            ph = phase()
            t0 = time.thread_time()
            if f is physics:
                acc.ticks[ph] += 1
                if last:  # one whole tick: from one physics step's start to the next one's
                    acc.cpu[("whole tick (step to step)", last[0][1])] += t0 - last[0][0]
                last[:] = [(t0, ph)]
            try:
                return f(*a, **k)
            finally:
                acc.cpu[(label, ph)] += time.thread_time() - t0
        return g

    def monitor(run: Any, t: float) -> None:
        ph = phase()
        for m in getattr(run, "sampling", run.monitors.values()):  # (the monitors still sampled; older code: all)
            t0 = time.thread_time()
            m.sample(t, run.view)
            acc.cpu[(f"monitor: {type(m).__name__}", ph)] += time.thread_time() - t0

    init = squeeze.SqueezeRegulator.__init__

    def register(reg: squeeze.SqueezeRegulator, *a: Any, **k: Any) -> None:
        init(reg, *a, **k)
        regulators.append(reg)

    physics = world.SimWorld.step
    for cls, name, label in parts:
        setattr(cls, name, wrap(getattr(cls, name), label))
    runner._Run._monitor = monitor  # type: ignore[method-assign]
    squeeze.SqueezeRegulator.__init__ = register  # type: ignore[method-assign]
    try:
        yield acc
    finally:
        for cls, name, f in saved:
            setattr(cls, name, f)


def print_parts(acc: PartTimes, loop_cpu_s: float) -> None:
    """µs of thread CPU per tick of each part, in the squeeze ticks, the other ticks and over all ticks."""
    sq, other = acc.ticks["squeeze"], acc.ticks["other"]
    total = sq + other
    def order(label: str) -> tuple[bool, float]:
        return not label.startswith("whole"), -acc.cpu[(label, "squeeze")] - acc.cpu[(label, "other")]

    labels = sorted({label for label, _ in acc.cpu}, key=order)
    print(f"    {'part (µs of CPU per tick)':34s} {'squeeze':>8s} {'other':>8s} {'all':>8s}   "
          f"({sq} squeeze ticks, {other} other)")
    for label in labels:
        s_, o_ = acc.cpu[(label, "squeeze")], acc.cpu[(label, "other")]
        print(f"    {label:34s} {1e6 * s_ / max(sq, 1):8.1f} {1e6 * o_ / max(other, 1):8.1f} "
              f"{1e6 * (s_ + o_) / max(total, 1):8.1f}")
    rest = loop_cpu_s - sum(v for (label, _), v in acc.cpu.items() if not label.startswith("whole"))
    print(f"    {'the rest of the loop':34s} {'':8s} {'':8s} {1e6 * rest / max(total, 1):8.1f}")


class LoggedPyBullet:
    """The pybullet module as a :class:`~impactctl.sim.world.SimWorld` sees it: every call passed through and
    logged as (function, positional arguments, keyword arguments), with the joint-state reads' results."""

    def __init__(self, module: Any) -> None:
        self.module = module
        self.calls: list[tuple[Callable[..., Any], tuple, dict]] = []
        self.joint_states: list[Any] = []

    def __getattr__(self, name: str) -> Any:
        value = getattr(self.module, name)
        if not callable(value):
            return value
        calls, reads = self.calls, self.joint_states

        def logged(*a: Any, **k: Any) -> Any:
            a = tuple(x.copy() if isinstance(x, np.ndarray) else x for x in a)
            calls.append((value, a, k))
            out = value(*a, **k)
            if value is self.module.getJointStates:
                reads.append(out)
            return out
        return logged


def physics_floor(task: Any, cell: Any, plan: Any, repeat: int) -> tuple[list[float], int, int]:
    """(CPU times [s] of the replays, PyBullet calls replayed, ticks): one run of ``plan`` with the world's
    PyBullet calls logged from the first tick on, then the calls alone replayed ``repeat`` times, each on a
    freshly built world (module doc, ``--floor``)."""
    def build() -> Any:
        return world.build_world(task, cell, plan.initial, dt=1.0 / task.controller.rate_hz)

    recorded = build()
    log = LoggedPyBullet(recorded.p)
    client = recorded.client
    recorded.p = log
    try:
        ticks = runner._Run(task, cell, plan, recorded, None, None).run().ticks
    finally:
        recorded.p = log.module
        recorded.close()
    read = log.module.getJointStates
    cpus = []
    for _ in range(repeat):
        replay = build()
        try:
            if replay.client != client:
                raise SystemExit(f"error: the replay's PyBullet client is {replay.client}, the run's {client}")
            reads = []
            c0 = time.process_time()
            for f, a, k in log.calls:
                out = f(*a, **k)
                if f is read:
                    reads.append(out)
            cpus.append(time.process_time() - c0)
        finally:
            replay.close()
        if reads != log.joint_states:
            raise SystemExit("error: the replayed PyBullet calls did not reproduce the run's joint states")
    return cpus, len(log.calls), ticks


def bench_task(path: str, repeat: int, parts: bool, floor: bool = False) -> None:
    task = load_taskfile(path)
    cell = load_robot(task.cell_path_or_name(), base_dir=task.base_dir)
    plan = plan_task(task, cell)
    walls, cpus, loop_walls, loop_cpus = [], [], [], []
    res = None
    for _ in range(repeat):
        w0, c0 = time.perf_counter(), time.process_time()
        res = runner.run_sequence(task, cell, plan)
        walls.append(time.perf_counter() - w0)
        cpus.append(time.process_time() - c0)
        loop_walls.append(res.wall_time_s)
        loop_cpus.append(res.cpu_time_s)
    assert res is not None
    sim = res.simulated_time_s
    med = statistics.median
    print(f"{path}: {sim:.2f} s simulated, {res.ticks} ticks, median of {repeat} runs; load average "
          f"{' '.join(f'{x:.1f}' for x in os.getloadavg())}")
    print(f"  run_sequence: wall {med(walls):.2f} s ({sim / med(walls):.1f}x real time), "
          f"CPU {med(cpus):.2f} s ({sim / med(cpus):.1f}x)")
    print(f"  best run:     CPU {min(cpus):.2f} s ({sim / min(cpus):.1f}x); every run's CPU factor: "
          f"{' '.join(f'{sim / c:.1f}x' for c in cpus)}")
    print(f"  tick loop:    wall {med(loop_walls):.2f} s ({sim / med(loop_walls):.1f}x), "
          f"CPU {med(loop_cpus):.2f} s ({sim / med(loop_cpus):.1f}x), {1e6 * med(loop_cpus) / res.ticks:.0f} µs/tick")
    frozen = [f'{f.name} at {f.time_s:.2f} s' for f in getattr(res, 'frozen', ())]
    print(f"  frozen objects: {frozen}")
    if parts:
        with timed_parts() as acc:
            res = runner.run_sequence(task, cell, plan)
        print_parts(acc, res.cpu_time_s)
    if floor:
        cpus_floor, n_calls, ticks = physics_floor(task, cell, plan, repeat)
        best = min(cpus_floor)
        print(f"  PyBullet floor: its {n_calls} calls ({n_calls / ticks:.1f} a tick) alone, replayed: CPU "
              f"{statistics.median(cpus_floor):.2f} s median, {best:.2f} s best ({sim / best:.1f}x real time, "
              f"{1e6 * best / ticks:.0f} µs/tick; the run's loop: {1e6 * min(loop_cpus) / res.ticks:.0f} µs/tick best)")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tasks", nargs="*", default=list(DEFAULT_TASKS), help="task files to plan and simulate")
    ap.add_argument("--repeat", type=int, default=3, help="simulations per task file (medians are reported)")
    ap.add_argument("--parts", action="store_true", help="also break the loop's CPU time down by part")
    ap.add_argument("--floor", action="store_true",
                    help="also replay each run's PyBullet calls alone: the physics' own ceiling on this host")
    ap.add_argument("--cells", action="store_true", help="also run the synthetic smooth move on both cells")
    args = ap.parse_args(argv)
    if args.repeat < 1:
        raise SystemExit("error: --repeat must be >= 1")
    os.chdir(ROOT)
    print(host_speed(3).describe())
    for path in args.tasks:
        bench_task(path, args.repeat, args.parts, args.floor)
    if args.cells:
        for name in ("panda", "dual_panda"):
            for skip in (True, False):
                bench_cell(name, skip=skip)
    return 0


if __name__ == "__main__":
    sys.exit(main())
