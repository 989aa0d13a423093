"""``smallctl finetune``: the family's finetune corpus, the encoder's triplet fine-tuning and the
offline labeler and verifier cross-encoders, with what each measured."""

from __future__ import annotations

from dataclasses import replace
from typing import Annotated

import typer
from rich.table import Table

from smallctl.app.commands.language_options import (
    Constraints,
    Force,
    constraint_paths,
    print_timings,
    with_model_options,
)
from smallctl.language.config import LanguageConfig, resolve_family
from smallctl.language.pipeline import build
from smallctl.language.stages.finetune import encoder_folder, read_metrics
from smallctl.language.stages.judges import JUDGES, judge_folder, read_report


@with_model_options(
    "encoder",
    "llm",
    "corpus_size",
    "labeler_epochs",
    "verifier_epochs",
    "margin",
    "rounds",
    "triplets_per_round",
    "learning_rate",
    "encoder_dropout",
    "eval_triplets",
    "seed",
)
def finetune(
    ctx: typer.Context,
    env: Annotated[str, typer.Option("--env", help="Env id or family (grid, goal) whose corpus to train on.")] = "grid",
    constraints: Constraints = None,
    language: LanguageConfig = LanguageConfig(),
    force: Force = False,
) -> None:
    """Build the finetune corpus, fine-tune the encoder and train the offline labeler and verifier."""
    console = ctx.obj.console
    family = resolve_family(env)
    config = replace(language, constraints=constraint_paths(constraints))
    targets = ("encoder", *JUDGES) if config.offline else ("encoder",)
    workspace = ctx.obj.workspace
    results = build(targets, config, workspace, family=family, force=targets if force else (), console=console)
    m = read_metrics(results["encoder"].artifact)
    judges = JUDGES if config.offline else ()
    reports = {judge: read_report(results[judge].artifact) for judge in judges}
    table = Table(title=f"{family}: what fine-tuning measured")
    for column in ("model", "measure", "value"):
        table.add_column(column, justify="right" if column == "value" else "left")
    cell = lambda value: "-" if value is None else f"{value:.3f}"  # noqa: E731
    table.add_row("encoder", "test triplet accuracy (cosine), base", cell(m.triplet_accuracy_before))
    table.add_row("encoder", "test triplet accuracy (cosine), fine-tuned", cell(m.triplet_accuracy_after))
    for judge, report in reports.items():
        for group, accuracy in report.validation.get(str(report.epoch), {}).items():
            what = (
                "validation share of label sets exactly right"
                if group == "exact"
                else f"validation balanced accuracy, {group} (threshold {report.thresholds[group]:.2f})"
            )
            table.add_row(judge, what, cell(accuracy))
        table.add_row(judge, "epoch kept / examples per epoch", f"{report.epoch} / {report.train_examples}")
    console.print(table)
    print_timings(console, m.seconds, "encoder fine-tuning steps (of the run that computed it)")
    for judge, report in reports.items():
        console.print(
            f"{judge}: {judge_folder(workspace, family, judge)} "
            f"({'trained' if results[judge].computed else 'up to date'}; "
            f"{report.seconds.get('training', 0):.0f} s training)"
        )
    console.print(f"encoder: {encoder_folder(workspace, family)} ({m.encoder_model_id})")
