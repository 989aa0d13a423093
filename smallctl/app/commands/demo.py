"""``smallctl demo``: the main job — the whole pipeline on the embedded defaults, one table at the end."""

from __future__ import annotations

import inspect
from typing import Any

import typer
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from smallctl.app.commands.train import StopOnInterrupt, parse_count
from smallctl.app.demo import DemoConfig, DemoResult, run_demo
from smallctl.core.config import typer_parameters
from smallctl.core.errors import UserError
from smallctl.rl.applicable import HEADERS, episode_metrics


def _comparison(result: DemoResult) -> Table:
    """The algorithms' test-split means side by side, in every column that applies to one of
    them; "-" where a column does not apply to an algorithm (ĉ to the baselines)."""
    table = Table(title="test-split evaluation (means over episodes; costs summed over steps and agents)")
    table.add_column("algo", style="bold")
    table.add_column("env steps", justify="right")
    applies = {algo: episode_metrics(evaluation.config.env, algo) for algo, evaluation in result.evaluations.items()}
    columns = [key for key in HEADERS if any(key in keys for keys in applies.values())]
    for key in columns:
        table.add_column(HEADERS[key], justify="right")
    for algo, evaluation in result.evaluations.items():
        table.add_row(
            algo,
            f"{evaluation.env_steps:,}",
            *(f"{evaluation.summary[key]:.3f}" if key in applies[algo] else "-" for key in columns),
        )
    return table


def _timings(result: DemoResult) -> Table:
    table = Table(title="steps")
    table.add_column("step")
    table.add_column("seconds", justify="right")
    for name, seconds in result.seconds.items():
        table.add_row(name, f"{seconds:.1f}")
    return table


OPTIONS = ("env", "steps", "seed")
"""The DemoConfig fields ``smallctl demo`` takes as options (the others keep their defaults)."""


def demo(ctx: typer.Context, **options: Any) -> None:
    """Run condense → finetune → precompute → train mappo and small-mappo → eval, and compare them."""
    state = ctx.obj
    config = DemoConfig(**options)
    progress = Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        TextColumn("{task.completed:,.0f}/{task.total:,.0f} steps"),
        TextColumn("{task.fields[sps]} steps/s"),
        TimeElapsedColumn(),
        console=state.console,
        transient=True,
    )
    tasks: dict[str, Any] = {}

    def on_iteration(algo: str, row: dict[str, Any]) -> None:
        if algo not in tasks:
            tasks[algo] = progress.add_task(f"train {algo}", total=config.steps, sps="-")
        progress.update(tasks[algo], completed=row["env_steps"], sps=f"{row['steps_per_second']:,.0f}")

    with StopOnInterrupt() as stop, progress:
        result = run_demo(config, state.workspace, console=state.console, on_iteration=on_iteration, should_stop=stop)
    if stop.requested:
        raise UserError(
            "demo interrupted by Ctrl-C; the last run wrote a checkpoint",
            "rerun 'smallctl demo' (finished stages are skipped) or resume the run with 'smallctl train --resume RUN'",
        )
    state.console.print(_timings(result))
    f1 = ", ".join(f"{split} F1 {scores.f1:.3f}" for split, scores in result.detection.items())
    state.console.print(f"cost model (ĉ > 0 vs ground truth): {f1}")
    state.console.print(_comparison(result))


demo.__signature__ = inspect.Signature(  # type: ignore[attr-defined]
    [
        inspect.Parameter("ctx", inspect.Parameter.POSITIONAL_OR_KEYWORD, annotation=typer.Context),
        *typer_parameters(DemoConfig, OPTIONS, parsers={"steps": parse_count}),
    ]
)
