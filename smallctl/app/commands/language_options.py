"""Options shared by the language commands (condense, finetune, precompute, cost), and their printing helpers."""

from __future__ import annotations

import functools
import inspect
from collections.abc import Callable, Mapping
from dataclasses import fields
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from smallctl.core.config import flag, help_of, typer_parameters
from smallctl.core.cost_model import DetectionScores
from smallctl.core.errors import ConfigError
from smallctl.language.config import LanguageConfig, check_set_name

Constraints = Annotated[list[Path] | None, typer.Option("--constraints", help=help_of(LanguageConfig, "constraints"))]
SetName = Annotated[str | None, typer.Option("--name", help=help_of(LanguageConfig, "constraint_set"))]
Force = Annotated[bool, typer.Option("--force", help="Recompute even if the output is up to date.")]

MODEL_OPTIONS = ("encoder", "llm", "no_finetune", "no_condense", "no_verify")
"""The models of the chain and the ablations of the cost table: :func:`with_model_options`'s default."""

_OPTIONS = frozenset(f.name for f in fields(LanguageConfig)) - {"constraints", "constraint_set"}
"""The LanguageConfig fields a command may take as options (files and set names have their own)."""

_ABLATION_FLAGS = frozenset(name for name in _OPTIONS if name.startswith("no_"))
"""Fields spelled as one flag, ``--no-verify``, never ``--no-no-verify``."""


def with_model_options(*names: str) -> Callable[[Callable[..., None]], Callable[..., None]]:
    """A decorator giving a typer command the LanguageConfig options ``names`` (default:
    :data:`MODEL_OPTIONS`), each built from its field's default and help.

    The command declares a parameter ``language: LanguageConfig`` where the options go (in
    ``--help`` too); it receives a :class:`LanguageConfig` with those fields set from the
    command line and every other field at its default.

    Raises:
        ValueError: for a name that is not a LanguageConfig option.
    """
    unknown = set(names) - _OPTIONS
    if unknown:
        raise ValueError(f"not model options: {sorted(unknown)}; known: {sorted(_OPTIONS)}")
    chosen = names or MODEL_OPTIONS
    flags = {
        name: (Annotated[bool, typer.Option(flag(name), help=help_of(LanguageConfig, name))], False)
        for name in chosen
        if name in _ABLATION_FLAGS
    }

    def decorate(command: Callable[..., None]) -> Callable[..., None]:
        signature = inspect.signature(command, eval_str=True)
        if "language" not in signature.parameters:
            raise TypeError(f"{command.__name__} has no 'language' parameter to put the model options in")
        options = typer_parameters(LanguageConfig, chosen, kind=inspect.Parameter.POSITIONAL_OR_KEYWORD, options=flags)
        parameters = [
            added for p in signature.parameters.values() for added in (options if p.name == "language" else [p])
        ]

        @functools.wraps(command)
        def with_options(*args: object, **kwargs: object) -> None:
            language = LanguageConfig(**{name: kwargs.pop(name) for name in chosen})
            command(*args, language=language, **kwargs)

        with_options.__signature__ = signature.replace(parameters=parameters)  # type: ignore[attr-defined]
        with_options.__annotations__ = {p.name: p.annotation for p in parameters} | {"return": None}
        return with_options

    return decorate


def constraint_paths(paths: list[Path] | None) -> tuple[Path, ...] | None:
    """The ``--constraints`` values as a tuple, or None when none were given."""
    return tuple(paths) if paths else None


def constraint_options(paths: list[Path] | None, name: str | None) -> dict[str, object]:
    """The LanguageConfig fields of ``--constraints`` and ``--name``: the files and their set's
    name (``--name`` needs ``--constraints``: a ConfigError otherwise)."""
    if name is not None and not paths:
        raise ConfigError(
            "--name names the set of your --constraints files, and none were given",
            "pass --constraints FILE with it; to use a stored set, pass --constraint-set NAME to train, eval or sweep",
        )
    return {
        "constraints": constraint_paths(paths),
        "constraint_set": check_set_name(name) if name is not None else None,
    }


def print_timings(console: Console, seconds: Mapping[str, float], title: str) -> None:
    """A two-column table of per-step wall-clock seconds, with their total."""
    table = Table(title=title)
    table.add_column("step")
    table.add_column("seconds", justify="right")
    for name, value in seconds.items():
        table.add_row(name, f"{value:.1f}")
    table.add_row("[bold]total[/]", f"[bold]{sum(seconds.values()):.1f}[/]")
    console.print(table)


def print_scores(console: Console, groups: Mapping[str, Mapping[str, DetectionScores]], title: str) -> None:
    """Precision/recall/F1 of ĉ > 0 per group (e.g. {"split": {...}, "source": {...}})."""
    table = Table(title=title)
    for column in ("by", "group", "pairs", "violations", "precision", "recall", "F1", "balanced acc."):
        table.add_column(column, justify="left" if column in ("by", "group") else "right")
    for by, scores in groups.items():
        for name, s in scores.items():
            table.add_row(
                by,
                name,
                str(s.pairs),
                str(s.violations),
                f"{s.precision:.3f}",
                f"{s.recall:.3f}",
                f"{s.f1:.3f}",
                f"{s.balanced_accuracy:.3f}",
            )
    console.print(table)
