"""The accuracy of the cost model behind each run: F1 of ĉ > 0 against the ground truth.

A run trains on its env's cost table variant (``artifacts/<env>/<variant>/``), on the
constraints of its ``train_split``, and is evaluated on its ``eval_split``. For each such
(env, variant, split), this scores every (constraint of the split, description id) pair of
the precompute stage's ``cost_table``: ĉ > 0 predicts a violation, ``gt_violation`` is the
truth (with ``--no-descriptor``, only the description ids seen in its rollouts count, as in
``smallctl precompute``). Pairs are unweighted: every described situation counts once,
however often agents meet it. A table that is missing is listed as missing only when some of
its runs read ĉ: runs of MAPPO, HAPPO and the ground-truth oracles never build one.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import pyarrow.compute as pc

from smallctl.core.artifacts import read_artifact
from smallctl.core.cost_model import COST_TABLE_SPEC, DESCRIPTIONS_SPEC, DetectionScores, artifact_path, scores_by
from smallctl.core.errors import ArtifactError
from smallctl.core.workspace import Workspace
from smallctl.lab.report.runs import RunData
from smallctl.lab.report.tables import TextTable
from smallctl.rl.algos.config import algo_spec


@dataclass(frozen=True)
class CostModelScore:
    """ĉ > 0 against the ground truth on one split of one cost table.

    Attributes:
        env: Env id.
        variant: Cost-table variant.
        split: Constraint split.
        role: ``"train"`` or ``"eval"``: what the runs use the split for.
        algos: The algorithms of the runs behind it.
        scores: The scores, or None if they could not be computed (see ``note``).
        note: Why there are no scores, or "".
    """

    env: str
    variant: str
    split: str
    role: str
    algos: tuple[str, ...]
    scores: DetectionScores | None
    note: str = ""


def cost_model_scores(runs: Sequence[RunData], workspace: Workspace) -> list[CostModelScore]:
    """The scores behind every (env, variant, split) the runs train or evaluate on."""
    uses: dict[tuple[str, str, str, str], list[str]] = {}
    for run in runs:
        if ":" in run.panel.env:  # a module:factory env has no language constraints
            continue
        for role, key in (("train", "train_split"), ("eval", "eval_split")):
            algos = uses.setdefault((run.panel.env, run.line.variant, run.config[key], role), [])
            if run.line.algo not in algos:
                algos.append(run.line.algo)
    out = []
    for (env, variant, split, role), algos in uses.items():
        try:
            table = read_artifact(artifact_path(workspace, env, variant, COST_TABLE_SPEC), COST_TABLE_SPEC).table
            descriptions = read_artifact(
                artifact_path(workspace, env, variant, DESCRIPTIONS_SPEC), DESCRIPTIONS_SPEC
            ).table
        except ArtifactError as error:
            if any(algo_spec(algo).reads_cost_table for algo in algos):
                out.append(CostModelScore(env, variant, split, role, tuple(algos), None, str(error)))
            continue
        observed = [
            d
            for d, seen in zip(
                descriptions.column("description_id").to_pylist(), descriptions.column("observed").to_pylist()
            )
            if seen
        ]
        rows = table.filter(pc.equal(table.column("split"), split))
        scores = scores_by(rows, None, observed=observed).get("all")
        note = "" if scores is not None else f"no labelled pairs in split {split!r}"
        out.append(CostModelScore(env, variant, split, role, tuple(algos), scores, note))
    return out


def cost_model_table(scores: Sequence[CostModelScore]) -> TextTable:
    """The scores as a table."""
    rows = []
    for s in scores:
        if s.scores is None:
            rows.append((s.env, s.variant, f"{s.split} ({s.role})", ", ".join(s.algos), "", "", "", "", "", s.note))
        else:
            d = s.scores
            rows.append(
                (
                    s.env,
                    s.variant,
                    f"{s.split} ({s.role})",
                    ", ".join(s.algos),
                    f"{d.f1:.3f}",
                    f"{d.precision:.3f}",
                    f"{d.recall:.3f}",
                    f"{d.balanced_accuracy:.3f}",
                    f"{d.violations}/{d.pairs}",
                    "",
                )
            )
    return TextTable(
        title="Cost-model accuracy: ĉ > 0 against ground-truth violations, per (constraint, description) pair",
        headers=(
            "env",
            "variant",
            "split (use)",
            "runs",
            "F1",
            "precision",
            "recall",
            "balanced acc.",
            "violations/pairs",
            "note",
        ),
        rows=tuple(rows),
    )
