"""Every command's --help shows its options' units: "[m]" is text, not rich markup."""

from __future__ import annotations

import re

import pytest
import typer

from impactctl.cli.app import COMMANDS, build_app, main

UNIT = re.compile(r"\[[^\]]+\]")


def _commands():
    return typer.main.get_command(build_app()).commands


@pytest.mark.parametrize("name", [c[0] for c in COMMANDS])
def test_help_shows_every_bracketed_unit(name, capsys):
    command = _commands()[name]
    assert main([name, "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    texts = [command.help or ""] + [getattr(p, "help", None) or "" for p in command.params]
    for unit in {u for t in texts for u in UNIT.findall(t)}:
        assert unit in text, f"{name} --help lost {unit}"


@pytest.mark.parametrize(("name", "shown"), [("workspace", ["Lowest landing layer [m].", "Layer spacing [m].",
                                                              "x,y,z [m]"]),
                                             ("layout", ["[rad/s]"]), ("plot", ["[m/s]"])])
def test_units_the_issue_named_are_shown(name, shown, capsys):
    assert main([name, "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert all(s in text for s in shown), text
