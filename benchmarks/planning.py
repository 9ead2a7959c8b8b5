"""Benchmark of the kinodynamic BiRRT (impactctl.planning) on joint-space scenes with the Panda's limits.

Scenes (7-DoF, limits of the Franka Panda; start q_min + 0.15 (q_max - q_min) at rest, goal
q_max - 0.15 (q_max - q_min) with a random velocity of up to 0.5 v_max per joint):

  free     no obstacle
  spheres  four 7-D spheres of radius 0.6 rad centred on the straight line start -> goal (at 1/5 .. 4/5)
  wall     |q1| < 0.2 rad is blocked except a gap |q2 - 0.8| < 0.6, |q3 + 0.8| < 0.6 [rad]
  narrow   the same wall with a gap of half-width 0.3 rad
  cell     the real Panda (example-robot-data meshes, coal) next to a table and a shelf

The planner checks obstacles inflated by a margin (its edge resolution in the joint-space scenes,
2 cm in the cell); every found trajectory is then verified at 1 kHz against the exact obstacles.
Planning times are given as CPU time of the process (``time.process_time``, what a shared machine's load
changes least) and wall-clock; the load averages before and after the run are printed with them.

With ``--peer PATH`` (a checkout of github.com/cc299792458/dimt-rrt, a Python reproduction of Kunz &
Stilman's DIMT-RRT; see benchmarks/planning_peer.py) the peer plans every query next to ours, in the
same process (seed by seed, in alternating order), and a second table puts both side by side in CPU time:
success, time to the first solution, final planning time, path duration. Both planners call the same
scene function once per configuration. ``--repeat K`` (default 3) runs each short query up to K times,
ours and the peer's alternating, and keeps each planner's least CPU time (the repeats are the same
deterministic computation).

Run:  .venv/bin/python benchmarks/planning.py [--seeds 20] [--steering dimit|ruckig] [--scenes free,wall]
                                              [--peer /tmp/dimt-rrt] [--repeat 3]
      .venv/bin/python benchmarks/planning.py --budget-overrun   (wall time of a query that times out)
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import replace

import numpy as np

from impactctl.planning import BiRRT, PlannerOptions
from impactctl.types import JointLimits, JointState

Q_MIN = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
Q_MAX = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
V_MAX = np.array([2.175] * 4 + [2.61] * 3)
A_MAX = np.array([15, 7.5, 10, 12.5, 15, 20, 20], dtype=float)
J_MAX = np.array([7500, 3750, 5000, 6250, 7500, 10000, 10000], dtype=float)
PANDA = JointLimits(Q_MIN, Q_MAX, V_MAX, A_MAX, J_MAX)
START = Q_MIN + 0.15 * (Q_MAX - Q_MIN)
GOAL = Q_MAX - 0.15 * (Q_MAX - Q_MIN)


def free(q: np.ndarray) -> bool:
    return True


def make_spheres(radius: float = 0.6, margin: float = 0.0):
    """``margin`` [rad] inflates the spheres so that every configuration within ``margin`` of a valid
    one (each joint, inf-norm) is valid in the true scene: radius + margin sqrt(7)."""
    centres = np.array([START + f * (GOAL - START) for f in (0.2, 0.4, 0.6, 0.8)])
    r2 = (radius + margin * np.sqrt(7.0)) ** 2
    cc = (centres * centres).sum(axis=1)
    c2 = 2.0 * centres

    def spheres(q: np.ndarray) -> bool:  # |q - c|^2 = q.q - 2 c.q + c.c, one small matrix-vector product
        return bool((float(q @ q) - c2 @ q + cc).min() > r2)

    return spheres


def make_wall(half_gap: float, margin: float = 0.0):
    """``margin`` [rad] inflates the wall and shrinks the gap (inf-norm), as for the spheres."""
    def wall(q: np.ndarray) -> bool:
        if abs(q[0]) >= 0.2 + margin:
            return True
        return abs(q[1] - 0.8) < half_gap - margin and abs(q[2] + 0.8) < half_gap - margin

    return wall


def make_cell():
    """The Panda next to a table and a shelf (a vertical board plus a shelf plank) between start and goal.

    Returns (limits, is_valid with a 2 cm margin, is_valid exact, start_q, goal_q); raises if the robot
    layer is missing.
    """
    import pinocchio as pin

    from impactctl.robot import load_robot
    from impactctl.robot.collision import BoxGeometry, CollisionChecker

    cell = load_robot("panda")
    fixtures = [
        BoxGeometry("table", [0.8, 1.2, 0.02], pin.SE3(np.eye(3), np.array([0.6, 0.0, -0.011]))),
        BoxGeometry("shelf_board", [0.3, 0.02, 0.6], pin.SE3(np.eye(3), np.array([0.6, 0.0, 0.3]))),
        BoxGeometry("shelf_plank", [0.3, 0.3, 0.02], pin.SE3(np.eye(3), np.array([0.6, 0.0, 0.45]))),
    ]
    planning = CollisionChecker(cell, fixtures=fixtures, margin=0.02)
    exact = CollisionChecker(cell, fixtures=fixtures)
    limits = cell.limits()
    start = np.array([-0.9, 0.3, 0.0, -2.0, 0.0, 2.3, 0.785])
    goal = np.array([0.9, 0.3, 0.0, -2.0, 0.0, 2.3, 0.785])
    return limits, planning.is_valid, exact.is_valid, start, goal


#: With ``--repeat K`` a query is run again (up to K times in all) only while its runs take less CPU time
#: than this [s]: long queries average the load out by themselves (and the peer's slow ones would multiply
#: the benchmark's run time).
REPEAT_BELOW_S = 1.0


def goal_velocity(rng: np.random.Generator, limits: JointLimits, vel_scale: float) -> np.ndarray:
    """The query's goal velocity: the first draw of the seed's generator."""
    return rng.uniform(-vel_scale, vel_scale, limits.dof) * limits.v_max


def plan_ours(limits: JointLimits, is_valid, true_valid, start_q, goal_q, seed: int, vel_scale: float,
              options: PlannerOptions) -> dict:
    """One query of our planner: the seed's generator draws the goal velocity, then plans."""
    rng = np.random.default_rng(seed)
    qd_goal = goal_velocity(rng, limits, vel_scale)
    planner = BiRRT(limits, is_valid, PlannerOptions(**{**options.to_dict(), "seed": seed}))
    res = planner.plan(JointState(start_q), [JointState(goal_q, qd_goal)], rng)
    row = {"found": res.found, "time": res.planning_time_s, "first_time": res.first_solution_time_s,
           "cpu": res.planning_cpu_s, "first_cpu": res.first_solution_cpu_s if res.found else res.planning_cpu_s,
           "iterations": res.iterations, "nodes": res.n_nodes_forward + res.n_nodes_backward,
           "capped": res.time_capped}
    if res.found:
        _, q, qd, qdd = res.trajectory.sample(1e-3)
        row.update(valid=all(true_valid(x) for x in q), duration=res.trajectory.duration,
                   first_duration=res.first_solution_duration, rho=res.trajectory.duration / res.lower_bound,
                   rho_dimit=res.ratio, v=float((np.abs(qd) / limits.v_max).max()),
                   a=float((np.abs(qdd) / limits.a_max).max()))
    return row


