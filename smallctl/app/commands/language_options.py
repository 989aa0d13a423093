"""Options shared by the language commands (condense, finetune, precompute, cost), and their printing helpers."""

from __future__ import annotations

import functools
import inspect
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from smallctl.core.cost_model import DetectionScores
from smallctl.core.errors import ConfigError
from smallctl.language.config import LanguageConfig, check_set_name

Constraints = Annotated[
    list[Path] | None,
    typer.Option(
        "--constraints", help="Constraint JSONL file (repeat for several); default: the env family's shipped sets."
    ),
]
SetName = Annotated[
    str | None,
    typer.Option(
        "--name",
        help="With --constraints: the name of your constraint set, whose tables go beside the shipped set's (default: "
        "the first file's stem).",
    ),
]
Encoder = Annotated[
    str,
    typer.Option(
        "--encoder", help="Base sentence encoder: 'default' (all-MiniLM-L6-v2) or a sentence-transformers folder."
    ),
]
LLM = Annotated[
    str,
    typer.Option(
        "--llm",
        help="Yes/No model: offline (the trained cross-encoders), or a zero-shot decoder: smollm2, hf:PATH or "
        "openai:BASE_URL\\[#MODEL].",
    ),
]
Force = Annotated[bool, typer.Option("--force", help="Recompute even if the output is up to date.")]
Seed = Annotated[int, typer.Option("--seed", help="Seed of every sampling step.")]
NoFinetune = Annotated[
    bool, typer.Option("--no-finetune", help="Ablation: the base encoder instead of the fine-tuned one.")
]
NoCondense = Annotated[bool, typer.Option("--no-condense", help="Ablation: embed and verify the raw constraint text.")]
NoVerify = Annotated[bool, typer.Option("--no-verify", help="Ablation: v = 1 (no Yes/No query), so cost = sim.")]

_MODEL_OPTIONS = {
    "encoder": Encoder,
    "llm": LLM,
    "no_finetune": NoFinetune,
    "no_condense": NoCondense,
    "no_verify": NoVerify,
}
"""The options :func:`with_model_options` can add: the models of the chain and the ablations of the cost table."""


def with_model_options(*names: str) -> Callable[[Callable[..., None]], Callable[..., None]]:
    """A decorator giving a typer command the model options ``names`` (default: all five of
    --encoder, --llm, --no-finetune, --no-condense, --no-verify).

    The command declares a parameter ``language: LanguageConfig`` where the options go (in
    ``--help`` too); it receives a :class:`LanguageConfig` with those fields set from the
    command line and every other field at its default. Option defaults are LanguageConfig's.

    Raises:
        ValueError: for a name that is not a model option.
    """
    unknown = set(names) - set(_MODEL_OPTIONS)
    if unknown:
        raise ValueError(f"not model options: {sorted(unknown)}; known: {sorted(_MODEL_OPTIONS)}")
    chosen = {name: _MODEL_OPTIONS[name] for name in names} if names else dict(_MODEL_OPTIONS)

    def decorate(command: Callable[..., None]) -> Callable[..., None]:
        signature = inspect.signature(command, eval_str=True)
        if "language" not in signature.parameters:
            raise TypeError(f"{command.__name__} has no 'language' parameter to put the model options in")
        defaults = LanguageConfig()
        options = [
            inspect.Parameter(
                name, inspect.Parameter.POSITIONAL_OR_KEYWORD, default=getattr(defaults, name), annotation=option
            )
            for name, option in chosen.items()
        ]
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
