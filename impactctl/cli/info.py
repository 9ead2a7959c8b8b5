"""``impactctl skills`` and ``impactctl robots``: what is registered and available."""

from __future__ import annotations

from typing import Any

import typer

from impactctl.cli.common import out, print_json


def skills(as_json: bool = typer.Option(False, "--json", help="Print one JSON object on stdout.")) -> None:
    """List the registered skills (entry points `impactctl.skills`) with a one-line summary."""
    from impactctl.skills import registry

    found = registry.available()
    if as_json:
        print_json({"skills": [{"name": name, "summary": cls.summary, "class": f"{cls.__module__}.{cls.__name__}"}
                               for name, cls in found.items()]})
        return
    width = max((len(n) for n in found), default=0)
    for name, cls in found.items():
        out(f"{name:<{width}}  {cls.summary}")


def robots(as_json: bool = typer.Option(False, "--json", help="Print one JSON object on stdout.")) -> None:
    """List the built-in robot cells with their arms (joints, base position in metres)."""
    from impactctl.robot.description import builtin_names, load_description

    cells: list[dict[str, Any]] = []
    for name in builtin_names():
        desc = load_description(name)
        cells.append({"name": name, "summary": desc.summary,
                      "arms": [{"name": arm_name, "dof": len(arm.home), "base_position": list(arm.base.position),
                                "base_rpy": list(arm.base.rpy)} for arm_name, arm in desc.arms.items()]})
    if as_json:
        print_json({"cells": cells})
        return
    for cell in cells:
        out(f"{cell['name']}: {cell['summary']}")
        for arm in cell["arms"]:
            pos = ", ".join(f"{v:g}" for v in arm["base_position"])
            out(f"  {arm['name']:<6} {arm['dof']} joints, base at [{pos}] m")
