"""``smallctl finetune``: triplet fine-tuning of the encoder and adaptation of the offline decoder."""

from __future__ import annotations

from dataclasses import replace
from typing import Annotated

import typer
from rich.progress import Progress
from rich.table import Table

from smallctl.commands.language_options import Constraints, Force, Seed, constraint_paths, print_timings, with_model_options
from smallctl.stages.finetune import finetune as run_finetune
from smallctl.stages.language_config import LanguageConfig, resolve_family

_DEFAULTS = LanguageConfig()


@with_model_options("encoder", "llm", "adapt")
def finetune(
    ctx: typer.Context,
    env: Annotated[str, typer.Option("--env", help="Env id or family (grid, goal) whose finetune split to train on.")] = "grid",
    constraints: Constraints = None,
    language: LanguageConfig = _DEFAULTS,
    margin: Annotated[float, typer.Option(help="Triplet-loss margin on the cosine distance.")] = _DEFAULTS.margin,
    rounds: Annotated[int, typer.Option(help="Fine-tuning rounds (one optimiser step each).")] = _DEFAULTS.rounds,
    triplets_per_round: Annotated[int, typer.Option("--triplets-per-round", help="Triplets sampled per round.")] = _DEFAULTS.triplets_per_round,
    learning_rate: Annotated[float, typer.Option("--learning-rate", help="AdamW learning rate of the encoder.")] = _DEFAULTS.learning_rate,
    eval_triplets: Annotated[int, typer.Option("--eval-triplets", help="Test triplets for triplet accuracy (0 skips).")] = _DEFAULTS.eval_triplets,
    eval_pairs: Annotated[int, typer.Option("--eval-pairs", help="Test pairs for Yes/No accuracy (0 skips).")] = _DEFAULTS.eval_pairs,
    eval_constraints: Annotated[int, typer.Option("--eval-constraints", help="Test constraints those pairs are drawn from.")] = _DEFAULTS.eval_constraints,
    seed: Seed = _DEFAULTS.seed,
    force: Force = False,
) -> None:
    """Fine-tune the encoder on finetune-split triplets and adapt the offline decoder; report test accuracy before and after."""
    console = ctx.obj.console
    family = resolve_family(env)
    config = replace(
        language, constraints=constraint_paths(constraints), margin=margin, rounds=rounds,
        triplets_per_round=triplets_per_round, learning_rate=learning_rate, eval_triplets=eval_triplets,
        eval_pairs=eval_pairs, eval_constraints=eval_constraints, seed=seed,
    )
    with Progress(console=console, transient=True) as progress:
        tasks: dict[str, int] = {}

        def report(part: str, step: int, steps: int, loss: float) -> None:
            if part not in tasks:
                tasks[part] = progress.add_task(f"{part} fine-tuning", total=steps)
            progress.update(tasks[part], completed=step, description=f"{part} fine-tuning, loss {loss:.4f}")

        result = run_finetune(config, family, ctx.obj.workspace, force=force, console=console, progress=report)
    m = result.metrics
    table = Table(title=f"{family} test split: before and after fine-tuning")
    for column in ("measure", "before", "after"):
        table.add_column(column, justify="left" if column == "measure" else "right")

    def cell(value: float | None) -> str:
        return "-" if value is None else f"{value:.3f}"

    table.add_row("encoder triplet accuracy (cosine)", cell(m.triplet_accuracy_before), cell(m.triplet_accuracy_after))
    table.add_row("decoder Yes/No balanced accuracy", cell(m.yes_no_before), cell(m.yes_no_after))
    console.print(table)
    losses = result.artifact.table
    for part in dict.fromkeys(losses.column("part").to_pylist()):
        values = [loss for p, loss in zip(losses.column("part").to_pylist(), losses.column("loss").to_pylist()) if p == part]
        console.print(f"{part}: {len(values)} steps, loss {values[0]:.4f} -> {values[-1]:.4f}")
    print_timings(console, m.seconds, "finetune steps (of the run that computed it)")
    console.print(f"encoder: {result.encoder_folder} ({m.encoder_model_id})")
    if m.decoder_model_id:
        console.print(f"decoder: {m.decoder_model_id}")
    console.print(f"wrote {result.artifact.path}" if result.computed else f"read {result.artifact.path}")
