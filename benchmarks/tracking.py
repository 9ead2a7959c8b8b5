"""Free-motion tracking and via-point states of every example task file, with and without the execution
reference.

Usage: .venv/bin/python benchmarks/tracking.py [tasks/*.yaml ...] [--plan-reference]

Per task file (seed from the file): the largest |e_q| [rad] and |e_q̇| [rad/s] over the free-motion ticks
of all steps (:mod:`impactctl.sim.free_motion`), the largest via-point tool position [m] and velocity
[m/s] errors, and for tosses the release: |release position − predicted| [m] and |release velocity −
predicted| / |predicted|. ``--plan-reference`` tracks the plan's own (bang-bang) accelerations instead of
the jerk-limited execution reference (:data:`impactctl.sim.runner.EXECUTION_REFERENCE` = False), i.e.
the tracking before the execution reference existed.
"""

from __future__ import annotations

import argparse
import glob
from pathlib import Path

import numpy as np

import impactctl.sim.runner as runner
from impactctl.judge import measurements
from impactctl.robot import load_robot
from impactctl.sequencer import plan_task
from impactctl.taskfile import load_taskfile


def _max(values: list[float | None]) -> float | None:
    got = [v for v in values if v is not None]
    return max(got) if got else None


def run_one(path: str) -> dict[str, object]:
    """Plan and simulate ``path``; the row of the table."""
    task = load_taskfile(path)
    cell = load_robot(task.cell_path_or_name(), base_dir=task.base_dir)
    plan = plan_task(task, cell, seed=task.planner.seed)
    res = runner.run_sequence(task, cell, plan)
    meas = measurements(task, plan, res)
    rel_p, rel_v = [], []
    for m in meas:
        o, pred = m.outcome, plan.steps[m.index].prediction
        if o.get("release_position") is None or pred.get("predicted_release_position") is None:
            continue
        rel_p.append(float(np.linalg.norm(np.subtract(o["release_position"], pred["predicted_release_position"]))))
        want = np.asarray(pred["predicted_release_velocity"], float)
        rel_v.append(float(np.linalg.norm(np.asarray(o["release_velocity"], float) - want) / np.linalg.norm(want)))
    return {"task": Path(path).name, "ok": sum(m.status == "ok" for m in meas), "steps": len(meas),
            "eq": _max([m.tracking["free_motion_position_error_rad"] for m in meas]),
            "eqd": _max([m.tracking["free_motion_velocity_error_rad_s"] for m in meas]),
            "via_p": _max([m.tracking["via_point_position_error_m"] for m in meas]),
            "via_v": _max([m.tracking["via_point_velocity_error_m_s"] for m in meas]),
            "rel_p": _max(rel_p), "rel_v": _max(rel_v)}


def fmt(x: object, spec: str = ".2e") -> str:
    return "—" if x is None else format(x, spec)


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("files", nargs="*", default=sorted(glob.glob(str(Path(__file__).parents[1] / "tasks" / "*.yaml"))))
    ap.add_argument("--plan-reference", action="store_true", help="track the plan's bang-bang accelerations")
    args = ap.parse_args()
    runner.EXECUTION_REFERENCE = not args.plan_reference
    print(f"reference: {'plan (bang-bang)' if args.plan_reference else 'execution (jerk-limited)'}")
    print(f"{'task':20s} {'ok':>5s} {'|e_q| free':>10s} {'|e_qd| free':>11s} {'via [m]':>9s} {'via [m/s]':>9s} "
          f"{'release [m]':>11s} {'release v':>9s}")
    for f in args.files:
        r = run_one(f)
        print(f"{r['task']:20s} {r['ok']:>2d}/{r['steps']:<2d} {fmt(r['eq']):>10s} {fmt(r['eqd']):>11s} "
              f"{fmt(r['via_p']):>9s} {fmt(r['via_v']):>9s} {fmt(r['rel_p']):>11s} "
              f"{fmt(None if r['rel_v'] is None else 100 * r['rel_v'], '.2f') + ' %':>9s}")


if __name__ == "__main__":
    main()
