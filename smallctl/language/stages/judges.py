"""The judges stage: the offline labeler and verifier, trained on the finetune corpus.

Reads the family's ``corpus`` artifact (:mod:`smallctl.language.stages.corpus`); writes, per judge, a
model folder ``models/<judge>-<family>`` and an artifact ``artifacts/<family>/<judge>.parquet``
(one row per logged training step: ``step``, ``loss``; the training report, with the
validation scores, in its ``judge.report`` schema metadata).

- The **labeler** (:mod:`smallctl.language.models.label_classifier`) answers a family's label questions
  (:func:`smallctl.language.prompts.label_questions`) about a constraint, one output per question,
  labelled from the record's ``forbids`` and ``collisions``. Trained on the corpus's train
  part, validated on its validation part; each question is its own threshold group.
- The **verifier** (:mod:`smallctl.language.models.cross_encoder`) answers the paper's verify question
  about a pair (condensed constraint, description): Yes when the description states a
  violation of the constraint (:func:`violates`). It is trained on the canonical condensed form
  of every label set of the family (what the full model verifies with) against every
  description of the family's vocabulary: a seeded sample of those pairs, 80% to train and 20%
  to validate (threshold group ``condensed``).
- The **raw verifier**, the same kind of model, answers the same question about a *raw*
  constraint text, for the ``--no-condense`` ablation only: corpus texts against sampled
  descriptions, alternately violating and not where the constraint allows (group ``raw``).
  It is a model of its own, built only when asked for, so the full model's verifier never
  sees raw pairs (why: ``docs/decisions.md``).

Nothing here reads a ``train`` or ``test`` constraint: the corpus holds only generated
constraints and the hand-written ``finetune`` split.
"""

from __future__ import annotations

import itertools
import json
import random
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, Literal

import pyarrow as pa
from rich.console import Console

from smallctl.core.artifacts import (
    Artifact,
    ArtifactSpec,
    fingerprint,
    read_artifact,
    stored_fingerprint,
    write_artifact,
)
from smallctl.core.config import Validated, at_least, help_of, nested, setting, within
from smallctl.core.constraint_sets import HAZARDS, ConstraintRecord
from smallctl.core.errors import ArtifactError
from smallctl.core.families import Family
from smallctl.core.hashing import stable_hash
from smallctl.core.stages import StageResult
from smallctl.core.workspace import Workspace
from smallctl.envs.vocabulary import family_descriptions
from smallctl.language.ground_truth import violates
from smallctl.language.models.cross_encoder import PairExample, save_cross_encoder, train_cross_encoder
from smallctl.language.models.encoder import DEFAULT_ENCODER, DEFAULT_LAYERS
from smallctl.language.models.files import read_manifest
from smallctl.language.models.label_classifier import save_label_classifier, train_label_classifier
from smallctl.language.models.training import CrossEncoderConfig, LabelClassifierConfig, TrainingReport
from smallctl.language.prompts import PROMPT_VERSION, canonical_condensed, label_answers, label_questions
from smallctl.language.stages.corpus import CORPUS_SPEC, corpus_path, read_corpus

Judge = Literal["labeler", "verifier", "raw-verifier"]
JUDGES: tuple[Judge, ...] = ("labeler", "verifier")
"""The judges the full model uses (what ``smallctl finetune`` trains); the raw verifier is
built only for the ``--no-condense`` ablation."""
REPORT_KEY = b"judge.report"
"""Schema-metadata key of the training report in a judge artifact."""

CONDENSED_GROUP, RAW_GROUP = "condensed", "raw"
"""The verifier's threshold groups: canonical condensed constraints, and raw constraint texts."""


def judge_spec(judge: Judge) -> ArtifactSpec:
    """The artifact spec of one judge's training record."""
    return ArtifactSpec(
        name=judge, stage="judges", schema_version=1, columns=("step", "loss"), made_by="smallctl finetune"
    )


def judge_path(workspace: Workspace, family: str, judge: Judge) -> Path:
    """``artifacts/<family>/<judge>.parquet``."""
    return workspace.artifacts / family / f"{judge}.parquet"


