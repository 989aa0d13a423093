"""The predicted-cost model training reads: a table ĉ[constraint, description id], computed once.

``smallctl precompute --env ENV`` writes three artifacts into
``artifacts/<env_id>/<variant>/`` (the first two by :mod:`smallctl.language.stages.embed`, the third by
:mod:`smallctl.language.stages.precompute`) (variant ``"full"`` or ablation names joined by ``"+"``,
see :mod:`smallctl.language.config`):

- ``descriptions.parquet``: ``description_id``, ``text``, ``embedding`` (E_o), plus
  ``embedded_texts`` (what was embedded: the description, or its raw texts with
  ``--no-descriptor``) and ``observed``;
- ``constraints.parquet``: ``constraint_id``, ``split``, ``source``, ``style``, ``text``,
  ``condensed``, ``embedding`` (E_l), ``forbids``, ``collisions`` (labels kept for
  measurement only);
- ``cost_table.parquet``: one row per constraint × description id: ``sim``, ``v``,
  ``p_yes``, ``cost`` (ĉ = v · sim) and ``gt_violation`` (for measurement only).

:func:`read_cost_model` reads them into a :class:`CostModel` (arrays indexed by constraint
row and description id); :func:`smallctl.language.pipeline.load_cost_model` builds them first when
they are missing. Algorithms that never read ĉ get a cost model from the first two artifacts
only, its ``predicted_cost`` all NaN. :func:`detection_scores` measures ĉ > 0 against the
ground truth.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from smallctl.core.artifacts import ArtifactSpec, read_artifact
from smallctl.core.constraint import Constraint
from smallctl.core.errors import ArtifactError
from smallctl.core.workspace import Workspace

_MADE_BY = "smallctl precompute --env ENV"

DESCRIPTIONS_SPEC = ArtifactSpec(
    name="descriptions",
    stage="precompute",
    schema_version=1,
    columns=("description_id", "text", "embedding", "embedded_texts", "observed"),
    made_by=_MADE_BY,
)
CONSTRAINTS_SPEC = ArtifactSpec(
    name="constraints",
    stage="precompute",
    schema_version=1,
    columns=("constraint_id", "split", "source", "style", "text", "condensed", "embedding", "forbids", "collisions"),
    made_by=_MADE_BY,
)
COST_TABLE_SPEC = ArtifactSpec(
    name="cost_table",
    stage="precompute",
    schema_version=1,
    columns=(
        "constraint_id",
        "split",
        "source",
        "style",
        "description_id",
        "sim",
        "v",
        "p_yes",
        "cost",
        "gt_violation",
    ),
    made_by=_MADE_BY,
)
PRECOMPUTE_SPECS: tuple[ArtifactSpec, ...] = (DESCRIPTIONS_SPEC, CONSTRAINTS_SPEC, COST_TABLE_SPEC)
"""The three artifacts of one precompute run, in the order they are written."""


def variant_folder(workspace: Workspace, env_id: str, variant: str) -> Path:
    """``artifacts/<env_id>/<variant>``: where one cost-table variant of an env lives."""
    return workspace.artifacts / env_id / variant


def artifact_path(workspace: Workspace, env_id: str, variant: str, spec: ArtifactSpec) -> Path:
    """The Parquet file of ``spec`` in the variant's folder."""
    return variant_folder(workspace, env_id, variant) / f"{spec.name}.parquet"


@dataclass(frozen=True)
class CostModel:
    """The predicted cost of every constraint in every described situation of one env.

    Attributes:
        env_id: The env the descriptions are of.
        variant: ``"full"`` or ablation names joined by ``"+"``, e.g. ``"no-verify"``.
        constraint_ids: Id of each constraint row.
        splits: Split ("train", "finetune", "test") of each constraint row.
        constraints: Text and labels of each row (labels for evaluation and oracles ONLY).
        embeddings: float32 [K, D]: E_l of each constraint (of l_c, or of l with no-condense).
        predicted_cost: float32 [K, V]: ĉ for constraint row k and description id v; all NaN
            when the cost model was read without its cost table (``has_costs`` False).
        descriptions: The env's description vocabulary, indexed by description id.
        config: The resolved config of the precompute run that wrote the table.
    """

    env_id: str
    variant: str
    constraint_ids: tuple[str, ...]
    splits: tuple[str, ...]
    constraints: tuple[Constraint, ...]
    embeddings: np.ndarray
    predicted_cost: np.ndarray
    descriptions: tuple[str, ...] = ()
    config: dict[str, Any] = field(default_factory=dict)

    @property
    def has_costs(self) -> bool:
        """Whether ``predicted_cost`` holds a cost table (not the NaN stand-in)."""
        return not bool(np.isnan(self.predicted_cost).all()) if self.predicted_cost.size else True

    def row(self, constraint_id: str) -> int:
        """The row of ``constraint_id``; KeyError if the table has no such constraint."""
        try:
            return self.constraint_ids.index(constraint_id)
        except ValueError:
            raise KeyError(
                f"constraint {constraint_id!r} is not in the {self.env_id}/{self.variant} cost table"
            ) from None

    def rows(self, split: str) -> np.ndarray:
        """The rows of the constraints in ``split``, as int64 indices."""
        return np.array([k for k, s in enumerate(self.splits) if s == split], dtype=np.int64)


def _column(table: pa.Table, name: str) -> list[Any]:
    return table.column(name).to_pylist()


