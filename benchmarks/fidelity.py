"""Fidelity benchmark: task files a user would write, each run end to end through ``impactctl run``.

A *family* is a function ``(rng, ctx) -> TaskCase`` registered in :data:`FAMILIES` (add box, grab or
two-arm toss families the same way). Every case is written to a YAML file and run in a subprocess
(``impactctl run FILE --report r.json``); the case is then classified:

* ``success``: exit 0;
* ``refused``: exit 2 before simulation (acceptable only when the case really cannot be done);
* ``plan_failed``: planning failed with another exit code (never acceptable);
* ``failed``: a step missed its tolerance after a successful plan (never acceptable).

Usage::

    python benchmarks/fidelity.py --seed 0 --cases 40                 # every family
    python benchmarks/fidelity.py --seed 0 --cases 10 --family toss_free --keep /tmp/cases
    git archive COMMIT | tar -x -C /tmp/old && python benchmarks/fidelity.py --code /tmp/old   # "before"

Prints, per family, the success rate, the landing error median / p90 and the run time, then every
failure with its cause (exit code, failed step, message).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parent.parent
HOME_Q = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
GROUND_Z = 0.0  # [m] the simulation's ground plane (where the base stands)
BASE_CLEARANCE_M = 0.25  # [m] a container's corners stay this far from the arm's base axis


@dataclass(frozen=True)
class TaskCase:
    """One generated task file: its family, a short description and the YAML content."""

    family: str
    description: str
    task: dict


@dataclass(frozen=True)
class Context:
    """What families share: the single-arm tossing workspace (occupied cell centres per layer)."""

    targets: np.ndarray  # (n, 3) [m] landing points of the sampled launches
    velocities: np.ndarray  # (n, 3) [m/s] their landing velocities


@dataclass
class Outcome:
    """The classified result of one case."""

    case: TaskCase
    kind: str  # success | refused | plan_failed | failed
    exit_code: int
    wall_s: float
    landing_errors_m: list[float] = field(default_factory=list)
    failed_step: str = ""
    message: str = ""


def build_context(rng: np.random.Generator, samples: int = 600) -> Context:
    """Launch samples of the Panda's tossing workspace (Algorithm 3) landing above the ground."""
    from impactctl.robot import load_robot
    from impactctl.skills.ballistics import landing_times
    from impactctl.skills.workspace import reachable_workspace

    cell = load_robot("panda")
    reach = reachable_workspace(list(cell.arms.values()), rng, samples=samples, velocities_per_sample=12)
    p0, v0 = reach.launches
    keep = p0[:, 2] > 0.15  # a release well above the ground
    p0, v0 = p0[keep], v0[keep]
    z = rng.uniform(GROUND_Z + 0.10, 0.6, size=p0.shape[0])
    t = np.array([landing_times(p0[i:i + 1], v0[i:i + 1], z[i])[0] for i in range(p0.shape[0])])
    ok = np.isfinite(t) & (t > 0.15)
    t, p0, v0, z = t[ok], p0[ok], v0[ok], z[ok]
    land = p0 + v0 * t[:, None] + 0.5 * np.array([0.0, 0.0, -9.81]) * t[:, None] ** 2
    vel = v0 + np.array([0.0, 0.0, -9.81]) * t[:, None]
    r = np.linalg.norm(land[:, :2], axis=1)
    ok = (r > 0.35) & (r < 1.3)
    return Context(land[ok], vel[ok])


def _parcel(rng: np.random.Generator) -> dict:
    size = rng.uniform(0.04, 0.15, size=3).round(3)
    return {"size": size.tolist(), "mass": float(round(rng.uniform(0.05, 1.5), 3))}


