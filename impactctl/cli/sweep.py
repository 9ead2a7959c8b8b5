"""``impactctl sweep FILE --samples N ...``: plan once, simulate N perturbed executions, success rates."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from impactctl.cli.common import console, fail, print_json, table_console
from impactctl.cli.paths import check_writable


def sweep(file: Path = typer.Argument(..., help="Task file (YAML)."),
          samples: int = typer.Option(..., "--samples", min=1, help="Number of Monte Carlo samples N."),
          seed: int | None = typer.Option(None, "--seed", min=0,
                                          help="Planning and sampling seed (default: planner.seed)."),
          workers: int = typer.Option(1, "--workers", min=1, help="Worker processes (or Ray actors)."),
          executor: str = typer.Option("local", "--executor", help="local (process pool) or ray."),
          address: str | None = typer.Option(None, "--address", help="Address of an existing Ray cluster."),
          release_jitter_s: float = typer.Option(0.0, "--release-jitter-s", min=0.0,
                                                 help="Std of the release-time error, in s."),
          mass_rel: float = typer.Option(0.0, "--mass-rel", min=0.0, help="Relative std of object mass and inertia."),
          friction_rel: float = typer.Option(0.0, "--friction-rel", min=0.0, help="Relative std of friction."),
          restitution_rel: float = typer.Option(0.0, "--restitution-rel", min=0.0,
                                                help="Relative std of restitution."),
          out: Path | None = typer.Option(None, "--out", help="Write the sweep result (JSON)."),
          plot: Path | None = typer.Option(None, "--plot", help="Write the landing scatter (PNG)."),
          as_json: bool = typer.Option(False, "--json", help="Print the result as one JSON object.")) -> None:
    """Monte Carlo sweep: the plan is computed once; each sample executes it in a perturbed world."""
    from impactctl.atomic import atomic_write_text
    from impactctl.pipeline import plan_file
    from impactctl.plotting import matplotlib_available
    from impactctl.sweep import Perturbation, run_sweep
    from impactctl.sweep.executors import check_reachable, require_ray

    if executor not in ("local", "ray"):
        fail(2, f"--executor {executor!r}: unknown executor", hint="use local or ray")
    if address is not None and executor != "ray":
        fail(2, "--address applies to --executor ray only", hint="add --executor ray")
    if executor == "ray":
        require_ray()
        if address is not None:
            check_reachable(address)
    if plot is not None and not matplotlib_available():
        fail(2, "--plot needs matplotlib, which is not installed", hint="pip install 'impactctl[plot]'")
    check_writable(out, "--out")
    check_writable(plot, "--plot")
    perturbation = Perturbation(release_jitter_s, mass_rel, friction_rel, restitution_rel)
    planned = plan_file(file, seed)

    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(TextColumn("sweep"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), console=console,
                  transient=True, disable=not console.is_terminal) as bar:
        job = bar.add_task("", total=samples)
        result = run_sweep(file, samples=samples, perturbation=perturbation, executor=executor,  # type: ignore[arg-type]
                           workers=workers, address=address, planned=planned,
                           progress=lambda done, total: bar.update(job, completed=done))
    document = result.to_dict()
    if out is not None:
        atomic_write_text(out, json.dumps(document, indent=2, allow_nan=False))
    if plot is not None:
        from impactctl.sweep.plot import plot_sweep

        plot_sweep(result, planned.task, plot)
    if as_json:
        print_json(document)
        return
    _table(document)


def _check(check: dict | None) -> str:
    """The dispersion check's cell: measured / predicted horizontal std and pass or fail (±30 %)."""
    if check is None:
        return "—"
    return f"{check['ratio']:.2f}x {'pass' if check['pass'] else 'FAIL'}"


def _table(document: dict) -> None:
    from rich.markup import escape
    from rich.table import Table

    from impactctl.skills.lifecycle import fmt

    table = Table(title=escape(f"sweep: {document['task_file']} — {document['samples']} samples, "
                               f"seed {document['seed']}"))
    for column in ("#", "skill", "success", "95 % CI", "landing offset mean [m]", "landing std [m]",
                   "predicted std [m]", "std check", "p95 radius [m]", "rates"):
        table.add_column(escape(column))
    for step in document["steps"]:
        rates = ", ".join(f"{k[:-5]} {v:.2f}" for k, v in step.items() if k.endswith("_rate"))
        table.add_row(str(step["index"]), escape(step["skill"]), f"{100 * step['success_probability']:.1f} %",
                      f"[{100 * step['success_ci95'][0]:.1f}, {100 * step['success_ci95'][1]:.1f}] %",
                      fmt(step.get("landing_offset_mean_m")), fmt(step.get("landing_std_m")),
                      fmt(step.get("predicted_landing_std_m")), _check(step.get("landing_std_check")),
                      fmt(step.get("landing_p95_radius_m")), escape(rates or "—"))
    table_console.print(table)
    errors = document["sample_errors"]
    table_console.print(f"{len(errors)} sample(s) stopped with an error" if errors else "no sample stopped early")
