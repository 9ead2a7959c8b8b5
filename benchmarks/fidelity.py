"""Fidelity benchmark: task files a user would write, each run end to end through ``impactctl run``.

A *family* is a function ``(rng, ctx) -> TaskCase`` registered in the ``FAMILIES`` of its
module (``fidelity_toss``, ``fidelity_box``, ``fidelity_grab``, ``fidelity_dual_toss``). Every case is
written to a YAML file and run in a subprocess (``impactctl run FILE --report r.json``); the case is then
classified:

* ``success``: exit 0;
* ``refused``: exit 2 before simulation (acceptable only when the case really cannot be done);
* ``plan_failed``: planning failed with another exit code (never acceptable);
* ``failed``: a step missed its tolerance after a successful plan (never acceptable).

Usage::

    python benchmarks/fidelity.py --seed 0 --cases 40                 # every family
    python benchmarks/fidelity.py --seed 0 --cases 10 --family toss_free --keep /tmp/cases
    git archive COMMIT | tar -x -C /tmp/old && python benchmarks/fidelity.py --code /tmp/old   # "before"

Prints, per family, the success rate, the landing error median / p90 and the run time, the median / p90 of
a family's own metric where its module registers one in ``METRICS`` (``fidelity_grab``: each pad's
relative force error), then every failure with its cause (exit code, failed step, message).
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
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import fidelity_box
import fidelity_dual_toss
import fidelity_grab
import fidelity_toss
import numpy as np
import yaml
from fidelity_common import Context, TaskCase, build_context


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
    metric: list[float] = field(default_factory=list)  # the family's METRICS value, if it has one



#: Every registered family: name -> generator ``(rng, ctx) -> TaskCase`` (one module per kind of task).
FAMILIES: dict[str, Callable[[np.random.Generator, Context], TaskCase]] = {
    **fidelity_toss.FAMILIES,
    **fidelity_box.FAMILIES,
    **fidelity_grab.FAMILIES,
    **fidelity_dual_toss.FAMILIES,
}
#: Family -> (name, report -> values): an extra per-family metric (median and p90 printed after the table).
METRICS: dict[str, tuple[str, Callable[[dict], list[float]]]] = {**fidelity_grab.METRICS}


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
    metric = METRICS[case.family][1](report) if case.family in METRICS and report is not None else []
    return Outcome(case, kind, rc, wall, errors, step, msg, metric)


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
    for fam, (name, _) in METRICS.items():
        vals = np.array([v for o in outcomes if o.case.family == fam for v in o.metric])
        if vals.size:
            lines.append(f"{fam}: {name} median {100 * np.median(vals):.2f}, p90 {100 * np.percentile(vals, 90):.2f} "
                         f"(max {100 * vals.max():.2f}, {vals.size} values)")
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
            fam_rng = np.random.default_rng([args.seed, zlib.crc32(fam.encode())])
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
