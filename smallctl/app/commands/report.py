"""``smallctl report RUN_OR_SWEEP…``: figures, tables and the paper's claims, as held or not, in report.md.

Example::

    smallctl report smallctl-workspace/sweeps/grid-quick --out docs/results/grid
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from smallctl.lab.report.build import default_output, make_report
from smallctl.lab.report.provenance import command_line, git_commit


def report(
    ctx: typer.Context,
    paths: Annotated[
        list[Path],
        typer.Argument(metavar="RUN_OR_SWEEP...", help="Run folders and sweep folders (workspace/sweeps/<name>)."),
    ],
    out: Annotated[
        Path | None,
        typer.Option(
            "--out", help="Output folder (default: <sweep>/report for one sweep, else <workspace>/reports/report)."
        ),
    ] = None,
    title: Annotated[
        str | None, typer.Option("--title", help="Heading of report.md (default: the sweep spec's title).")
    ] = None,
    gifs: Annotated[
        bool,
        typer.Option(
            "--gifs/--no-gifs",
            help="Render one captioned episode GIF per env (needs the runs' checkpoints and cost tables).",
        ),
    ] = True,
) -> None:
    """Write learning curves, result and ablation tables, cost-model accuracy and claim verdicts."""
    app = ctx.obj
    folder = out if out is not None else default_output(paths, app.workspace)
    result = make_report(
        paths, folder, app.workspace, command=command_line(ctx), commit=git_commit(), title=title, gifs=gifs
    )
    table = Table(title=f"the paper's claims, from {result.runs} runs")
    table.add_column("claim")
    table.add_column("verdict")
    for claim in result.claims:
        table.add_row(claim.statement, f"[green]{claim.verdict}[/]" if claim.held else f"[red]{claim.verdict}[/]")
    if result.claims:
        app.console.print(table)
    app.console.print(
        f"wrote {', '.join(p.name for p in result.files)} into {result.folder}", highlight=False, soft_wrap=True
    )
