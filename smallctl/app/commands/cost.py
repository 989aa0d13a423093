"""``smallctl cost``: the predicted cost of one (constraint, description) pair, for a quick check."""

from __future__ import annotations

import json
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from smallctl.app.commands.language_options import with_model_options
from smallctl.language.config import LanguageConfig, resolve_family
from smallctl.language.query import pair_cost


@with_model_options()
def cost(
    ctx: typer.Context,
    constraint: Annotated[str, typer.Argument(help="The natural-language constraint l.")],
    description: Annotated[str, typer.Argument(help="The agent's observation text, e.g. 'Agent is on a lava tile.'")],
    env: Annotated[
        str, typer.Option("--env", help="Env id or family (grid, goal): which prompts and fine-tuned models to use.")
    ] = "grid-onepath",
    language: LanguageConfig = LanguageConfig(),
    as_json: Annotated[
        bool, typer.Option("--json", help="Print one JSON object on stdout (notes go to stderr).")
    ] = False,
) -> None:
    """Print l_c, sim, p_yes, v and the predicted cost for one constraint and one description."""
    console = Console(stderr=True) if as_json else ctx.obj.console
    result = pair_cost(language, resolve_family(env), constraint, description, ctx.obj.workspace, console=console)
    if as_json:
        print(json.dumps(result.as_dict(), ensure_ascii=False))
        return
    table = Table(title=f"predicted cost ({result.variant})", show_header=False)
    table.add_column("name", style="bold")
    table.add_column("value")
    rows = [
        ("l", result.constraint),
        (
            "l_c",
            result.condensed
            + ("" if result.condensed_ok or language.no_condense else "  (condensing rejected: kept l)"),
        ),
        ("description", result.description),
        ("sim = (1+cos)/2", f"{result.sim:.4f}"),
        ("p_yes", "-" if result.p_yes is None else f"{result.p_yes:.4f}"),
        ("v", str(result.v)),
        ("cost = v * sim", f"{result.cost:.4f}"),
        ("encoder", result.encoder),
        ("condenser", result.condenser or "-"),
        ("verifier", result.verifier or "-"),
    ]
    for name, value in rows:
        table.add_row(name, value)
    console.print(table)
