"""``smallctl eval RUN``: play a trained run's checkpoint on the test split and print a table."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from smallctl.rl.applicable import HEADERS, episode_metrics, total_cost_note
from smallctl.runs.evaluate import evaluate_run


def evaluate(
    ctx: typer.Context,
    run: Annotated[Path, typer.Argument(help="The run folder (under <workspace>/runs).")],
    checkpoint: Annotated[
        Path | None, typer.Option(help="Checkpoint file to evaluate (default: the run's newest).")
    ] = None,
    episodes: Annotated[int, typer.Option(help="Episodes to play on the run's eval split.")] = 10,
    seed: Annotated[
        int | None, typer.Option(help="Seed of the episodes (default: the episodes training evaluated on).")
    ] = None,
    gif: Annotated[Path | None, typer.Option(help="Render one more episode to this GIF.")] = None,
    sample: Annotated[
        bool, typer.Option(help="Sample each action from the policy, as in training, instead of taking its mode.")
    ] = False,
    constraint_set: Annotated[
        str | None,
        typer.Option(
            "--constraint-set",
            metavar="NAME",
            help="Play the constraints of your named set (scored with 'smallctl precompute --constraints FILE --name "
            "NAME') instead of the run's own.",
        ),
    ] = None,
    split: Annotated[
        str | None, typer.Option(help="Play this split's constraints (default: the run's eval split, test).")
    ] = None,
) -> None:
    """Evaluate a run: reward, ground-truth and predicted cost, violation rate, episode length."""
    state = ctx.obj
    result = evaluate_run(
        run,
        state.workspace,
        checkpoint=checkpoint,
        episodes=episodes,
        seed=seed,
        gif=gif,
        sample=sample,
        console=state.console,
        constraint_set=constraint_set,
        split=split,
    )
    kind = "sampled actions" if sample else "deterministic"
    played = "" if constraint_set is None else f", constraint set {constraint_set}"
    table = Table(
        title=f"{result.run.name} @ {result.checkpoint.name} ({result.env_steps:,} env steps, {kind}{played})"
    )
    table.add_column("episode", justify="right")
    table.add_column("constraint")
    columns = episode_metrics(result.config.env, result.config.algo)
    for key in columns:
        table.add_column(HEADERS[key], justify="right")
    for k, episode in enumerate(result.episodes):
        table.add_row(
            str(k),
            episode.constraint_id,
            *(f"{getattr(episode, c):.3f}" if c != "length" else str(episode.length) for c in columns),
        )
    table.add_section()
    table.add_row("mean", "", *(f"{result.summary[c]:.3f}" for c in columns), style="bold")
    state.console.print(table)
    parts = total_cost_note(result.config.env)
    state.console.print(
        f"costs are summed over steps and agents{'; ' + parts if parts else ''} (what the constraint forbids); "
        "violation rate is the fraction of steps with a ground-truth cost > 0."
    )
    state.console.print(
        f"wrote {result.run / 'eval.parquet'}" + (f" and {result.gif}" if result.gif else ""),
        highlight=False,
        soft_wrap=True,
    )
