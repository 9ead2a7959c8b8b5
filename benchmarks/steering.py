"""Batched DIMIT go-to time vs one Ruckig call per pair (7-DoF Panda limits).

Run: .venv/bin/python benchmarks/steering.py [--nodes 10000] [--repeat 20]
Prints throughput of both, the ratio, and the maximum relative difference of the durations.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from impactctl.steering import dimit
from impactctl.types import JointLimits

V_MAX = np.array([2.175] * 4 + [2.61] * 3)
A_MAX = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])
Q_MIN = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
Q_MAX = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--nodes", type=int, default=10_000)
    ap.add_argument("--repeat", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    from ruckig import InputParameter, Ruckig, Trajectory

    rng = np.random.default_rng(args.seed)
    n = args.nodes
    limits = JointLimits(Q_MIN, Q_MAX, V_MAX, A_MAX)
    q0 = rng.uniform(Q_MIN, Q_MAX, (n, 7))
    v0 = rng.uniform(-V_MAX, V_MAX, (n, 7))
    q1 = rng.uniform(Q_MIN, Q_MAX)
    v1 = rng.uniform(-V_MAX, V_MAX)

    results = {}
    for sync in (True, False):
        best = np.inf
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            T = dimit.goto_time(q0, v0, q1, v1, limits, synchronised=sync)
            best = min(best, time.perf_counter() - t0)
        results[sync] = (T, best)

    otg, inp, traj = Ruckig(7), InputParameter(7), Trajectory(7)
    inp.max_velocity = V_MAX
    inp.max_acceleration = A_MAX
    inp.target_position = q1
    inp.target_velocity = v1
    R = np.empty(n)
    t0 = time.perf_counter()
    for i in range(n):
        inp.current_position = q0[i]
        inp.current_velocity = v0[i]
        otg.calculate(inp, traj)
        R[i] = traj.duration
    t_ruckig = time.perf_counter() - t0

    T_sync, t_sync = results[True]
    T_lb, t_lb = results[False]
    err = np.max(np.abs(T_sync - R) / R)
    print(f"nodes: {n} x 7 DoF (Panda limits), seed {args.seed}")
    print(f"ruckig, one call per pair     : {n / t_ruckig:12.0f} pairs/s  ({t_ruckig * 1e3:8.2f} ms)")
    print(f"dimit.goto_time synchronised  : {n / t_sync:12.0f} pairs/s  ({t_sync * 1e3:8.2f} ms)"
          f"  ratio {t_ruckig / t_sync:6.1f}x")
    print(f"dimit.goto_time lower bound   : {n / t_lb:12.0f} pairs/s  ({t_lb * 1e3:8.2f} ms)"
          f"  ratio {t_ruckig / t_lb:6.1f}x")
    print(f"max |T_dimit - T_ruckig| / T_ruckig = {err:.2e}; "
          f"rows where sync > lower bound: {int(np.sum(T_sync > T_lb))}")


if __name__ == "__main__":
    main()
