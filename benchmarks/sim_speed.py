"""Ticks per second of the simulation (PyBullet + 1 kHz tracking QP + runner) on the panda and dual_panda cells.

Run: .venv/bin/python benchmarks/sim_speed.py [--profile]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "sim"))
from simkit import CosineMove, simple_plan, task_text  # noqa: E402

from impactctl.robot import load_robot  # noqa: E402
from impactctl.sim import runner  # noqa: E402
from impactctl.taskfile import parse_taskfile  # noqa: E402


def bench(cell_name: str, duration: float = 3.0, skip: bool = True):
    cell = load_robot(cell_name)
    task = parse_taskfile(task_text(cell_name, settle=0.0))
    # every joint moves (up to 1.2 rad/s); the dual arms face each other, so they stay on their own side
    amp = np.array([0.4, -0.3, 0.4, 0.3, 0.4, 0.3, 0.4])
    trajs = {a: CosineMove(cell.arms[a].home, amp,
                           [3.0, 2.5, 3.0, 2.0, 3.0, 2.5, 3.0], duration) for i, a in enumerate(cell.arm_names)}
    runner.SKIP_UNCONSTRAINED = skip
    t0 = time.perf_counter()
    res = runner.run_sequence(task, cell, simple_plan(cell, trajs))
    total = time.perf_counter() - t0
    tr = res.steps[0].tracking
    print(f"{cell_name:10s} skip_unconstrained={skip!s:5s}: {res.ticks_per_s:7.0f} ticks/s "
          f"({res.real_time_factor:.2f}x real time; {res.ticks / res.cpu_time_s:.0f} ticks per CPU s; "
          f"QP solved on {res.qp_solves}/{res.ticks} ticks; "
          f"with world build {total:.2f} s)  |e_q| <= {tr.max_position_error_rad:.2e} rad, "
          f"|e_qd| <= {tr.max_velocity_error_rad_s:.2e} rad/s")
    return res


if __name__ == "__main__":
    if "--profile" in sys.argv:
        import cProfile
        import pstats
        cProfile.run("bench('dual_panda')", "/tmp/sim_speed.prof")
        pstats.Stats("/tmp/sim_speed.prof").sort_stats("tottime").print_stats(25)
    else:
        for name in ("panda", "dual_panda"):
            for skip in (True, False):
                bench(name, skip=skip)
