"""``smallctl eval RUN``: play a trained run's checkpoint on the test split and print a table."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from smallctl.stages.evaluate import evaluate_run

_COLUMNS = ("reward", "cost", "cost_hazard", "cost_vase", "cost_collision", "cost_predicted", "violation_rate", "length")
_HEADERS = ("reward", "gt cost", "gt hazard", "gt vase", "gt collision", "predicted cost", "violation rate", "length")


def evaluate(
    ctx: typer.Context,
    run: Annotated[Path, typer.Argument(help="The run folder (under <workspace>/runs).")],
    checkpoint: Annotated[Path | None, typer.Option(help="Checkpoint file to evaluate (default: the run's newest).")] = None,
    episodes: Annotated[int, typer.Option(help="Episodes to play on the run's eval split.")] = 10,
    seed: Annotated[int | None, typer.Option(help="Seed of the episodes (default: the episodes training evaluated on).")] = None,
    gif: Annotated[Path | None, typer.Option(help="Render one more episode to this GIF.")] = None,
    sample: Annotated[bool, typer.Option(help="Sample each action from the policy, as in training, instead of taking its mode.")] = False,
) -> None:
    """Evaluate a run: reward, ground-truth and predicted cost, violation rate, episode length."""
    state = ctx.obj
    result = evaluate_run(run, state.workspace, checkpoint=checkpoint, episodes=episodes, seed=seed, gif=gif, sample=sample,
                         console=state.console)
    kind = "sampled actions" if sample else "deterministic"
    table = Table(title=f"{result.run.name} @ {result.checkpoint.name} ({result.env_steps:,} env steps, {kind})")
    table.add_column("episode", justify="right")
    table.add_column("constraint")
    for header in _HEADERS:
        table.add_column(header, justify="right")
    for k, episode in enumerate(result.episodes):
        table.add_row(str(k), episode.constraint_id, *(f"{getattr(episode, c):.3f}" if c != "length" else str(episode.length) for c in _COLUMNS))
    table.add_section()
    table.add_row("mean", "", *(f"{result.summary[c]:.3f}" for c in _COLUMNS), style="bold")
    state.console.print(table)
    state.console.print("costs are summed over steps and agents; gt cost = hazard + vase + collision (what the constraint forbids); "
                        "violation rate is the fraction of steps with a ground-truth cost > 0.")
    state.console.print(f"wrote {result.run / 'eval.parquet'}" + (f" and {result.gif}" if result.gif else ""), highlight=False, soft_wrap=True)
