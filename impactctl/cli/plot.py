"""``impactctl plot LOG.mcap --out DIR``: PNG plots of a run from its MCAP log alone (see ``impactctl.plotting``)."""

from __future__ import annotations

from pathlib import Path

import typer

from impactctl.cli.common import fail, out
from impactctl.cli.paths import check_output_dir


def plot(log: Path = typer.Argument(..., help="MCAP log written by `impactctl run --log`."),
         out_dir: Path = typer.Option(..., "--out", help="Output directory for the PNG files (created if missing).")
         ) -> None:
    """Plot joints against their limits (planned vs simulated), tool speed [m/s], tracking error and toss landings."""
    from impactctl.plotting import matplotlib_available

    if not matplotlib_available():
        fail(2, "impactctl plot needs matplotlib", hint="pip install 'impactctl[plot]'")
    if not log.is_file():
        fail(2, f"{log}: no such file", hint="pass a log written by `impactctl run --log run.mcap`")
    check_output_dir(out_dir)

    from impactctl.plotting import plot_run
    from impactctl.recording.reading import read_log

    run_log = read_log(log)
    out_dir.mkdir(parents=True, exist_ok=True)
    for path in plot_run(run_log, out_dir):
        out(str(path))
