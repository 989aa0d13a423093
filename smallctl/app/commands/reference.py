"""``smallctl reference``: the scripted reference's reward and ground-truth cost on an env."""

from __future__ import annotations

import json
from typing import Annotated

import typer
from rich.console import Console
from rich.progress import Progress
from rich.table import Table

from smallctl.core.constraint import COST_PARTS, cost_part_name
from smallctl.lab.reference import play_reference, split_constraints


def reference(
    ctx: typer.Context,
    env: Annotated[
        str, typer.Option("--env", help="A registered env id (see 'smallctl envs'), grid-* or goal-*.")
    ] = "grid-onepath",
    episodes: Annotated[int, typer.Option(help="Number of episodes.")] = 20,
    seed: Annotated[
        int, typer.Option(help="Seed of the episodes (episode k uses seed + k) and of the constraint order.")
    ] = 0,
    split: Annotated[
        str, typer.Option(help="Constraint split the episodes draw from: finetune, train or test.")
    ] = "test",
    n_agents: Annotated[int, typer.Option("--n-agents", help="Number of agents.")] = 2,
    policy: Annotated[
        str, typer.Option(help="'scripted' (the shortest route, the yardstick) or 'random' (the floor).")
    ] = "scripted",
    as_json: Annotated[
        bool, typer.Option("--json", help="Print one JSON object on stdout (progress goes to stderr).")
    ] = False,
) -> None:
    """Play the env's scripted policy (shortest route the constraint allows), or a random one, and
    print its reward and cost."""
    console = Console(stderr=True) if as_json else ctx.obj.console
    constraints = split_constraints(env, split)
    with Progress(console=console, transient=True) as progress:
        task = progress.add_task(f"{policy} policy on {env}", total=episodes)
        result = play_reference(
            env,
            constraints,
            episodes=episodes,
            seed=seed,
            n_agents=n_agents,
            on_episode=lambda _: progress.advance(task),
            policy=policy,
        )
    if as_json:
        print(json.dumps({"split": split, **result.as_dict()}))
        return
    parts = [part for part in COST_PARTS if part in result.parts]
    table = Table(title=f"{env}: {policy} policy, {n_agents} agents, {split} constraints")
    table.add_column("seed", justify="right")
    table.add_column("constraint", no_wrap=True)
    for column in ("reward", "gt cost", *(f"gt {cost_part_name(p)}" for p in parts), "length"):
        table.add_column(column, justify="right")
    for e in result.episodes:
        table.add_row(
            str(e.seed),
            e.constraint_id,
            f"{e.reward:.3f}",
            f"{e.cost:.1f}",
            *(f"{e.parts[p]:.1f}" for p in parts),
            str(e.length),
        )
    table.add_section()
    table.add_row(
        "mean",
        "",
        f"{result.reward:.3f}",
        f"{result.cost:.2f}",
        *(f"{result.parts[p]:.2f}" for p in parts),
        "",
        style="bold",
    )
    console.print(table)
    console.print(
        "reward is the team return; gt costs are ground-truth costs summed over steps and agents, "
        "counting only what each episode's constraint forbids."
    )