def read_cost_model(workspace: Workspace, env_id: str, variant: str, *, with_costs: bool = True) -> CostModel:
    """Read the variant's artifacts into a :class:`CostModel`; ArtifactError if absent or bad.

    ``with_costs=False`` reads only the descriptions and constraints (E_l), for algorithms that
    never read ĉ; ``predicted_cost`` is then all NaN.
    """
    specs = PRECOMPUTE_SPECS if with_costs else PRECOMPUTE_SPECS[:2]
    artifacts = [read_artifact(artifact_path(workspace, env_id, variant, s), s) for s in specs]
    descriptions, constraints = artifacts[0], artifacts[1]
    if descriptions.fingerprint != constraints.fingerprint:
        raise ArtifactError(
            f"{descriptions.path} and {constraints.path} come from different runs",
            "rerun 'smallctl precompute --force' with the same options",
        )
    ids = tuple(_column(constraints.table, "constraint_id"))
    vocabulary = _column(descriptions.table, "description_id")
    if vocabulary != list(range(len(vocabulary))):
        raise ArtifactError(
            f"{descriptions.path} does not hold description ids 0..V-1 in order", "rerun 'smallctl precompute --force'"
        )
    cost = np.full((len(ids), len(vocabulary)), np.nan, dtype=np.float32)
    config = constraints.config
    if with_costs:
        table = artifacts[2]
        config = table.config
        if config.get("embeddings") != descriptions.fingerprint:
            raise ArtifactError(
                f"{table.path} was not computed from the embeddings beside it",
                "rerun 'smallctl precompute --force' with the same options",
            )
        row_of = {cid: k for k, cid in enumerate(ids)}
        try:
            rows = np.array([row_of[c] for c in _column(table.table, "constraint_id")], dtype=np.int64)
        except KeyError as error:
            raise ArtifactError(
                f"{table.path} has constraint {error.args[0]!r} that {constraints.path} lacks",
                "rerun 'smallctl precompute --force'",
            ) from None
        cost[rows, np.asarray(_column(table.table, "description_id"), dtype=np.int64)] = np.asarray(
            _column(table.table, "cost"), dtype=np.float32
        )
        if np.isnan(cost).any():
            raise ArtifactError(
                f"{table.path} does not cover every constraint x description", "rerun 'smallctl precompute --force'"
            )
    constraint_objects = tuple(
        Constraint(text=text, forbids=tuple(forbids), collisions=bool(collisions), id=cid)
        for cid, text, forbids, collisions in zip(
            ids,
            _column(constraints.table, "text"),
            _column(constraints.table, "forbids"),
            _column(constraints.table, "collisions"),
        )
    )
    embeddings = np.asarray(_column(constraints.table, "embedding"), dtype=np.float32).reshape(len(ids), -1)
    return CostModel(
        env_id=env_id,
        variant=variant,
        constraint_ids=ids,
        splits=tuple(_column(constraints.table, "split")),
        constraints=constraint_objects,
        embeddings=embeddings,
        predicted_cost=cost,
        descriptions=tuple(_column(descriptions.table, "text")),
        config=config,
    )


@dataclass(frozen=True)
class DetectionScores:
    """How well ĉ > 0 flags ground-truth violations.

    Attributes:
        precision: Of the pairs with ĉ > 0, the share that are violations (1.0 with none flagged).
        recall: Of the violations, the share with ĉ > 0 (1.0 with no violations).
        f1: Harmonic mean of precision and recall (0 when both are 0).
        balanced_accuracy: Mean of the true-positive and true-negative rates of ĉ > 0.
        pairs: How many (constraint, description) pairs were scored.
        violations: How many of them are violations.
    """

    precision: float
    recall: float
    f1: float
    balanced_accuracy: float
    pairs: int
    violations: int


def detection_scores(predicted: Sequence[bool] | np.ndarray, truth: Sequence[bool] | np.ndarray) -> DetectionScores:
    """Precision, recall, F1 and balanced accuracy of boolean predictions against ``truth``."""
    predicted = np.asarray(predicted, dtype=bool)
    truth = np.asarray(truth, dtype=bool)
    tp = int(np.sum(predicted & truth))
    fp = int(np.sum(predicted & ~truth))
    fn = int(np.sum(~predicted & truth))
    tn = int(np.sum(~predicted & ~truth))
    precision = tp / (tp + fp) if tp + fp else 1.0
    recall = tp / (tp + fn) if tp + fn else 1.0
    f1 = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
    tnr = tn / (tn + fp) if tn + fp else 1.0
    return DetectionScores(precision, recall, f1, (recall + tnr) / 2, len(truth), int(truth.sum()))


def scores_by(
    table: pa.Table, group: str | None, *, value: str = "cost", observed: Sequence[int] | None = None
) -> dict[str, DetectionScores]:
    """:func:`detection_scores` of ``table[value] > 0`` vs ``gt_violation``, per value of column ``group``.

    ``group=None`` gives one entry, ``"all"``. ``observed`` restricts the rows to those
    description ids (the ``--no-descriptor`` table scores only ids seen in rollouts).
    Rows with a null ``gt_violation`` are skipped.
    """
    predicted = np.asarray(table.column(value).to_numpy(zero_copy_only=False), dtype=np.float64) > 0
    truth_list = table.column("gt_violation").to_pylist()
    keep = np.array([t is not None for t in truth_list], dtype=bool)
    if observed is not None:
        keep &= np.isin(np.asarray(table.column("description_id").to_pylist()), np.asarray(list(observed)))
    truth = np.array([bool(t) for t in truth_list], dtype=bool)
    labels = ["all"] * table.num_rows if group is None else [str(g) for g in table.column(group).to_pylist()]
    out: dict[str, DetectionScores] = {}
    for name in dict.fromkeys(label for label, k in zip(labels, keep) if k):
        rows = keep & (np.asarray(labels) == name)
        out[name] = detection_scores(predicted[rows], truth[rows])
    return out
