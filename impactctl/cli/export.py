"""``impactctl export FILE --out DIR [--seed N] [--margin M] [--json]``: the plan as CSV for a real Panda.

Plans the task, runs the FCI checks (:mod:`impactctl.realrobot`) and only then writes ``DIR/<arm>.csv``
(``t,q1..q7,dq1..dq7,ddq1..ddq7`` every 1 ms from t = 0), ``DIR/events.csv`` (``t_s,arm,kind,object``:
gripper/suction commands, releases already ``release_delay_s`` early) and ``DIR/manifest.json`` (task
sha256, seed, limits used, every check with its worst ratio). A violated limit is exit code 2 and writes
nothing. See ``docs/real_robot.md``.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import typer

from impactctl.cli.common import console, fail, out, print_json
from impactctl.cli.paths import check_output_dir


def manifest(file: Path, seed: int, cell: Any, result: Any, files: list[str]) -> dict[str, Any]:
    """The ``manifest.json`` document of an export."""
    from impactctl import __version__
    from impactctl.realrobot import DT, FER

    arms = next(iter(result.arms.values()))
    return {
        "task_file": str(file), "task_sha256": hashlib.sha256(file.read_bytes()).hexdigest(), "seed": seed,
        "cell": cell.name, "impactctl_version": __version__, "dt_s": DT, "rows": int(len(arms.t)),
        "duration_s": float(arms.t[-1]), "margin": result.margin,
        "limits": {"scale": 1.0 - result.margin,
                   "velocity_rad_s": list(FER.velocity), "acceleration_rad_s2": list(FER.acceleration),
                   "jerk_rad_s3": list(FER.jerk), "torque_n_m": list(FER.torque),
                   "torque_rate_n_m_s": FER.torque_rate,
                   "position_rad": {arm: {"min": cell.arms[arm].limits.q_min.tolist(),
                                          "max": cell.arms[arm].limits.q_max.tolist()} for arm in result.arms}},
        "checks": [{"check": c.check, "arm": c.arm, "worst_ratio": c.worst_ratio, "joint": c.joint,
                    "time_s": c.time_s, "value": c.value, "limit": c.limit, "ok": c.ok} for c in result.checks],
        "files": files,
    }


def export(file: Path = typer.Argument(..., help="Task file (YAML)."),
           out_dir: Path = typer.Option(..., "--out", help="Output directory (created if missing; the export's "
                                                            "files in it are replaced)."),
           seed: int | None = typer.Option(None, "--seed", min=0, help="Random seed (default: planner.seed)."),
           margin: float = typer.Option(0.0, "--margin", help="Fraction of every FCI limit kept in reserve, in "
                                                               "[0, 1): 0.1 checks against 90 % of each limit."),
           as_json: bool = typer.Option(False, "--json", help="Print the manifest as one JSON object.")) -> None:
    """Plan, check against the FCI limits (1 ms differences, Pinocchio torques) and write CSV for a real Panda."""
    from impactctl.atomic import atomic_write_text
    from impactctl.pipeline import plan_file
    from impactctl.realrobot import arm_csv, events_csv, export_plan

    if not (0.0 <= margin < 1.0):
        fail(2, f"--margin {margin} must be in [0, 1)", hint="e.g. --margin 0.1 keeps 10 % of every limit in reserve")
    check_output_dir(out_dir)
    planned = plan_file(file, seed)
    if planned.plan is None:
        reason = planned.failure.message if planned.failure is not None else "planning failed"
        fail(1, reason, hint=None if planned.failure is None else planned.failure.hint)
    task, cell, plan, seed = planned.task, planned.cell, planned.plan, planned.seed
    with console.status("checking the FCI limits"):
        result = export_plan(cell, task, plan, margin)
    out_dir.mkdir(parents=True, exist_ok=True)
    files = [f"{arm}.csv" for arm in result.arms] + ["events.csv", "manifest.json"]
    for arm, samples in result.arms.items():
        atomic_write_text(out_dir / f"{arm}.csv", arm_csv(samples))
    atomic_write_text(out_dir / "events.csv", events_csv(result.commands))
    doc = manifest(file, seed, cell, result, files)
    atomic_write_text(out_dir / "manifest.json", json.dumps(doc, indent=2, allow_nan=False) + "\n")
    if as_json:
        print_json(doc)
        return
    worst = max(result.checks, key=lambda c: c.worst_ratio)
    out(f"exported {doc['rows']} rows ({doc['duration_s']:.3f} s at 1 ms) per arm to {out_dir}: {', '.join(files)}")
    out(f"all {len(result.checks)} FCI checks pass (margin {margin:g}); closest to its limit: {worst.check} of "
        f"arm {worst.arm} joint {worst.joint} at {worst.worst_ratio:.3f} of the limit")
