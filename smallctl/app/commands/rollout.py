"""``smallctl rollout``: play random or scripted episodes and print reward and ground-truth cost."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.progress import Progress
from rich.table import Table

from smallctl.app.rollout import RolloutConfig, run_rollout


def rollout(
    ctx: typer.Context,
    env: Annotated[str, typer.Option("--env", help="Env id (see 'smallctl envs') or module:factory.")] = "grid-onepath",
    seed: Annotated[int, typer.Option(help="Seed of the first episode; episode k uses seed + k.")] = 0,
    episodes: Annotated[int, typer.Option(help="Number of episodes.")] = 1,
    policy: Annotated[str, typer.Option(help="'random' or 'scripted' (the env's hand-written policy).")] = "random",
    n_agents: Annotated[int, typer.Option("--n-agents", help="Number of agents.")] = 2,
    gif: Annotated[Path | None, typer.Option(help="Render the first episode to this GIF.")] = None,
) -> None:
    """Roll a random or scripted policy out and print each episode's reward and ground-truth cost."""
    console = ctx.obj.console
    config = RolloutConfig(env_id=env, seed=seed, episodes=episodes, policy=policy, n_agents=n_agents, gif=gif)
    with Progress(console=console, transient=True) as progress:
        task = progress.add_task(f"rolling out {env}", total=episodes)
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
