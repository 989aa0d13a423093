"""The ``smallctl`` command line: global options, command registration, and error reporting.

Errors a user can cause print one line and exit with code 2; Ctrl-C exits with 130; an
internal error prints one line and exits with 1. ``--debug`` shows the traceback.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.markup import escape

from smallctl import __version__
from smallctl.commands import condense, cost, demo, envs, finetune, precompute, reference, report, rollout, sweep
from smallctl.commands import eval as eval_command
from smallctl.commands import train as train_command
from smallctl.errors import UserError
from smallctl.workspace import WORKSPACE_VARIABLE, Workspace, resolve_workspace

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


def _print_version(value: bool) -> None:
    if value:
        print(f"smallctl {__version__}")
        raise typer.Exit()


@app.callback()
def _global_options(
    ctx: typer.Context,
    workspace: Annotated[
        Path | None,
        typer.Option("--workspace", envvar=WORKSPACE_VARIABLE, help="Folder for cache/, artifacts/ and runs/ [default: ./smallctl-workspace]."),
    ] = None,
    debug: Annotated[bool, typer.Option("--debug/--no-debug", help="Show the traceback of any error.")] = False,
    version: Annotated[bool, typer.Option("--version", help="Print the version and exit.", is_eager=True, callback=_print_version)] = False,
) -> None:
    global _debug
    _debug = debug
    ctx.obj = AppState(workspace=resolve_workspace(workspace), debug=debug, console=Console())


# Registration block: one line per command, in pipeline order.
app.command("demo")(demo.demo)
app.command("envs")(envs.envs)
app.command("rollout")(rollout.rollout)
app.command("reference")(reference.reference)
app.command("condense")(condense.condense)
app.command("finetune")(finetune.finetune)
app.command("precompute")(precompute.precompute)
app.command("cost")(cost.cost)
app.command("train")(train_command.train)
app.command("eval")(eval_command.evaluate)
app.command("sweep")(sweep.sweep)
app.command("report")(report.report)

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
    except KeyboardInterrupt:
        if _debug:
            raise
        return _fail("interrupted by Ctrl-C", 130)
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