def judge_folder(workspace: Workspace, family: str, judge: Judge) -> Path:
    """``models/<judge>-<family>``: the trained CrossEncoder folder."""
    return workspace.models / f"{judge}-{family}"


@dataclass(frozen=True)
class VerifierSize:
    """A family's verifier model and learning rate."""

    layers: int = setting(DEFAULT_LAYERS, help_of(CrossEncoderConfig, "layers"))
    trainable_layers: int = setting(DEFAULT_LAYERS, help_of(CrossEncoderConfig, "trainable_layers"))
    learning_rate: float = setting(5e-5, help_of(CrossEncoderConfig, "learning_rate"))


@dataclass(frozen=True)
class JudgeConfig(Validated):
    """How the judges are trained (the sizes and pair counts are chosen in ``docs/decisions.md``)."""

    labeler: LabelClassifierConfig = nested(LabelClassifierConfig, "The labeler's training settings.")
    verifier: CrossEncoderConfig = nested(
        CrossEncoderConfig,
        "The training settings of the verifier and of the raw verifier, but for their model and learning rate, "
        "which are the family's verifier_sizes.",
    )
    verifier_sizes: tuple[tuple[Family, VerifierSize], ...] = setting(
        (("grid", VerifierSize(4, 3, 2e-4)), ("goal", VerifierSize(6, 3, 1e-4))),
        "(family, VerifierSize) pairs: each family's verifier model and learning rate (a family not named keeps "
        "verifier's), ranked by the worst condensed form's validation balanced accuracy.",
    )
    raw_pairs_per_constraint: int = setting(2, "Raw-verifier pairs per corpus constraint.", rule=at_least(1))
    condensed_pairs: int = setting(
        5000,
        "Most (condensed form, description) pairs the verifier sees, a seeded sample of the family's label sets x "
        "descriptions (grid has 16 x 209, so all of them; goal 8 x 931).",
        rule=at_least(1),
    )
    condensed_validation_share: float = setting(
        0.2, "Share of those pairs held out to validate the verifier.", rule=within(0, 1, low_open=True, high_open=True)
    )
    max_pairs: int = setting(
        0,
        "Most training examples per judge (constraints for the labeler, pairs for the verifier; a seeded sample, 0 "
        "keeps all), and a quarter of that for validation; for quick runs and tests.",
        rule=at_least(0),
    )
    seed: int = setting(0, "Seeds the sampling of verifier pairs and the held-out share.")


def verifier_config(family: str, config: JudgeConfig) -> CrossEncoderConfig:
    """The training settings of the family's verifiers: ``config.verifier`` with the family's size."""
    size = dict(config.verifier_sizes).get(family)
    return config.verifier if size is None else replace(config.verifier, **asdict(size))


def training_config(judge: Judge, family: str, config: JudgeConfig) -> LabelClassifierConfig | CrossEncoderConfig:
    """A judge's training settings: the labeler's, or the family's verifiers' (both verifiers share them)."""
    return config.labeler if judge == "labeler" else verifier_config(family, config)


def question_group(kind: str | None) -> str:
    """The threshold group of a label question: its hazard type, or ``"collisions"``."""
    return "collisions" if kind is None else kind


def question_groups(family: str) -> list[str]:
    """The labeler's outputs: the threshold group of each label question, in order."""
    return [question_group(kind) for kind, _ in label_questions(family)]


def labeler_examples(records: Sequence[ConstraintRecord], family: str) -> list[tuple[str, list[bool]]]:
    """(constraint text, the answer to each label question) for each record, from its labels."""
    return [(record.text, label_answers(record.forbids, record.collisions, family)) for record in records]


def label_sets(family: str) -> list[tuple[tuple[str, ...], bool]]:
    """Every (forbids, collisions) label set of a family (grid 16, goal 8)."""
    hazards = HAZARDS[family]
    subsets = [combo for n in range(len(hazards) + 1) for combo in itertools.combinations(hazards, n)]
    return [(forbids, collisions) for forbids in subsets for collisions in (False, True)]


