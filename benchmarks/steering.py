"""Batched DIMIT go-to time vs one Ruckig call per pair (7-DoF Panda limits).

Run: .venv/bin/python benchmarks/steering.py [--nodes 10000] [--repeat 7] [--inner 5] [--seed 0]

``--repeat`` rounds each time Ruckig once (one call per pair, same problems: every node to one sample)
and DIMIT ``--inner`` times (synchronised and lower bound), interleaved so that load from other processes
on a shared machine hits both alike. Prints best-of and median throughput, the ratio of the medians and of
the bests, and checks exactness: the maximum relative difference of the synchronised durations from
Ruckig's must be <= 1e-9 (exit code 1 otherwise, or when the median ratio is below ``--min-ratio``).
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from impactctl.steering import dimit
from impactctl.types import JointLimits

V_MAX = np.array([2.175] * 4 + [2.61] * 3)
A_MAX = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])
Q_MIN = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
Q_MAX = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
#: Required agreement of the synchronised duration with Ruckig's (relative).
RTOL = 1e-9


def _ruckig_durations(q0, v0, q1, v1) -> np.ndarray:
    """One Ruckig call per pair (time-synchronised, no jerk limit) [s]."""
    from ruckig import InputParameter, Ruckig, Trajectory

    dof = q0.shape[1]
    otg, inp, traj = Ruckig(dof), InputParameter(dof), Trajectory(dof)
    inp.max_velocity = V_MAX
    inp.max_acceleration = A_MAX
    inp.target_position = q1
    inp.target_velocity = v1
    out = np.empty(q0.shape[0])
    for i in range(q0.shape[0]):
        inp.current_position = q0[i]
        inp.current_velocity = v0[i]
        otg.calculate(inp, traj)
        out[i] = traj.duration
    return out


def _timed(fn):
    t0 = time.perf_counter()
    res = fn()
    return res, time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--nodes", type=int, default=10_000)
    ap.add_argument("--repeat", type=int, default=7, help="rounds (Ruckig timed once per round)")
    ap.add_argument("--inner", type=int, default=5, help="DIMIT calls per round and mode")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--min-ratio", type=float, default=0.0, help="fail when the median ratio is below")
    args = ap.parse_args()

    rng = np.random.default_rng(args.seed)
    n = args.nodes
    limits = JointLimits(Q_MIN, Q_MAX, V_MAX, A_MAX)
    q0 = rng.uniform(Q_MIN, Q_MAX, (n, 7))
    v0 = rng.uniform(-V_MAX, V_MAX, (n, 7))
    q1 = rng.uniform(Q_MIN, Q_MAX)
    v1 = rng.uniform(-V_MAX, V_MAX)

    times = {"ruckig": [], "sync": [], "lb": []}
    R = T_sync = T_lb = None
    for _ in range(args.repeat):
        R, dt = _timed(lambda: _ruckig_durations(q0, v0, q1, v1))
        times["ruckig"].append(dt)
        for _ in range(args.inner):
            T_sync, dt = _timed(lambda: dimit.goto_time(q0, v0, q1, v1, limits, synchronised=True))
            times["sync"].append(dt)
            T_lb, dt = _timed(lambda: dimit.goto_time(q0, v0, q1, v1, limits, synchronised=False))
            times["lb"].append(dt)
    best = {k: min(v) for k, v in times.items()}
    med = {k: float(np.median(v)) for k, v in times.items()}

    err = float(np.max(np.abs(T_sync - R) / R))
    print(f"nodes: {n} x 7 DoF (Panda limits), seed {args.seed}; {args.repeat} rounds "
          f"(Ruckig x1, DIMIT x{args.inner} each)")
    print(f"{'':31s} {'median':>14s} {'best':>14s}   ratio median  best")
    for key, label in (("ruckig", "ruckig, one call per pair"), ("sync", "dimit.goto_time synchronised"),
                       ("lb", "dimit.goto_time lower bound")):
        line = (f"{label:31s} {n / med[key]:9.0f} /s {n / best[key]:9.0f} /s   "
                f"({med[key] * 1e3:7.2f} ms, best {best[key] * 1e3:7.2f} ms)")
        if key != "ruckig":
            line += f"  {med['ruckig'] / med[key]:6.1f}x {best['ruckig'] / best[key]:6.1f}x"
        print(line)
    print(f"max |T_dimit - T_ruckig| / T_ruckig = {err:.2e} (required <= {RTOL:.0e}); "
          f"rows where sync > lower bound: {int(np.sum(T_sync > T_lb))}; "
          f"lower bound <= sync everywhere: {bool(np.all(T_lb <= T_sync))}")
    ok = err <= RTOL and bool(np.all(T_lb <= T_sync))
    ratio = med["ruckig"] / med["sync"]
    if ratio < args.min_ratio:
        print(f"FAIL: median synchronised ratio {ratio:.1f}x < {args.min_ratio:.1f}x")
        ok = False
    if not ok:
        print("FAIL")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
