"""How fast this host runs impactctl's kind of work: three fixed workloads, so timings from different hosts compare.

Every speed target of issue 14 is a ratio against real time or against the motion's duration, so it moves with
the host: the same code planned ``tasks/box_grab_toss.yaml`` at 1/25-1/29 of its motion on one 2-core VM and at
1/19-1/20 on another, and simulated it at 9-10.5x and at 6.3-6.6x (docs/benchmarks.md, session 12). The
workloads here are the three kinds of work those ratios are made of, each a fixed computation (the same
arithmetic every run), timed as the least CPU time of several repeats (a host that throttles only slows some;
the reasoning of Python's ``timeit``):

* **tracker tick** [µs]: one 1 kHz tracking step of the dual cell on a calm state (``Tracker.step_stacked``: the
  unconstrained path of eq. 23, NumPy on 14-vectors and one Pinocchio RNEA), the simulation's Python per tick;
* **IK** [µs per Levenberg-Marquardt iteration]: ``Arm.ik`` of a fixed pose from a fixed seed, the planner's most
  frequent Python loop (Pinocchio kinematics, small LAPACK solves);
* **physics step** [µs]: ``pybullet.stepSimulation`` of the dual cell's world with the arms holding still under
  zero torque for 10 ms between resets (articulated-body passes, broad phase, the resting contacts).

Printed by ``benchmarks/run.py`` and ``benchmarks/sim_speed.py`` before their timings (``host: ...``, least of 3
runs each), and by itself (least of 5 by default):

    .venv/bin/python benchmarks/host_speed.py [--repeat 5]
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from impactctl.robot import load_robot
from impactctl.sim.tracker import build_tracker, tracked_arms

ROOT = Path(__file__).resolve().parents[1]

#: Calls per timed repeat of each workload.
TRACKER_CALLS = 5000
IK_CALLS = 20
PHYSICS_STEPS = 2000


@dataclass(frozen=True)
class HostSpeed:
    """Least CPU time of each workload (module doc)."""

    tracker_tick_us: float
    ik_iteration_us: float
    physics_step_us: float
    repeat: int

    def describe(self) -> str:
        return (f"host: tracker tick {self.tracker_tick_us:.1f} µs, IK iteration {self.ik_iteration_us:.1f} µs, "
                f"physics step {self.physics_step_us:.1f} µs (least CPU time of {self.repeat} runs, "
                "benchmarks/host_speed.py)")


def _least(work: Callable[[], int], repeat: int) -> float:
    """Least CPU time per unit [µs] of ``work`` (which returns how many units it did) over ``repeat`` runs."""
    best = float("inf")
    for _ in range(repeat):
        c0 = time.process_time()
        units = work()
        best = min(best, (time.process_time() - c0) / units)
    return 1e6 * best


def _tracker_work() -> Callable[[], int]:
    cell = load_robot("dual_panda")
    tracker = build_tracker(tracked_arms(cell), skip_unconstrained=True)
    n = tracker.n
    home = np.concatenate([cell.arms[a].home for a in cell.arm_names])
    stacked = np.zeros(5 * n)
    stacked[:n], stacked[n:2 * n] = home + 1e-4, 0.1  # q, q̇: a calm state just off the reference
    stacked[2 * n:3 * n], stacked[3 * n:4 * n], stacked[4 * n:] = home, 0.1, 0.5  # q_ref, q̇_ref, q̈_ref
    error = np.concatenate([stacked[:n] - stacked[2 * n:3 * n], stacked[n:2 * n] - stacked[3 * n:4 * n]])

    def work() -> int:
        tracker.reset(np.full(n, 0.5))
        for k in range(TRACKER_CALLS):
            out = tracker.step_stacked(k, stacked, None, error)
        assert out.status == "unconstrained"  # the workload is the calm path it names
        return TRACKER_CALLS

    return work


def _ik_work() -> Callable[[], int]:
    from impactctl.robot import ik

    arm = load_robot("panda").arms["panda"]
    target = arm.fk(arm.home + np.array([0.3, -0.2, 0.2, 0.3, -0.2, 0.3, 0.2]))
    iterations = [0]
    solve = ik.solve_small

    def counted(A: np.ndarray, b: np.ndarray) -> np.ndarray:  # one LM iteration solves once
        iterations[0] += 1
        return solve(A, b)

    def work() -> int:
        iterations[0] = 0
        ik.solve_small = counted
        try:
            for _ in range(IK_CALLS):
                arm.ik(pin.SE3(target), np.random.default_rng(0), n_solutions=4, max_restarts=8)
        finally:
            ik.solve_small = solve
        return iterations[0]

    return work


def _physics_least(repeat: int) -> float:
    """The physics workload's least CPU time per step [µs]; its world is closed afterwards (its PyBullet client
    would otherwise stay connected in the calling benchmark)."""
    import pybullet as p

    from impactctl.sim.world import build_world
    from impactctl.taskfile import load_taskfile

    task = load_taskfile(ROOT / "tasks" / "box_grab_toss.yaml")
    cell = load_robot(task.cell_path_or_name(), base_dir=task.base_dir)
    with build_world(task, cell) as world:
        client = world.client

        def work() -> int:
            for k in range(PHYSICS_STEPS):
                if k % 10 == 0:
                    for arm in cell.arm_names:
                        world.set_arm_state(arm, cell.arms[arm].home)
                p.stepSimulation(client)
            return PHYSICS_STEPS

        return _least(work, repeat)


def measure(repeat: int = 5) -> HostSpeed:
    """Time the three workloads (module doc), least of ``repeat`` runs each."""
    return HostSpeed(_least(_tracker_work(), repeat), _least(_ik_work(), repeat), _physics_least(repeat), repeat)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=5, help="runs of each workload (the least CPU time counts)")
    args = ap.parse_args(argv)
    if args.repeat < 1:
        raise SystemExit("error: --repeat must be >= 1")
    print(measure(args.repeat).describe())
    return 0


if __name__ == "__main__":
    sys.exit(main())