def run_scene(name: str, is_valid, true_valid, limits: JointLimits, start_q, goal_q, seeds: int,
              options: PlannerOptions, vel_scale: float = 0.5, peer=None, repeat: int = 1) -> dict:
    """Plan with ``is_valid`` (obstacles inflated by a margin), verify with ``true_valid`` at 1 kHz.

    With ``peer`` (a :class:`planning_peer.Peer`), the peer plans the same query (same start, goal, limits,
    validity check and time budget) next to ours, seed by seed, in alternating order (ours first at even
    seeds), so that the machine's load at that moment falls on both alike. ``repeat`` > 1 runs each query
    up to that many times (ours and the peer's alternating; see ``REPEAT_BELOW_S``) and keeps each one's
    least CPU time: both planners are deterministic under a seed, so the repeats are the same computation
    and the minimum is the one least disturbed by other processes.
    """
    rows, peer_runs = [], []
    for seed in range(seeds):
        qd_goal = goal_velocity(np.random.default_rng(seed), limits, vel_scale)
        mine: list[dict] = []
        theirs: list = []
        for r in range(repeat):
            for who in ("ours", "peer") if (seed + r) % 2 == 0 else ("peer", "ours"):
                if who == "ours" and (not mine or mine[0]["cpu"] < REPEAT_BELOW_S):
                    mine.append(plan_ours(limits, is_valid, true_valid, start_q, goal_q, seed, vel_scale, options))
                elif who == "peer" and peer is not None and (not theirs or theirs[0].cpu_s < REPEAT_BELOW_S):
                    theirs.append(peer.plan(limits, is_valid, true_valid, start_q, goal_q, qd_goal, seed,
                                            options.time_budget_s, options.max_iterations))
        row = dict(mine[0])
        if not row["capped"] and any(m.get("duration") != row.get("duration") for m in mine):
            raise RuntimeError(f"{name} seed {seed}: repeated queries planned different paths")
        for key in ("time", "first_time", "cpu", "first_cpu"):
            row[key] = min(m[key] for m in mine)
        rows.append(row)
        if theirs:
            best = min(theirs, key=lambda p: p.cpu_s)
            peer_runs.append(replace(theirs[0], time_s=min(p.time_s for p in theirs), cpu_s=best.cpu_s))
    ok = [r for r in rows if r["found"]]
    t = np.array([r["time"] for r in rows])
    # Time to the first solution; a query without one counts at the time it used (a lower bound).
    t_first = np.array([r["first_time"] if r["found"] else r["time"] for r in rows])
    cpu, cpu_first = np.array([r["cpu"] for r in rows]), np.array([r["first_cpu"] for r in rows])

    def stat(key, fn):
        return float(fn([r[key] for r in ok])) if ok else float("nan")

    out = {
        "scene": name, "seeds": seeds, "success": len(ok) / seeds,
        "valid_1khz": sum(r["valid"] for r in ok) / max(len(ok), 1),
        "time_median_ms": 1e3 * float(np.median(t)), "time_p90_ms": 1e3 * float(np.percentile(t, 90)),
        "time_max_ms": 1e3 * float(np.max(t)),
        "first_median_ms": 1e3 * float(np.median(t_first)), "first_max_ms": 1e3 * float(np.max(t_first)),
        "cpu_median_ms": 1e3 * float(np.median(cpu)), "first_cpu_median_ms": 1e3 * float(np.median(cpu_first)),
        "duration_median_s": stat("duration", np.median), "duration_mean_s": stat("duration", np.mean),
        "first_duration_median_s": stat("first_duration", np.median),
        "rho_median": stat("rho", np.median),
        "rho_max": stat("rho", np.max), "iterations_median": float(np.median([r["iterations"] for r in rows])),
        "v_peak": stat("v", np.max), "a_peak": stat("a", np.max),
    }
    if peer is not None:
        solved = [p for p in peer_runs if p.found]
        pt = np.array([p.time_s for p in peer_runs])
        pc = np.array([p.cpu_s for p in peer_runs])
        ratios = cpu_first / pc  # seed by seed: our first solution over the peer's (CPU)
        out["peer"] = {
            "success": len(solved) / seeds, "valid_1khz": sum(p.valid_1khz for p in solved) / max(len(solved), 1),
            "time_median_ms": 1e3 * float(np.median(pt)), "time_max_ms": 1e3 * float(np.max(pt)),
            "cpu_median_ms": 1e3 * float(np.median(pc)),
            "seed_ratio_median": float(np.median(ratios)), "seed_ratio_max": float(np.max(ratios)),
            "duration_median_s": float(np.median([p.duration_s for p in solved])) if solved else float("nan"),
            "errors": sorted({p.error for p in peer_runs if p.error}),
        }
    return out


