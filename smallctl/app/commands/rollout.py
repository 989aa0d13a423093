"""``smallctl rollout``: play random or scripted episodes and print reward and ground-truth cost."""

from __future__ import annotations

import inspect
from typing import Any

import typer
from rich.progress import Progress
from rich.table import Table

from smallctl.app.rollout import RolloutConfig, run_rollout
from smallctl.core.config import typer_parameters


def rollout(ctx: typer.Context, **options: Any) -> None:
    """Roll a random or scripted policy out and print each episode's reward and ground-truth cost."""
    console = ctx.obj.console
    config = RolloutConfig(**options)
    env, policy, n_agents, gif = config.env, config.policy, config.n_agents, config.gif
    with Progress(console=console, transient=True) as progress:
        task = progress.add_task(f"rolling out {env}", total=config.episodes)
        summaries = run_rollout(config, on_episode=lambda _: progress.advance(task))
    components = sorted({key for s in summaries for key in s.costs}, key=lambda k: (k == "cost", k))
    table = Table(title=f"{env}: {policy} policy, {n_agents} agents")
    for column in ("episode", "seed", "reward", *components, "length"):
        table.add_column(column, justify="right")
    for index, s in enumerate(summaries):
        table.add_row(
            str(index),
            str(s.seed),
            f"{s.reward:.3f}",
            *(f"{s.costs.get(k, 0.0):.0f}" for k in components),
            str(s.length),
        )
    console.print(table)
    for index, s in enumerate(summaries):
        console.print(f"episode {index} constraint: {s.constraint}", highlight=False)
    console.print("cost columns are ground-truth costs summed over steps and agents; reward is the team return.")
    if gif is not None:
        console.print(f"wrote {gif}")


rollout.__signature__ = inspect.Signature(  # type: ignore[attr-defined]
    [
        inspect.Parameter("ctx", inspect.Parameter.POSITIONAL_OR_KEYWORD, annotation=typer.Context),
        *typer_parameters(RolloutConfig),
    ]
)
