"""The ``impactctl`` Typer app and the ONE place that maps exceptions to exit codes.

Exit codes (the CLI contract, README "Commands"): 0 success; 1 planning failed, or the run finished but a
step failed (or an internal error); 2 bad input (file, arguments, infeasible request, an output path that
cannot be written — checked before any work); 130 interrupted. Never a traceback, unless the environment
variable ``IMPACTCTL_DEBUG=1`` is set.

Adding a command is one line in :data:`COMMANDS`: ``(name, module, function)``; the module holds a thin
Typer command function (arguments as ``typer.Argument``/``typer.Option`` defaults).
"""

from __future__ import annotations

import importlib
import os
import sys
import traceback
from collections.abc import Sequence

import typer

from impactctl import __version__
from impactctl.errors import ImpactError, TaskFileError

#: (command name, module, function): the registered commands, in help order.
COMMANDS: tuple[tuple[str, str, str], ...] = (
    ("validate", "impactctl.cli.validate", "validate"),
    ("plan", "impactctl.cli.plan", "plan"),
    ("run", "impactctl.cli.run", "run"),
    ("sweep", "impactctl.cli.sweep", "sweep"),
    ("workspace", "impactctl.cli.workspace", "workspace"),
    ("export", "impactctl.cli.export", "export"),
    ("plot", "impactctl.cli.plot", "plot"),
    ("layout", "impactctl.cli.layout", "layout"),
    ("skills", "impactctl.cli.info", "skills"),
    ("robots", "impactctl.cli.info", "robots"),
)

PROG = "impactctl"


def _version(value: bool) -> None:
    if value:
        sys.stdout.write(f"{PROG} {__version__}\n")
        raise typer.Exit(0)


def build_app() -> typer.Typer:
    """The Typer app with every command of :data:`COMMANDS` registered."""
    app = typer.Typer(name=PROG, add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                      rich_markup_mode=None,  # help texts are plain: "[m]" is a unit, not rich markup
                      help="Plan and execute impact-driven logistics tasks (toss, grab, box) for Franka Panda arms.")

    @app.callback()
    def _root(version: bool = typer.Option(False, "--version", callback=_version, is_eager=True,
                                           help="Print the version and exit.")) -> None:
        """Plan and execute impact-driven logistics tasks (toss, grab, box) for Franka Panda arms."""

    for name, module, func in COMMANDS:
        app.command(name)(getattr(importlib.import_module(module), func))
    return app


def _error(err: ImpactError) -> None:
    if isinstance(err, TaskFileError):
        for loc in err.errors:
            sys.stderr.write(f"{loc}\n")
        n = len(err.errors)
        sys.stderr.write(f"error: invalid task file ({n} problem{'s' if n != 1 else ''})\n")
    else:
        sys.stderr.write(f"error: {err.message}\n")
    if err.hint:
        sys.stderr.write(f"hint: {err.hint}\n")


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI with ``argv`` (default: ``sys.argv[1:]``); returns the exit code."""
    debug = os.environ.get("IMPACTCTL_DEBUG") == "1"
    try:
        command = typer.main.get_command(build_app())
        rv = command.main(args=list(sys.argv[1:] if argv is None else argv), prog_name=PROG,
                          standalone_mode=False)
        return rv if isinstance(rv, int) and not isinstance(rv, bool) else 0
    except ImpactError as err:
        if debug:
            traceback.print_exc()
        _error(err)
        return int(err.exit_code)
    except typer.Abort:
        sys.stderr.write("error: aborted\n")
        return 130
    except KeyboardInterrupt:
        sys.stderr.write("error: interrupted\n")
        return 130
    except typer.TyperException as err:  # click usage errors (bad option, missing argument): exit 2
        show = getattr(err, "show", None)
        if callable(show):
            show(file=sys.stderr)
        else:
            sys.stderr.write(f"error: {err.format_message()}\n")
        return int(getattr(err, "exit_code", 2))
    except SystemExit as exc:  # e.g. a broken stdout pipe inside click
        code = exc.code
        return code if isinstance(code, int) else (0 if code is None else 1)
    except BrokenPipeError:
        return 1
    except Exception as exc:  # noqa: BLE001 — the one catch-all: no traceback for users
        if debug:
            traceback.print_exc()
        first = (str(exc).strip().splitlines() or [""])[0]
        sys.stderr.write(f"internal error: {type(exc).__name__}: {first}\n")
        if not debug:
            sys.stderr.write("hint: set IMPACTCTL_DEBUG=1 for a traceback, and report it\n")
        return 1