def print_side_by_side(results: list[dict]) -> None:
    """Ours against the peer, scene by scene, in CPU time (the peer stops at its first solution: one time)."""
    head = ("scene", "success ours / peer", "first solution ours / peer [ms CPU]", "ratio (target <= 1/5)",
            "per-seed ratio median / worst", "final ours [ms CPU]", "final <= peer first",
            "duration ours / peer [s]", "valid @1 kHz ours / peer")
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for r in results:
        p = r["peer"]
        ratio = r["first_cpu_median_ms"] / p["cpu_median_ms"]
        final_ok = "yes" if r["cpu_median_ms"] <= p["cpu_median_ms"] else "**no**"
        print(f"| {r['scene']} | {100 * r['success']:.0f} % / {100 * p['success']:.0f} % | "
              f"{r['first_cpu_median_ms']:.2f} / {p['cpu_median_ms']:.1f} | 1/{1 / ratio:.1f} | "
              f"1/{1 / p['seed_ratio_median']:.1f} / 1/{1 / p['seed_ratio_max']:.1f} | "
              f"{r['cpu_median_ms']:.1f} | {final_ok} | {r['duration_median_s']:.3f} / {p['duration_median_s']:.3f} | "
              f"{100 * r['valid_1khz']:.0f} % / {100 * p['valid_1khz']:.0f} % |")
    for r in results:
        if r["peer"]["errors"]:
            print(f"peer errors in {r['scene']}: {'; '.join(r['peer']['errors'])}")


