"""The corpus stage: the labelled constraints the offline cost model is trained on.

The cross-encoder that will answer the label questions needs thousands of labelled
constraints, and the only ones anything may be fitted on are the ``finetune`` split's
hand-written few (171 grid, 126 goal). This stage writes
``artifacts/<family>/corpus.parquet``: ``size`` constraints from the seeded generator
(:func:`smallctl.language.corpus.generate_constraints`) plus every hand-written finetune constraint
of the family, each assigned to the ``train`` or ``validation`` part:

=============  ==============================================================
id             ``<family>-gen-00001``… (generated) or the hand-written record's id
text           the constraint
forbids        the forbidden hazard types (list of strings, sorted)
collisions     whether it forbids collisions between robots
style          ``plain`` or ``metaphoric``
source         ``generated``, or the hand-written record's source
origin         ``generated`` or ``handwritten``
part           ``train`` or ``validation``
=============  ==============================================================

The validation part is a seeded share of *each* origin, stratified by label set and style,
so hand-written constraints (the closest to what people write) are in both parts and every
label set is validated. Nothing of the train or test splits is in the corpus: no generated
text equals a train or test text or nearly copies a test text with the same labels.

The fingerprint covers the config, :data:`~smallctl.language.corpus.GENERATOR_VERSION` and digests of
the hand-written finetune records and of the train/test texts the generator keeps clear of,
so editing either re-runs the stage. Importable without the CLI and without torch.
"""

from __future__ import annotations

import random
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import pyarrow as pa
from rich.console import Console

from smallctl.core.artifacts import Artifact, ArtifactSpec, read_artifact, run_stage
from smallctl.core.config import Validated, at_least, setting, within
from smallctl.core.constraint_sets import ConstraintRecord, constraint_set, normalise_text
from smallctl.core.errors import ConfigError
from smallctl.core.hashing import stable_hash
from smallctl.core.stages import StageResult
from smallctl.core.workspace import Workspace
from smallctl.language.config import records_digest
from smallctl.language.corpus import GENERATOR_VERSION, generate_constraints

CORPUS_SPEC = ArtifactSpec(
    name="corpus",
    stage="corpus",
    schema_version=1,
    columns=("id", "text", "forbids", "collisions", "style", "source", "origin", "part"),
    made_by="smallctl finetune",
)
ORIGINS = ("generated", "handwritten")
"""Where a corpus constraint comes from: the generator, or the shipped finetune split."""
PARTS = ("train", "validation")
"""The two parts of the corpus."""


@dataclass(frozen=True)
class CorpusConfig(Validated):
    """Settings of the corpus stage; each field's help is its ``metadata["help"]``."""

    size: int = setting(
        2000, "Generated constraints per family (the hand-written finetune ones come on top).", rule=at_least(0)
    )
    validation_share: float = setting(
        0.2,
        "Share of each origin put in the validation part.",
        rule=within(0, 1, low_open=True, high_open=True),
    )
    seed: int = setting(0, "Seed of the generator and of the train/validation assignment.")


@dataclass(frozen=True)
class CorpusEntry:
    """One row of the corpus artifact.

    Attributes:
        record: The labelled constraint (split ``"finetune"``).
        origin: ``"generated"`` or ``"handwritten"``.
        part: ``"train"`` or ``"validation"``.
    """

    record: ConstraintRecord
    origin: str
    part: str


def corpus_path(workspace: Workspace, family: str) -> Path:
    """``artifacts/<family>/corpus.parquet``."""
    return workspace.artifacts / family / f"{CORPUS_SPEC.name}.parquet"


def validation_flags(records: Sequence[ConstraintRecord], share: float, rng: random.Random) -> list[bool]:
    """Which of ``records`` go to validation: a ``share`` of them, stratified by label set and style.

    The records are shuffled, grouped by (labels, style), and every 1/share-th is taken from a
    random offset (systematic sampling), so the whole takes round(n · share) ± 1 and every
    group its share ± 1.
    """
    order = list(range(len(records)))
    rng.shuffle(order)
    order.sort(key=lambda i: (records[i].forbids, records[i].collisions, records[i].style))
    offset = rng.random()
    flags = [False] * len(records)
    for position, index in enumerate(order):
        flags[index] = int((position + 1 + offset) * share) > int((position + offset) * share)
    return flags


def _entries(config: CorpusConfig, family: str) -> list[CorpusEntry]:
    """Every corpus row: the hand-written finetune records, then the generated ones."""
    entries: list[CorpusEntry] = []
    origins = (
        ("handwritten", constraint_set(family, "finetune")),
        ("generated", generate_constraints(family, config.size, config.seed)),
    )
    for origin, records in origins:
        rng = random.Random(f"{family}:{origin}:{config.seed}")  # a string seed hashes the same in every process
        flags = validation_flags(records, config.validation_share, rng)
        entries += [
            CorpusEntry(record, origin, "validation" if flag else "train") for record, flag in zip(records, flags)
        ]
    return entries


def _table(entries: Sequence[CorpusEntry]) -> pa.Table:
    return pa.table(
        {
            "id": [e.record.id for e in entries],
            "text": [e.record.text for e in entries],
            "forbids": pa.array([list(e.record.forbids) for e in entries], type=pa.list_(pa.string())),
            "collisions": [e.record.collisions for e in entries],
            "style": [e.record.style for e in entries],
            "source": [e.record.source for e in entries],
            "origin": [e.origin for e in entries],
            "part": [e.part for e in entries],
        }
    )


def _stage_config(config: CorpusConfig, family: str) -> dict[str, object]:
    """What the artifact depends on: the config, the generator and the shipped constraints."""
    records = constraint_set(family)
    handwritten = [r for r in records if r.split == "finetune"]
    held_out = sorted(normalise_text(r.text) for r in records if r.split != "finetune")
    return {
        "family": family,
        **asdict(config),
        "generator_version": GENERATOR_VERSION,
        "handwritten": records_digest(handwritten),
        "n_handwritten": len(handwritten),
        "held_out_texts": stable_hash(held_out),
    }


def build_corpus(
    config: CorpusConfig, family: str, workspace: Workspace, *, force: bool = False, console: Console | None = None
) -> StageResult[Artifact]:
    """Write the family's corpus artifact (:func:`corpus_path`) unless it is up to date.

    Skipped when the stored fingerprint matches: same config, generator version, hand-written
    finetune records and held-out texts. ``force`` rebuilds it anyway.
    """
    workspace = workspace.ensure()
    artifact, computed = run_stage(
        corpus_path(workspace, family),
        CORPUS_SPEC,
        _stage_config(config, family),
        (),
        lambda: _table(_entries(config, family)),
        force=force,
        console=console,
    )
    return StageResult(artifact, computed)


def read_corpus(workspace: Workspace, family: str, part: str | None = None) -> list[CorpusEntry]:
    """The rows of the family's corpus artifact (of one ``part`` if given), in file order.

    Raises:
        ArtifactError: if the artifact is missing, corrupt or outdated.
        ConfigError: for an unknown part.
    """
    if part is not None and part not in PARTS:
        raise ConfigError(f"unknown corpus part {part!r}", f"use one of {', '.join(PARTS)}")
    rows = read_artifact(corpus_path(workspace, family), CORPUS_SPEC).table.to_pylist()
    return [
        CorpusEntry(
            ConstraintRecord(
                id=row["id"],
                text=row["text"],
                env=family,
                forbids=tuple(row["forbids"]),
                collisions=row["collisions"],
                split="finetune",
                source=row["source"],
                style=row["style"],
            ),
            row["origin"],
            row["part"],
        )
        for row in rows
        if part is None or row["part"] == part
    ]
