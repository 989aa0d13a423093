"""The ``smallctl`` command line: global options, command registration, and error reporting.

Errors a user can cause print one line and exit with code 2; Ctrl-C exits with 130; an
internal error prints one line and exits with 1. ``--debug`` shows the traceback.
"""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.markup import escape

from smallctl import __version__
from smallctl.app.commands import condense, cost, demo, envs, finetune, precompute, reference, report, rollout, sweep
from smallctl.app.commands import eval as eval_command
from smallctl.app.commands import train as train_command
from smallctl.core.errors import UserError
from smallctl.core.workspace import WORKSPACE_VARIABLE, Workspace, resolve_workspace

app = typer.Typer(
    name="smallctl",
    help="Safe multi-agent RL with natural-language constraints (SMALL / LaMaSafe).",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
)


@dataclass
class AppState:
    """What every command gets through ``ctx.obj``.

    Attributes:
        workspace: The workspace folder (cache/, artifacts/, runs/, models/).
        debug: Show tracebacks for errors.
        console: Where commands print (rich).
    """

    workspace: Workspace
    debug: bool
    console: Console


_debug = False

INTERRUPTED = (
    "interrupted by Ctrl-C (what was written before is kept, nothing is half-written; rerun the command to go on)"
)
"""The one line a Ctrl-C inside a command prints (``train`` first stops at an iteration's end and says so itself)."""


class Interrupted(Exception):
    """A Ctrl-C inside a command, carried past typer, which would turn the KeyboardInterrupt
    into a silent exit code 130."""


def _interruptible(command: Callable[..., Any]) -> Callable[..., Any]:
    """``command`` with a KeyboardInterrupt re-raised as :class:`Interrupted` (same signature)."""

    @functools.wraps(command)
    def run(*args: Any, **kwargs: Any) -> Any:
        try:
            return command(*args, **kwargs)
        except KeyboardInterrupt as error:
            raise Interrupted from error

    return run


def _print_version(value: bool) -> None:
    if value:
        print(f"smallctl {__version__}")
        raise typer.Exit()


@app.callback()
def _global_options(
    ctx: typer.Context,
    workspace: Annotated[
        Path | None,
        typer.Option(
            "--workspace",
            envvar=WORKSPACE_VARIABLE,
            help="Folder for cache/, artifacts/ and runs/ [default: ./smallctl-workspace].",
        ),
    ] = None,
    debug: Annotated[bool, typer.Option("--debug/--no-debug", help="Show the traceback of any error.")] = False,
    version: Annotated[
        bool, typer.Option("--version", help="Print the version and exit.", is_eager=True, callback=_print_version)
    ] = False,
) -> None:
    global _debug
    _debug = debug
    ctx.obj = AppState(workspace=resolve_workspace(workspace), debug=debug, console=Console())


# Registration block: one entry per command, in pipeline order; each is registered wrapped so
# that a Ctrl-C inside it reaches main() (see _interruptible).
COMMANDS = (
    ("demo", demo.demo),
    ("envs", envs.envs),
    ("rollout", rollout.rollout),
    ("reference", reference.reference),
    ("condense", condense.condense),
    ("finetune", finetune.finetune),
    ("precompute", precompute.precompute),
    ("cost", cost.cost),
    ("train", train_command.train),
    ("eval", eval_command.evaluate),
    ("sweep", sweep.sweep),
    ("report", report.report),
)
for _name, _command in COMMANDS:
    app.command(_name)(_interruptible(_command))


def _fail(message: str, code: int) -> int:
    Console(stderr=True).print(f"[bold red]error:[/] {escape(message)}", highlight=False, soft_wrap=True)
    return code


def main(argv: list[str] | None = None) -> int:
    """Run the CLI and turn every failure into a one-line message and an exit code."""
    global _debug
    _debug = False
    args = sys.argv[1:] if argv is None else argv
    try:
        result = app(args=args, prog_name="smallctl", standalone_mode=False)
    except UserError as error:
        if _debug:
            raise
        return _fail(str(error), error.exit_code)
    except typer.Abort:
        return _fail("interrupted", 130)
    except (Interrupted, KeyboardInterrupt):
        if _debug:
            raise
        return _fail(INTERRUPTED, 130)
    except typer.TyperException as error:  # typer's (vendored) click usage errors: bad option, bad value
        context = getattr(error, "ctx", None)
        command = context.command_path if context is not None else "smallctl"
        return _fail(f"{error.format_message()} (see '{command} --help')", getattr(error, "exit_code", 2))
    except Exception as error:  # an internal error: a bug, not the user's doing
        if _debug:
            raise
        return _fail(f"internal error: {error.__class__.__name__}: {error} (rerun with --debug for the traceback)", 1)
    return result if isinstance(result, int) else 0


if __name__ == "__main__":
    sys.exit(main())
