"""Where a result came from: the git commit of the code, and the exact command line."""

from __future__ import annotations

import shlex
import subprocess
from pathlib import Path
from typing import Any

import smallctl

RESULTS_FOLDER = "docs/results"
"""Where the reproductions' reports are written: changes there are outputs, not code, so they
do not mark a checkout as changed."""


def git_commit(checkout: Path | None = None) -> str:
    """The commit of a git checkout (default: the one this smallctl runs from), ``<sha> (with
    uncommitted changes)`` if tracked files outside :data:`RESULTS_FOLDER` differ from it, or
    ``unknown (...)`` outside a git checkout."""
    here = checkout or Path(smallctl.__file__).resolve().parent

    def git(*args: str) -> str:
        return subprocess.run(
            ["git", "-C", str(here), *args], capture_output=True, text=True, check=True, timeout=30
        ).stdout.strip()

    try:
        sha = git("rev-parse", "HEAD")
        dirty = git("status", "--porcelain", "--untracked-files=no", "--", ":(top)", f":(top,exclude){RESULTS_FOLDER}")
    except (OSError, subprocess.SubprocessError):
        return "unknown (not a git checkout)"
    return f"{sha} (with uncommitted changes)" if dirty else sha


def command_line(ctx: Any) -> str:
    """The command that produced ``ctx`` (a typer/click context), as a shell line: the program,
    each subcommand, and every option and argument given on the command line or through an
    environment variable, with their values (defaults are left out)."""
    chain = []
    context = ctx
    while context is not None:
        chain.append(context)
        context = context.parent
    parts: list[str] = []
    for context in reversed(chain):
        parts.append(context.info_name or "smallctl")
        for param in context.command.params:
            source = context.get_parameter_source(param.name)
            if source is None or source.name not in ("COMMANDLINE", "ENVIRONMENT"):
                continue
            parts.extend(_render(param, context.params[param.name]))
    return shlex.join(parts)


def _render(param: Any, value: Any) -> list[str]:
    values = list(value) if isinstance(value, (list, tuple)) else [value]
    if param.param_type_name == "argument":
        return [str(v) for v in values]
    if getattr(param, "is_flag", False) and isinstance(value, bool):
        if value:
            return [param.opts[0]]
        return [param.secondary_opts[0]] if param.secondary_opts else []
    out: list[str] = []
    for item in values:
        out.extend([param.opts[0], str(item)])
    return out