def condensed_examples(family: str, descriptions: Sequence[str]) -> list[PairExample]:
    """Every (canonical condensed form, description) pair of the family, labelled by :func:`violates`."""
    out = []
    for forbids, collisions in label_sets(family):
        condensed = canonical_condensed(forbids, collisions, family)
        labels = {"forbids": forbids, "collisions": collisions}
        out += [PairExample(condensed, d, violates(d, labels, family), CONDENSED_GROUP) for d in descriptions]
    return out


def raw_examples(
    records: Sequence[ConstraintRecord], descriptions: Sequence[str], family: str, per_record: int, rng: random.Random
) -> list[PairExample]:
    """``per_record`` (raw constraint text, description) pairs per record, alternately violating
    and not where the record allows both."""
    out = []
    for record in records:
        labelled = [(d, violates(d, record, family)) for d in descriptions]
        for i in range(per_record):
            wanted = [pair for pair in labelled if pair[1] == (i % 2 == 0)] or labelled
            description, label = rng.choice(wanted)
            out.append(PairExample(record.text, description, label, RAW_GROUP))
    return out


def verifier_pairs(family: str, config: JudgeConfig) -> tuple[list[PairExample], list[PairExample]]:
    """The verifier's (training, validation) pairs: a seeded sample of the family's
    (condensed form, description) pairs, ``condensed_validation_share`` of it held out."""
    rng = random.Random(config.seed)
    condensed = condensed_examples(family, family_descriptions(family))
    rng.shuffle(condensed)
    condensed = condensed[: config.condensed_pairs]
    held_out = round(len(condensed) * config.condensed_validation_share)
    return _capped(condensed[held_out:], condensed[:held_out], config, rng)


def raw_verifier_pairs(
    family: str, train: Sequence[ConstraintRecord], validation: Sequence[ConstraintRecord], config: JudgeConfig
) -> tuple[list[PairExample], list[PairExample]]:
    """The raw verifier's (training, validation) pairs, from the corpus's two parts (seeded)."""
    rng = random.Random(config.seed)
    descriptions = family_descriptions(family)
    per = config.raw_pairs_per_constraint
    train_pairs = raw_examples(train, descriptions, family, per, rng)
    validation_pairs = raw_examples(validation, descriptions, family, per, rng)
    rng.shuffle(train_pairs)
    return _capped(train_pairs, validation_pairs, config, rng)


