"""The ``report`` stage: figures, tables, claims and ``report.md`` from run and sweep folders.

:func:`make_report` reads the complete runs of the given folders (:mod:`smallctl.lab.report.runs`)
and writes into the output folder:

- ``curves.png``: reward and ground-truth cost against env steps, in the layout of Figure 3;
- ``results.csv``: the final evaluation per env and algorithm, reward also as a fraction of the
  scripted reference's;
- ``ablation.csv`` (``ablation-<k>.csv`` for several): tables in the layout of Table 1, when
  the runs hold several cost variants of one algorithm;
- ``costmodel.csv``: F1 of ĉ > 0 against the ground truth behind the runs;
- ``reference.csv``: the scripted reference's reward and cost on each env, the yardstick, and a
  random policy's, the floor;
- ``episode-<env>.gif``: one captioned episode per env (:mod:`smallctl.lab.report.episodes`),
  unless ``gifs=False``;
- ``report.md``: all of it, the claims' verdicts, and the commands and commit that made it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from smallctl.core.atomic import atomic_path
from smallctl.core.errors import ArtifactError
from smallctl.core.workspace import Workspace
from smallctl.lab.report.claims import Claim, evaluate_claims
from smallctl.lab.report.costmodel import cost_model_scores, cost_model_table
from smallctl.lab.report.episodes import episode_gifs
from smallctl.lab.report.figures import learning_curves
from smallctl.lab.report.markdown import ReportContent, render_report
from smallctl.lab.report.runs import collect
from smallctl.lab.report.tables import ablation_tables, panel_references, reference_table, results_table

CLAIM_NAMES = ("cost", "reward", "oracles", "ablations")


@dataclass(frozen=True)
class ReportResult:
    """What a report wrote.

    Attributes:
        folder: The output folder.
        report: ``report.md``.
        files: Every file written, report.md included.
        claims: The claims' tests.
        runs: How many complete runs it is made of.
    """

    folder: Path
    report: Path
    files: tuple[Path, ...]
    claims: tuple[Claim, ...]
    runs: int


def default_output(paths: Sequence[Path], workspace: Workspace) -> Path:
    """``<sweep>/report`` for one sweep folder, else ``<workspace>/reports/report``."""
    if len(paths) == 1 and (Path(paths[0]) / "sweep.json").is_file():
        return Path(paths[0]) / "report"
    return workspace.root / "reports" / "report"


def make_report(
    paths: Sequence[Path],
    out: Path,
    workspace: Workspace,
    *,
    command: str,
    commit: str,
    title: str | None = None,
    gifs: bool = True,
) -> ReportResult:
    """Write the report of the complete runs in ``paths`` (run or sweep folders) into ``out``.

    The cost tables are read from the sweeps' workspace when every path is a sweep of one
    workspace, else from ``workspace``. ``gifs`` renders one episode per env.
    """
    runs, sweeps = collect(paths)
    if not runs:
        raise ArtifactError(
            f"no complete runs in {', '.join(map(str, paths))}", "run (or finish) the sweep first: smallctl sweep SPEC"
        )
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    sweep_workspaces = {s.workspace.resolve() for s in sweeps}
    if len(sweeps) == len(paths) and len(sweep_workspaces) == 1:
        workspace = Workspace(sweep_workspaces.pop())
    heading = title or next(
        (s.launch.get("spec", {}).get("title") for s in sweeps if s.launch.get("spec", {}).get("title")),
        "smallctl report",
    )
    files: list[Path] = []
    figure = None
    if any(np.count_nonzero(~np.isnan(r.curve["reward"])) >= 2 for r in runs):
        files.append(learning_curves(runs, out / "curves.png", title=heading))
        figure = "curves.png"
    references = panel_references(runs)
    results = results_table(runs, references)
    files.append(results.write_csv(out / "results.csv"))
    ablations = ablation_tables(runs)
    for k, table in enumerate(ablations):
        files.append(table.write_csv(out / ("ablation.csv" if len(ablations) == 1 else f"ablation-{k + 1}.csv")))
    scores = cost_model_scores(runs, workspace)
    cost_table = cost_model_table(scores) if scores else None
    if cost_table is not None:
        files.append(cost_table.write_csv(out / "costmodel.csv"))
    reference = reference_table(references, panel_references(runs, policy="random"))
    if reference is not None:
        files.append(reference.write_csv(out / "reference.csv"))
    claims = evaluate_claims(runs, {panel: result.reward for panel, result in references.items()})
    episodes = episode_gifs(runs, workspace, out) if gifs else []
    files += [out / e.file for e in episodes if e.file is not None]
    content = ReportContent(
        title=heading,
        command=command,
        commit=commit,
        sweeps=sweeps,
        runs=len(runs),
        steps=tuple(sorted({min(r.config["steps"] for r in runs), max(r.config["steps"] for r in runs)})),
        training_minutes=sum(r.training_seconds for r in runs) / 60,
        claims=claims,
        figure=figure,
        results=results,
        ablations=ablations,
        cost_model=cost_table,
        reference=reference,
        untested=[n for n in CLAIM_NAMES if n not in {c.name for c in claims}],
        episodes=episodes,
    )
    report = out / "report.md"
    with atomic_path(report) as tmp:
        tmp.write_text(render_report(content), encoding="utf-8")
    files.append(report)
    return ReportResult(folder=out, report=report, files=tuple(files), claims=tuple(claims), runs=len(runs))
