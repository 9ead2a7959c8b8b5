"""``impactctl workspace``: reachable and tossing workspaces (paper Algorithm 3, Fig. 5)."""

from __future__ import annotations

import math
from pathlib import Path

import typer

from impactctl.cli.common import QUIET, console, fail, out, print_json
from impactctl.cli.paths import check_writable
from impactctl.errors import ImpactError


def _parse_target(text: str) -> list[float]:
    parts = [p.strip() for p in text.split(",")]
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        fail(2, f"--target {text!r}: expected three numbers x,y,z [m]", hint="e.g. --target 0.8,0.2,0.0")
    if len(vals) != 3 or not all(math.isfinite(v) for v in vals):
        fail(2, f"--target {text!r}: expected three finite numbers x,y,z [m]", hint="e.g. --target 0.8,0.2,0.0")
    return vals


def workspace(
    toss: bool = typer.Option(False, "--toss", help="Compute the tossing workspace (Algorithm 3)."),
    robot: str = typer.Option("panda", "--robot", help="Built-in cell name or a cell description path."),
    z_min: float = typer.Option(-0.7, "--z-min", help="Lowest landing layer [m]."),
    z_max: float = typer.Option(0.5, "--z-max", help="Highest landing layer [m]."),
    step: float = typer.Option(0.1, "--step", help="Layer spacing [m]."),
    samples: int = typer.Option(2000, "--samples", help="Joint configurations sampled per arm."),
    velocities: int = typer.Option(16, "--velocities", help="Launch velocities sampled per configuration."),
    resolution: float = typer.Option(0.05, "--resolution", help="Landing grid cell edge [m]."),
    out_path: Path | None = typer.Option(None, "--out", help="Write the workspace to this .npz file."),
    plot: Path | None = typer.Option(None, "--plot", help="Write a PNG plot like the paper's Fig. 5."),
    target: str | None = typer.Option(None, "--target", help="x,y,z [m]: is this target tossable? (exit 0/2)"),
    seed: int = typer.Option(0, "--seed", help="Seed of the Monte Carlo samples."),
    arms_opt: str | None = typer.Option(None, "--arms", help="Two arms holding one parcel, e.g. left,right: "
                                        "their cooperative tossing workspace (needs --toss)."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object on stdout."),
    quiet: bool = QUIET,
) -> None:
    """Reachable workspace with task velocity bounds and, with --toss, the tossing workspace per layer."""
    for name, val in (("--z-min", z_min), ("--z-max", z_max), ("--step", step), ("--resolution", resolution)):
        if not math.isfinite(val):
            fail(2, f"{name} = {val} is not a finite number")
    if z_min >= z_max:
        fail(2, f"--z-min ({z_min}) must be below --z-max ({z_max})")
    if step <= 0:
        fail(2, f"--step = {step} must be > 0 [m]")
    if resolution <= 0:
        fail(2, f"--resolution = {resolution} must be > 0 [m]")
    if samples < 1 or velocities < 1:
        fail(2, f"--samples ({samples}) and --velocities ({velocities}) must be >= 1")
    if seed < 0:
        fail(2, f"--seed = {seed} must be >= 0")
    if (target is not None or out_path is not None or plot is not None or arms_opt is not None) and not toss:
        fail(2, "--target, --out, --plot and --arms need --toss", hint="add --toss")
    from impactctl.plotting import matplotlib_available

    if plot is not None and not matplotlib_available():
        fail(2, "--plot needs matplotlib", hint="pip install 'impactctl[plot]'")
    check_writable(out_path, "--out")
    check_writable(plot, "--plot")
    goal = None if target is None else _parse_target(target)

    import contextlib

    import numpy as np
    from rich.progress import Progress

    from impactctl.robot import load_robot
    from impactctl.skills import workspace as ws_mod

    cell = load_robot(robot)
    arms = list(cell.arms.values())
    pair = None if arms_opt is None else [a.strip() for a in arms_opt.split(",")]
    if pair is not None:
        unknown = [a for a in pair if a not in cell.arms]
        if len(pair) != 2 or len(set(pair)) != 2 or unknown:
            fail(2, f"--arms {arms_opt!r}: expected two different arms of {cell.name} "
                    f"({', '.join(cell.arm_names)})", hint="e.g. --arms " + ",".join(cell.arm_names[:2]))
        arms = [cell.arms[a] for a in pair]
    rng = np.random.default_rng(seed)
    if not toss:
        show = console.is_terminal and not quiet
        with console.status("sampling the reachable workspace") if show else contextlib.nullcontext():
            reach = ws_mod.reachable_workspace(arms, rng, samples, velocities)
        speeds = np.linalg.norm(reach.velocities, axis=2)
        lo, hi = reach.positions.min(axis=0), reach.positions.max(axis=0)
        summary = {"robot": cell.name, "samples": int(reach.positions.shape[0]),
                   "bounds_min": lo.tolist(), "bounds_max": hi.tolist(),
                   "max_launch_speed_m_s": float(speeds.max()), "mean_launch_speed_m_s": float(speeds.mean())}
        if as_json:
            print_json(summary)
        else:
            out(f"reachable workspace of {cell.name}: {summary['samples']} tool positions")
            out(f"  x [{lo[0]:+.3f}, {hi[0]:+.3f}]  y [{lo[1]:+.3f}, {hi[1]:+.3f}]  z [{lo[2]:+.3f}, {hi[2]:+.3f}] m")
            out(f"  launch speed: max {summary['max_launch_speed_m_s']:.2f} m/s, "
                f"mean {summary['mean_launch_speed_m_s']:.2f} m/s")
        return

    with Progress(console=console, transient=True, disable=quiet or not console.is_terminal) as bar:
        task_id = bar.add_task("tossing workspace (layers)", total=None)

        def progress(done: int, total: int) -> None:
            bar.update(task_id, completed=done, total=total)

        if pair is None:
            tw = ws_mod.tossing_workspace(arms, rng, z_min, z_max, step, samples, velocities, resolution,
                                          progress=progress)
        else:
            from impactctl.skills.cooperative_workspace import cooperative_workspace

            try:
                tw = cooperative_workspace(arms, rng, z_min, z_max, step, samples, velocities, resolution,
                                           progress=progress)
            except ImpactError as exc:
                fail(2, f"--arms {arms_opt}: {exc}")
    if out_path is not None:
        try:
            tw.save_npz(out_path)
        except OSError as exc:
            fail(2, f"--out {out_path}: cannot write: {exc}")
    if plot is not None:
        try:
            ws_mod.plot_workspace(tw, plot)
        except ImportError:
            fail(2, "--plot needs matplotlib", hint="pip install 'impactctl[plot]'")
        except OSError as exc:
            fail(2, f"--plot {plot}: cannot write: {exc}")
    layers = [{"z": c.z, "area_m2": c.area_m2, "r_min_m": c.r_min, "r_max_m": c.r_max, "cells": c.cells}
              for c in tw.coverage()]
    result: dict = {"robot": cell.name, "arms": [a.name for a in arms], "cooperative": pair is not None,
                    "launch_samples": tw.n_launches, "resolution_m": tw.resolution,
                    "layers": layers}
    inside = None
    if goal is not None:
        inside = tw.contains(goal)
        result["target"] = {"position": goal, "tossable": inside,
                            "closest": None if inside else tw.closest(goal).tolist()}
    if as_json:
        print_json(result)
    else:
        what = cell.name if pair is None else f"{' + '.join(pair)} holding one parcel"
        out(f"tossing workspace of {what}: {tw.n_launches} launch samples, {tw.resolution * 100:g} cm grid")
        out(f"{'z [m]':>7}  {'area [m^2]':>10}  {'r_min [m]':>9}  {'r_max [m]':>9}")
        for c in layers:
            out(f"{c['z']:+7.2f}  {c['area_m2']:10.3f}  {c['r_min_m']:9.3f}  {c['r_max_m']:9.3f}")
    if goal is not None and not inside:
        closest = ", ".join(f"{v:.3f}" for v in result["target"]["closest"])
        fail(2, f"target [{', '.join(f'{v:g}' for v in goal)}] is outside the tossing workspace "
                f"(closest reachable: [{closest}])")
    if goal is not None and not as_json:
        out(f"target [{', '.join(f'{v:g}' for v in goal)}] is tossable")