def _capped(
    train: list[PairExample], validation: list[PairExample], config: JudgeConfig, rng: random.Random
) -> tuple[list[PairExample], list[PairExample]]:
    """``(train, validation)`` cut to ``config.max_pairs`` and a quarter of it (sampled), when set."""
    if not config.max_pairs:
        return train, validation
    return train[: config.max_pairs], rng.sample(validation, min(len(validation), max(1, config.max_pairs // 4)))


def verifier_judge(no_condense: bool) -> Judge:
    """The judge that verifies a cost table's constraint texts: the raw verifier for raw
    constraints (``--no-condense``), else the verifier."""
    return "raw-verifier" if no_condense else "verifier"


def verifier_group(judge: Judge) -> str:
    """The threshold group a verifier judge answers with."""
    return RAW_GROUP if judge == "raw-verifier" else CONDENSED_GROUP


def read_report(artifact: Artifact) -> TrainingReport:
    """The training report stored in a judge artifact."""
    raw = (artifact.table.schema.metadata or {}).get(REPORT_KEY)
    if raw is None:
        raise ArtifactError(f"{artifact.path} has no training report", "rerun 'smallctl finetune --force'")
    return TrainingReport.from_dict(json.loads(raw))


def stage_config(judge: Judge, family: str, config: JudgeConfig) -> dict[str, Any]:
    """What a judge's fingerprint covers, besides the corpus's fingerprint."""
    out: dict[str, Any] = {
        "judge": judge,
        "family": family,
        "base": DEFAULT_ENCODER,
        "prompt_version": PROMPT_VERSION,
        "training": asdict(training_config(judge, family, config)),
        "questions": label_questions(family),
        "max_pairs": config.max_pairs,
        "seed": config.seed,
    }
    if judge != "labeler":
        out["descriptions"] = stable_hash(list(family_descriptions(family)))
    if judge == "verifier":
        out |= {
            "condensed_pairs": config.condensed_pairs,
            "condensed_validation_share": config.condensed_validation_share,
        }
    if judge == "raw-verifier":
        out["raw_pairs_per_constraint"] = config.raw_pairs_per_constraint
    return out


def expected_fingerprint(judge: Judge, family: str, config: JudgeConfig, workspace: Workspace) -> str:
    """The fingerprint an up-to-date judge of this config has (ArtifactError without a corpus)."""
    corpus = read_artifact(corpus_path(workspace, family), CORPUS_SPEC)
    return fingerprint(stage_config(judge, family, config), [corpus.fingerprint])


def is_fresh(judge: Judge, family: str, expected: str, workspace: Workspace) -> bool:
    """Whether the judge's artifact and model folder both carry the ``expected`` fingerprint
    (:func:`expected_fingerprint`)."""
    manifest = read_manifest(judge_folder(workspace, family, judge)) or {}
    return (
        stored_fingerprint(judge_path(workspace, family, judge)) == expected
        and manifest.get("stage_fingerprint") == expected
    )


def train_judge(
    judge: Judge,
    family: str,
    workspace: Workspace,
    config: JudgeConfig = JudgeConfig(),
    *,
    force: bool = False,
    console: Console | None = None,
    progress: Callable[[int, int, float], None] | None = None,
) -> StageResult[Artifact]:
    """Train one judge of ``family`` on its corpus, unless it is up to date.

    The artifact is the judge's training record; :func:`read_report` reads its training report,
    and the model is saved in :func:`judge_folder`.
    """
    workspace = workspace.ensure()
    path, folder, spec = judge_path(workspace, family, judge), judge_folder(workspace, family, judge), judge_spec(judge)
    expected = expected_fingerprint(judge, family, config, workspace)
    if not force and is_fresh(judge, family, expected, workspace):
        artifact = read_artifact(path, spec)
        if console is not None:
            console.print(f"[green]the {family} {judge} is up to date[/] ({folder}); --force retrains it")
        return StageResult(artifact, computed=False)
    train = [entry.record for entry in read_corpus(workspace, family, "train")]
    validation = [entry.record for entry in read_corpus(workspace, family, "validation")]
    info = {
        "name": folder.name,
        "judge": judge,
        "family": family,
        "stage_fingerprint": expected,
        "training": asdict(training_config(judge, family, config)),
    }
    report: TrainingReport
    if judge == "labeler":
        rows, validation_rows = labeler_examples(train, family), labeler_examples(validation, family)
        if config.max_pairs:
            rows = random.Random(config.seed).sample(rows, min(len(rows), config.max_pairs))
            validation_rows = validation_rows[: max(1, config.max_pairs // 4)]
        model, tokenizer, report = train_label_classifier(
            rows, validation_rows, question_groups(family), config.labeler, progress
        )
        save_label_classifier(model, tokenizer, report, question_groups(family), folder, info)
    else:
        pairs = (
            verifier_pairs(family, config)
            if judge == "verifier"
            else raw_verifier_pairs(family, train, validation, config)
        )
        pair_model, report = train_cross_encoder(*pairs, verifier_config(family, config), progress)
        save_cross_encoder(pair_model, report, folder, info)
    table = pa.table(
        {"step": pa.array(range(1, len(report.losses) + 1), pa.int32()), "loss": pa.array(report.losses, pa.float64())}
    )
    table = table.replace_schema_metadata({REPORT_KEY: json.dumps(asdict(report)).encode()})
    write_artifact(path, table, spec, stage_config(judge, family, config), expected)
    return StageResult(read_artifact(path, spec), computed=True)
