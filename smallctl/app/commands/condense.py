"""``smallctl condense``: condense every constraint to its short form l_c (offline labeler or a decoder LLM)."""

from __future__ import annotations

from collections import Counter
from dataclasses import replace
from typing import Annotated

import typer
from rich.table import Table

from smallctl.app.commands.language_options import Constraints, Force, SetName, constraint_options, with_model_options
from smallctl.language.config import LanguageConfig, resolve_family
from smallctl.language.pipeline import build


@with_model_options("llm")
def condense(
    ctx: typer.Context,
    env: Annotated[
        str, typer.Option("--env", help="Env id or family (grid, goal) whose constraint sets to condense.")
    ] = "grid",
    constraints: Constraints = None,
    name: SetName = None,
    language: LanguageConfig = LanguageConfig(),
    force: Force = False,
) -> None:
    """Condense each constraint l to l_c; writes artifacts/<family>/condensed.parquet
    (a named set's: condensed@NAME.parquet)."""
    console = ctx.obj.console
    family = resolve_family(env)
    config = replace(language, **constraint_options(constraints, name))
    result = build(
        "condensed", config, ctx.obj.workspace, family=family, force=("condensed",) if force else (), console=console
    )["condensed"]
    table = result.artifact.table
    splits = table.column("split").to_pylist()
    ok = Counter(s for s, k in zip(splits, table.column("ok").to_pylist()) if k)
    match = Counter(s for s, m in zip(splits, table.column("matches_labels").to_pylist()) if m)
    summary = Table(title=f"condensed {table.num_rows} {family} constraints with {table.column('model_id')[0].as_py()}")
    for column in ("split", "constraints", "kept (ok)", "states its labels"):
        summary.add_column(column, justify="left" if column == "split" else "right")
    for split, n in Counter(splits).items():
        summary.add_row(split, str(n), str(ok[split]), str(match[split]))
    console.print(summary)
    console.print(f"wrote {result.artifact.path}" if result.computed else f"read {result.artifact.path}")