def budget_overrun(budgets=(0.1, 0.3, 1.0)) -> None:
    """Wall-clock time of queries that can only time out (every state but start and goal invalid)
    against their time budget: how far the planner overshoots its cap."""
    start, goal = JointState(START), JointState(GOAL)

    def only_ends(q: np.ndarray) -> bool:
        return bool(np.array_equal(q, start.q) or np.array_equal(q, goal.q))

    print("| budget [s] | wall [s] | reported [s] | wall / budget | iterations |")
    print("|---|---|---|---|---|")
    for budget in budgets:
        opts = PlannerOptions(max_iterations=10**9, time_budget_s=budget)
        t0 = time.perf_counter()
        res = BiRRT(PANDA, only_ends, opts).plan(start, [goal], np.random.default_rng(0))
        wall = time.perf_counter() - t0
        print(f"| {budget:.1f} | {wall:.3f} | {res.planning_time_s:.3f} | {wall / budget:.3f} | {res.iterations} |")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--steering", choices=["dimit", "ruckig"], default="dimit")
    ap.add_argument("--scenes", default="free,spheres,wall,narrow,cell")
    ap.add_argument("--margin", type=float, default=None,
                    help="obstacle inflation [rad] of the joint-space scenes (default: edge_resolution_rad)")
    ap.add_argument("--time-budget", type=float, default=6.0,
                    help="planner time budget per query [s] (a cap; the times reported are medians and p90; "
                         "in the narrow scene one seed in 20 needs more than the task-file default of 2 s)")
    ap.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    ap.add_argument("--peer", metavar="PATH", default=None,
                    help="also run the peer DIMT-RRT from this checkout of github.com/cc299792458/dimt-rrt on "
                         "the same queries (same budget) and print both side by side")
    ap.add_argument("--repeat", type=int, default=3,
                    help="run each query up to this many times (ours and the peer's alternating; only queries "
                         f"under {REPEAT_BELOW_S:g} s CPU) and keep each planner's least CPU time")
    ap.add_argument("--option", action="append", default=[], metavar="NAME=VALUE",
                    help="override a PlannerOptions field (repeatable), e.g. --option stall_iterations=20")
    ap.add_argument("--budget-overrun", action="store_true",
                    help="only measure how far a query that times out overshoots its time budget")
    args = ap.parse_args(argv)
    if args.budget_overrun:
        budget_overrun()
        return 0
    overrides = {}
    for item in args.option:
        key, _, value = item.partition("=")
        default = getattr(PlannerOptions(), key)
        if value == "None":
            overrides[key] = None
        elif isinstance(default, bool):
            overrides[key] = value.lower() in ("1", "true", "yes")
        else:
            overrides[key] = type(default or 0)(value)
    overrides.setdefault("time_budget_s", args.time_budget)
    options = PlannerOptions(steering=args.steering, **overrides)
    # Planner margin = its resolution: 1 kHz validity in the exact scene is then guaranteed.
    m = options.edge_resolution_rad if args.margin is None else args.margin
    peer = None
    if args.peer is not None:
        from planning_peer import Peer

        try:
            peer = Peer(args.peer)
        except FileNotFoundError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
    scenes = {"free": (free, free), "spheres": (make_spheres(margin=m), make_spheres()),
              "wall": (make_wall(0.6, m), make_wall(0.6)), "narrow": (make_wall(0.3, m), make_wall(0.3))}
    out = []
    load_before = os.getloadavg()
    for name in args.scenes.split(","):
        if name == "cell":
            try:
                limits, is_valid, true_valid, sq, gq = make_cell()
            except Exception as exc:  # report, do not hide: the robot layer may be missing
                print(f"cell scene skipped: {type(exc).__name__}: {exc}", file=sys.stderr)
                continue
            out.append(run_scene("cell", is_valid, true_valid, limits, sq, gq, args.seeds, options,
                                 vel_scale=0.2, peer=peer, repeat=args.repeat))
        else:
            out.append(run_scene(name, *scenes[name], PANDA, START, GOAL, args.seeds, options, peer=peer,
                                 repeat=args.repeat))
        print(f"{name}: done", file=sys.stderr)
    load = {"before": load_before, "after": os.getloadavg()}  # 1, 5, 15 min load averages
    if args.json:
        print(json.dumps({"steering": args.steering, "options": options.to_dict(), "repeat": args.repeat,
                          "load": load, "results": out}))
        return 0
    print(f"steering={args.steering}, seeds={args.seeds}, repeat={args.repeat}, margin={m} rad, "
          f"options={options.to_dict()}")
    print("load average (1, 5, 15 min) before: {:.2f} {:.2f} {:.2f}, after: {:.2f} {:.2f} {:.2f} ({} cores)".format(
        *load["before"], *load["after"], os.cpu_count()))
    head = ("scene", "success", "valid @1 kHz", "first [ms CPU]", "t med [ms CPU]", "first [ms]", "t med [ms]",
            "t p90 [ms]", "t max [ms]", "duration [s]", "first duration [s]", "rho med", "rho max", "iters",
            "peak qd/vmax", "peak qdd/amax")
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for r in out:
        print(f"| {r['scene']} | {100 * r['success']:.0f} % | {100 * r['valid_1khz']:.0f} % | "
              f"{r['first_cpu_median_ms']:.2f} | {r['cpu_median_ms']:.1f} | "
              f"{r['first_median_ms']:.1f} | {r['time_median_ms']:.1f} | {r['time_p90_ms']:.1f} | "
              f"{r['time_max_ms']:.0f} | {r['duration_median_s']:.3f} | {r['first_duration_median_s']:.3f} | "
              f"{r['rho_median']:.3f} | {r['rho_max']:.3f} | "
              f"{r['iterations_median']:.0f} | {r['v_peak']:.4f} | {r['a_peak']:.4f} |")
    if peer is not None:
        print(f"\nside by side with the peer DIMT-RRT ({peer.folder.name}; CPU time, medians over {args.seeds} "
              "seeds, each the least of its repeats; a query not solved counts at the time it used):")
        print_side_by_side(out)
    return 0


if __name__ == "__main__":
    t0 = time.perf_counter()
    code = main()
    print(f"(total {time.perf_counter() - t0:.1f} s)", file=sys.stderr)
    sys.exit(code)
