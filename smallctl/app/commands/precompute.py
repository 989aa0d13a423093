"""``smallctl precompute``: the env's whole cost table ĉ[constraint, description id], and its accuracy.

``--constraints FILE`` scores a user's own constraints as a named set (the file's stem, or
``--name``), whose tables go beside the shipped set's (:mod:`smallctl.language.stages.named_sets`).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Annotated

import typer

from smallctl.app.commands.language_options import (
    MODEL_OPTIONS,
    Constraints,
    Force,
    SetName,
    constraint_options,
    print_scores,
    print_timings,
    with_model_options,
)
from smallctl.language.config import LanguageConfig
from smallctl.language.pipeline import build


@with_model_options(*MODEL_OPTIONS, "no_descriptor", "raw_text_episodes", "raw_texts_per_description", "seed")
def precompute(
    ctx: typer.Context,
    env: Annotated[str, typer.Option("--env", help="Env id (see 'smallctl envs').")] = "grid-onepath",
    constraints: Constraints = None,
    name: SetName = None,
    language: LanguageConfig = LanguageConfig(),
    force: Force = False,
) -> None:
    """Cost every constraint against every description of the env; writes artifacts/<env>/<variant>/."""
    console = ctx.obj.console
    config = replace(language, **constraint_options(constraints, name))
    results = build(
        "cost_table",
        config,
        ctx.obj.workspace,
        env_id=env,
        force=("embeddings", "cost_table") if force else (),
        console=console,
    )
    result = results["cost_table"]
    made = result.artifact
    table = made.cost_table.table
    groups = {
        "all": made.scores(None),
        "split": made.scores("split"),
        "source": made.scores("source"),
        "style": made.scores("style"),
    }
    if any(groups.values()):
        observed = len(made.observed())
        note = "" if observed == made.descriptions.table.num_rows else f", {observed} description ids observed"
        print_scores(console, groups, f"{env}/{made.variant}: cost > 0 vs ground truth ({table.num_rows} pairs{note})")
    else:
        console.print(f"no ground-truth labels for {env}'s descriptions: accuracy not measured")
    print_timings(console, made.seconds, "precompute steps")
    if result.computed:
        console.print(
            f"model calls: {made.decoder_calls} yes/no pairs, {results['embeddings'].artifact.encoder_calls} texts "
            "embedded (the rest from the memo cache)"
        )
    console.print(
        f"{'wrote' if result.computed else 'read'} "
        f"{made.cost_table.path.parent}/{{descriptions,constraints,cost_table}}.parquet"
    )