def _target(rng: np.random.Generator, ctx: Context, min_z: float,
            min_radius: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """A landing point of the workspace samples at least ``min_z`` high and ``min_radius`` from the base."""
    idx = np.flatnonzero((ctx.targets[:, 2] >= min_z) & (np.linalg.norm(ctx.targets[:, :2], axis=1) >= min_radius))
    i = int(rng.choice(idx))
    return ctx.targets[i].round(3), ctx.velocities[i].round(2)


def _toss_step(rng: np.random.Generator, target: np.ndarray, v_land: np.ndarray) -> dict:
    step: dict = {"skill": "toss", "robot": "panda", "object": "p", "target": {"position": target.tolist()},
                  "tolerance_m": 0.03}
    if rng.uniform() < 0.4:
        step["landing_velocity"] = v_land.tolist()
    if rng.uniform() < 0.25:
        step["target"]["rpy"] = [0.0, 0.0, float(round(rng.uniform(-np.pi, np.pi), 2))]
    return step


def family_toss_free(rng: np.random.Generator, ctx: Context) -> TaskCase:
    """A held parcel tossed anywhere in the workspace above the ground, no fixtures."""
    obj = _parcel(rng)
    min_z = GROUND_Z + 0.5 * float(np.linalg.norm(obj["size"])) + 0.02
    target, v = _target(rng, ctx, min_z)
    step = _toss_step(rng, target, v)
    task = {"cell": "panda", "objects": {"p": {**obj, "held_by": "panda"}}, "steps": [step]}
    return TaskCase("toss_free", f"{obj['size']} {obj['mass']} kg -> {target.tolist()}", task)


def family_toss_container(rng: np.random.Generator, ctx: Context) -> TaskCase:
    """A held parcel tossed into an open container whose opening is centred on the target."""
    obj = _parcel(rng)
    inner = float(max(obj["size"][:2])) + rng.uniform(0.12, 0.25)
    depth = float(round(rng.uniform(0.10, 0.2), 3))
    side = round(inner + 0.02, 3)
    target, v = _target(rng, ctx, GROUND_Z + depth, min_radius=BASE_CLEARANCE_M + side / np.sqrt(2))
    bin_ = {"kind": "container", "size": [side, side, depth], "wall": 0.01,
            "pose": {"position": [float(target[0]), float(target[1]), float(round(target[2] - 0.5 * depth, 3))]}}
    step = _toss_step(rng, target, v)
    task = {"cell": "panda", "objects": {"p": {**obj, "held_by": "panda"}}, "fixtures": {"bin": bin_},
            "steps": [step]}
    return TaskCase("toss_container", f"{obj['size']} {obj['mass']} kg -> bin at {target.tolist()}", task)


def family_pick_toss(rng: np.random.Generator, ctx: Context) -> TaskCase:
    """Pick a parcel from a table in front of the arm, then toss it (into a container half the time)."""
    obj = _parcel(rng)
    obj["size"][2] = float(min(obj["size"][2], 0.10))
    ang = rng.uniform(-0.6, 0.6)
    r = rng.uniform(0.40, 0.60)
    xy = [float(round(r * np.cos(ang), 3)), float(round(r * np.sin(ang), 3))]
    table = {"kind": "box", "size": [0.40, 0.60, 0.02],
             "pose": {"position": [0.5, 0.0, -0.01]}}
    obj["pose"] = {"position": [*xy, round(0.5 * obj["size"][2], 4)]}
    fixtures: dict = {"table": table}
    min_z = GROUND_Z + 0.5 * float(np.linalg.norm(obj["size"])) + 0.02
    with_bin = rng.uniform() < 0.5
    side = round(float(max(obj["size"][:2])) + 0.2, 3)
    reach = (BASE_CLEARANCE_M + side / np.sqrt(2)) if with_bin else 0.0
    for _ in range(200):  # a target (and its bin) away from the table
        target, v = _target(rng, ctx, min_z, min_radius=reach)
        pad = side / 2 if with_bin else 0.0
        if not (0.3 - pad <= target[0] <= 0.7 + pad and abs(target[1]) <= 0.3 + pad):
            break
    if with_bin:
        depth = 0.12
        fixtures["bin"] = {"kind": "container", "size": [side, side, depth], "wall": 0.01,
                           "pose": {"position": [float(target[0]), float(target[1]),
                                                 float(round(target[2] - 0.5 * depth, 3))]}}
    steps = [{"skill": "pick", "robot": "panda", "object": "p"}, _toss_step(rng, target, v)]
    task = {"cell": "panda", "objects": {"p": obj}, "fixtures": fixtures, "steps": steps}
    return TaskCase("pick_toss", f"pick at {xy}, {obj['size']} {obj['mass']} kg -> {target.tolist()}", task)


#: Registered families: name -> generator ``(rng, ctx) -> TaskCase``.
FAMILIES: dict[str, Callable[[np.random.Generator, Context], TaskCase]] = {
    "toss_free": family_toss_free,
    "toss_container": family_toss_container,
    "pick_toss": family_pick_toss,
}


def _failure(report: dict | None, stderr: str) -> tuple[str, str]:
    if report is not None:
        for s in report.get("steps", []):
            if s.get("status") != "ok":
                return f"steps[{s.get('index')}] {s.get('skill')}", str(s.get("message", ""))
    lines = [ln for ln in stderr.strip().splitlines() if ln.strip()]
    msg = " | ".join(ln for ln in lines if ln.startswith(("error", "hint")))
    return "", msg or (lines[-1] if lines else "")


def run_case(case: TaskCase, workdir: Path, index: int, seed: int, timeout_s: float,
             code: Path | None = None) -> Outcome:
    """Write the case's task file and run it through ``impactctl run`` (of the source tree ``code``, default:
    the installed one); classify the result."""
    path = workdir / f"{case.family}_{index:03d}.yaml"
    path.write_text(f"# {case.description}\n" + yaml.safe_dump(case.task, sort_keys=False))
    rep_path = path.with_suffix(".report.json")
    exe = [sys.executable, "-m", "impactctl", "run", str(path), "--report", str(rep_path), "--seed", str(seed)]
    t0 = time.perf_counter()
    try:
        env = dict(os.environ)
        if code is not None:
            env["PYTHONPATH"] = os.pathsep.join([str(code), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
        proc = subprocess.run(exe, capture_output=True, text=True, timeout=timeout_s, cwd=workdir, env=env)
        rc, stderr = proc.returncode, proc.stderr
    except subprocess.TimeoutExpired:
        rc, stderr = -1, f"timeout after {timeout_s:.0f} s"
    wall = time.perf_counter() - t0
    report = json.loads(rep_path.read_text()) if rep_path.exists() else None
    errors = []
    if report is not None:
        errors = [float(s["outcome"]["landing_error_m"]) for s in report["steps"]
                  if s.get("skill") == "toss" and (s.get("outcome") or {}).get("landing_error_m") is not None]
    simulated = report is not None and any(s.get("tracking") for s in report.get("steps", []))
    if rc == 0:
        kind = "success"
    elif rc == 2 and not simulated:
        kind = "refused"
    elif simulated:
        kind = "failed"
    else:
        kind = "plan_failed"
    step, msg = ("", "") if kind == "success" else _failure(report, stderr)
    return Outcome(case, kind, rc, wall, errors, step, msg)


def summarise(outcomes: list[Outcome]) -> str:
    """Per-family table and the failure list (text)."""
    lines = [f"{'family':<16}{'cases':>6}{'success':>9}{'refused':>9}{'plan_f':>8}{'failed':>8}"
             f"{'err med mm':>12}{'err p90 mm':>12}{'run s med':>11}"]
    for fam in dict.fromkeys(o.case.family for o in outcomes):
        rows = [o for o in outcomes if o.case.family == fam]
        errs = np.array([e for o in rows if o.kind in ("success", "failed") for e in o.landing_errors_m])
        count = {k: sum(o.kind == k for o in rows) for k in ("success", "refused", "plan_failed", "failed")}
        med = f"{1e3 * np.median(errs):.1f}" if errs.size else "-"
        p90 = f"{1e3 * np.percentile(errs, 90):.1f}" if errs.size else "-"
        lines.append(f"{fam:<16}{len(rows):>6}{100 * count['success'] / len(rows):>8.0f}%{count['refused']:>9}"
                     f"{count['plan_failed']:>8}{count['failed']:>8}{med:>12}{p90:>12}"
                     f"{np.median([o.wall_s for o in rows]):>11.1f}")
    bad = [o for o in outcomes if o.kind != "success"]
    if bad:
        lines.append("")
        lines.append("not successful:")
    for o in bad:
        lines.append(f"  [{o.kind}] {o.case.family}: {o.case.description}: exit {o.exit_code} "
                     f"{o.failed_step}: {o.message[:400]}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seed", type=int, default=0, help="seed of the case generator and of every run")
    ap.add_argument("--cases", type=int, default=20, help="cases per family")
    ap.add_argument("--family", action="append", choices=sorted(FAMILIES), help="run only this family (repeatable)")
    ap.add_argument("--keep", type=Path, default=None, help="keep the task files and reports in this directory")
    ap.add_argument("--timeout", type=float, default=300.0, help="per-case timeout [s]")
    ap.add_argument("--json", type=Path, default=None, help="also write the outcomes as JSON")
    ap.add_argument("--code", type=Path, default=None,
                    help="run the cases with the impactctl of this source tree (e.g. an older commit's "
                         "`git archive`); the cases are generated by the installed one, so they are the same")
    args = ap.parse_args(argv)
    if args.cases < 1:
        ap.error("--cases must be >= 1")
    rng = np.random.default_rng(args.seed)
    ctx = build_context(rng)
    workdir = args.keep or Path(tempfile.mkdtemp(prefix="fidelity_"))
    workdir.mkdir(parents=True, exist_ok=True)
    outcomes: list[Outcome] = []
    try:
        for fam in args.family or list(FAMILIES):
            fam_rng = np.random.default_rng([args.seed, sorted(FAMILIES).index(fam)])
            for k in range(args.cases):
                out = run_case(FAMILIES[fam](fam_rng, ctx), workdir, k, args.seed, args.timeout, args.code)
                outcomes.append(out)
                print(f"{fam} {k}: {out.kind} ({out.wall_s:.1f} s) {out.message[:160]}", flush=True)
    finally:
        if args.keep is None:
            shutil.rmtree(workdir, ignore_errors=True)
    print()
    print(summarise(outcomes))
    if args.json is not None:
        args.json.write_text(json.dumps([{"family": o.case.family, "description": o.case.description,
                                          "kind": o.kind, "exit_code": o.exit_code, "wall_s": o.wall_s,
                                          "landing_errors_m": o.landing_errors_m, "failed_step": o.failed_step,
                                          "message": o.message} for o in outcomes], indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
