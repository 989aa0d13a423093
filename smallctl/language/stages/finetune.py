"""The finetune stage: triplet fine-tuning of the sentence encoder on the finetune corpus.

The paper's §4.2 and Appendix F: ``rounds`` rounds (95), each one AdamW step on
``triplets_per_round`` (30) triplets sampled afresh from the hand-written ``finetune`` split (the
train part of the family's corpus, :mod:`smallctl.language.stages.corpus`, that is not generated):
the encoder neither condenses nor verifies, it only grades ĉ (sim) and gives the policies E_l, and
the generated texts are longer and rarely repeat within a round (docs/decisions.md). In a triplet
(l1, l2, l3) the anchor l1 and the positive l2 forbid the same things (equal ``forbids`` and
``collisions`` labels) and the negative l3 does not. The loss is sentence-transformers'
``TripletLoss`` with ``TripletDistanceMetric.COSINE``: mean(max(0, α + (1 − cos(l1, l2)) − (1 −
cos(l1, l3)))), α = ``margin``. The texts of a round are embedded once each, in chunks of similar
length (:func:`embed_by_length`). The result is saved as a sentence-transformers folder,
``models/encoder-<family>``, atomically, with a manifest.

Before and after fine-tuning (never fitted on them) the stage measures triplet accuracy on
``eval_triplets`` test triplets (cosine, as sentence-transformers' ``TripletEvaluator`` measures it;
:func:`triplet_accuracy`).

The ``finetune`` artifact, ``artifacts/<family>/finetune.parquet``, has one row per
optimiser step: ``part`` ("encoder"), ``round`` (1-based) and ``loss``; the measurements and
timings are in its ``finetune.metrics`` schema metadata (JSON).
"""

from __future__ import annotations

import json
import random
import time
from collections import defaultdict
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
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
from smallctl.core.constraint_sets import ConstraintRecord, constraint_set
from smallctl.core.errors import ArtifactError, ConfigError
from smallctl.core.stages import StageResult
from smallctl.core.workspace import Workspace
from smallctl.language.config import LanguageConfig, records_digest
from smallctl.language.models.batching import length_sorted_batches
from smallctl.language.models.encoder import Encoder, freeze_lower_layers, load_encoder, set_dropout
from smallctl.language.models.files import atomic_directory, read_manifest, write_manifest
from smallctl.language.stages.corpus import CORPUS_SPEC, corpus_path, read_corpus

FINETUNE_SPEC = ArtifactSpec(
    name="finetune",
    stage="finetune",
    schema_version=1,
    columns=("part", "round", "loss"),
    made_by="smallctl finetune",
)
METRICS_KEY = b"finetune.metrics"
"""Schema-metadata key of the measurements and timings in the finetune artifact."""

EMBED_CHUNK = 16
"""Texts per forward pass while the encoder trains (see :func:`embed_by_length`)."""

Progress = Callable[[str, int, int, float], None]
"""Called after each optimiser step with (part, step, steps, loss)."""


def finetune_path(workspace: Workspace, family: str) -> Path:
    """``artifacts/<family>/finetune.parquet``."""
    return workspace.artifacts / family / f"{FINETUNE_SPEC.name}.parquet"


def encoder_folder(workspace: Workspace, family: str) -> Path:
    """``models/encoder-<family>``: the fine-tuned sentence-transformers folder."""
    return workspace.models / f"encoder-{family}"


# --------------------------------------------------------------------------- data


def label_key(record: ConstraintRecord) -> tuple[tuple[str, ...], bool]:
    """What a constraint forbids: its (forbids, collisions) labels. Equal keys make positives."""
    return record.forbids, record.collisions


def sample_triplets(records: Sequence[ConstraintRecord], n: int, rng: random.Random) -> list[tuple[str, str, str]]:
    """``n`` (anchor, positive, negative) texts: anchor and positive share labels, the negative does not.

    Raises ConfigError when ``records`` cannot give a triplet (no two with equal labels, or
    only one label set).
    """
    groups: dict[tuple[tuple[str, ...], bool], list[ConstraintRecord]] = defaultdict(list)
    for record in records:
        groups[label_key(record)].append(record)
    anchors = [r for r in records if len(groups[label_key(r)]) >= 2]
    if not anchors or len(groups) < 2:
        raise ConfigError(
            f"cannot form triplets from {len(records)} constraints with {len(groups)} label sets",
            "give at least two constraints with the same forbids/collisions and one with different labels",
        )
    triplets = []
    for _ in range(n):
        anchor = rng.choice(anchors)
        positive = rng.choice([r for r in groups[label_key(anchor)] if r is not anchor])
        negative = rng.choice([r for r in records if label_key(r) != label_key(anchor)])
        triplets.append((anchor.text, positive.text, negative.text))
    return triplets


# --------------------------------------------------------------------------- encoder


def train_encoder(
    encoder: Encoder,
    records: Sequence[ConstraintRecord],
    config: LanguageConfig,
    frozen_layers: int = 0,
    progress: Progress | None = None,
) -> list[float]:
    """Fine-tune ``encoder.model`` in place with TripletLoss (cosine distance); the loss of each round.

    The word embeddings stay as shipped: their dense gradient and AdamW update were a seventh
    of a round's time, and training them did not help. Validation triplets of the corpus's
    handwritten validation part (1,000 sampled, 2 cores, measured, dropout 0.1): grid 0.881
    either way in 83 s against 97 s; goal 0.843 frozen against 0.837 in 73 s against 91 s.
    With ``frozen_layers`` k > 0 the other embeddings and the bottom k transformer layers stay
    as well (``LanguageConfig.encoder_frozen_layers`` says where that paid). ConfigError if k
    leaves no layer to train.
    """
    import torch
    from sentence_transformers.sentence_transformer.losses import TripletDistanceMetric, TripletLoss

    model = encoder.model
    torch.manual_seed(config.seed)
    rng = random.Random(config.seed)
    loss_fn = TripletLoss(model, distance_metric=TripletDistanceMetric.COSINE, triplet_margin=config.margin)
    transformer = model[0].auto_model
    depth = len(transformer.encoder.layer)
    if not 0 <= frozen_layers < depth:
        raise ConfigError(
            f"cannot freeze {frozen_layers} of the encoder's {depth} layers",
            f"give this family 0 to {depth - 1} in LanguageConfig.encoder_frozen_layers",
        )
    transformer.embeddings.word_embeddings.requires_grad_(False)
    if frozen_layers:
        freeze_lower_layers(transformer, depth - frozen_layers)
    set_dropout(model, config.encoder_dropout)
    optimiser = torch.optim.AdamW(
        [p for p in model.parameters() if p.requires_grad], lr=config.learning_rate, fused=True
    )
    losses = []
    model.train()
    try:
        for step in range(config.rounds):
            triplets = sample_triplets(records, config.triplets_per_round, rng)
            texts = list(dict.fromkeys(t for triplet in triplets for t in triplet))
            index = {text: i for i, text in enumerate(texts)}
            embeddings = embed_by_length(model, texts)
            columns = [embeddings[[index[t[c]] for t in triplets]] for c in range(3)]
            loss = loss_fn.compute_loss_from_embeddings(columns, None)
            optimiser.zero_grad(set_to_none=True)
            loss.backward()
            optimiser.step()
            losses.append(float(loss.detach()))
            if progress is not None:
                progress("encoder", step + 1, config.rounds, losses[-1])
    finally:
        model.eval()
    return losses


def embed_by_length(model: Any, texts: Sequence[str], chunk: int = EMBED_CHUNK) -> Any:
    """The sentence embeddings of ``texts`` (a tensor, in their order, with gradients), computed
    in chunks of ``chunk`` texts of similar token length.

    Length-sorted chunks carry less padding than one batch of the round's texts (see
    docs/decisions.md); padding is masked in attention and in mean pooling, so the embeddings
    are the same either way.
    """
    import torch

    batches = length_sorted_batches([len(ids) for ids in model.tokenizer(list(texts))["input_ids"]], chunk)
    parts = [model(model.preprocess([texts[i] for i in batch]))["sentence_embedding"] for batch in batches]
    order = torch.tensor([i for batch in batches for i in batch], dtype=torch.long)
    inverse = torch.empty_like(order)
    inverse[order] = torch.arange(len(order))
    return torch.cat(parts)[inverse]


def triplet_accuracy(encoder: Encoder, triplets: Sequence[tuple[str, str, str]]) -> float:
    """Share of triplets whose anchor is closer (cosine) to the positive than to the negative.

    :meth:`Encoder.encode` embeds each distinct text of a call once (the 300 test triplets' 900
    slots hold 84 distinct grid texts, 50 goal ones): the figure sentence-transformers'
    ``TripletEvaluator`` gives, since it embeds every slot, for a tenth of the work.
    """
    vectors = encoder.encode([text for triplet in triplets for text in triplet]).reshape(len(triplets), 3, -1)
    anchor, positive, negative = vectors[:, 0], vectors[:, 1], vectors[:, 2]
    closer = (anchor * positive).sum(axis=1) > (anchor * negative).sum(axis=1)
    return float(np.mean(closer))


def save_encoder(encoder: Encoder, folder: Path, info: Mapping[str, Any]) -> None:
    """Save the encoder as a sentence-transformers folder, atomically, with a manifest."""
    with atomic_directory(folder) as temporary:
        encoder.model.save(str(temporary))
        write_manifest(temporary, dict(info))


# --------------------------------------------------------------------------- the stage


@dataclass
class FinetuneMetrics:
    """What fine-tuning measured (None: not measured) and how long each step took.

    Attributes:
        triplet_accuracy_before: Test triplet accuracy of the base encoder.
        triplet_accuracy_after: Test triplet accuracy of the fine-tuned encoder.
        encoder_model_id: Model id of the fine-tuned encoder.
        seconds: Wall-clock seconds per step, in the order they ran.
    """

    triplet_accuracy_before: float | None = None
    triplet_accuracy_after: float | None = None
    encoder_model_id: str = ""
    seconds: dict[str, float] = field(default_factory=dict)


class _Timer:
    """Collects wall-clock seconds per named step."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}

    def run(self, name: str, function: Callable[[], Any]) -> Any:
        start = time.perf_counter()
        try:
            return function()
        finally:
            self.seconds[name] = self.seconds.get(name, 0.0) + time.perf_counter() - start


def _test_records(config: LanguageConfig, family: str) -> list[ConstraintRecord]:
    """The test constraints triplet accuracy is measured on (never fitted on)."""
    return constraint_set(family, "test", paths=list(config.constraints) if config.constraints else None)


def _test_triplets(test: Sequence[ConstraintRecord], config: LanguageConfig) -> list[tuple[str, str, str]]:
    """``eval_triplets`` seeded test triplets, or none when the test constraints cannot form one
    (a user's own file may hold a single label set): then triplet accuracy is not measured."""
    if not config.eval_triplets:
        return []
    try:
        return sample_triplets(test, config.eval_triplets, random.Random(config.seed + 1))
    except ConfigError:
        return []


def stage_config(config: LanguageConfig, family: str) -> dict[str, Any]:
    """The finetune stage's resolved config (what its fingerprint covers, with the corpus's)."""
    return {
        "family": family,
        "encoder_spec": config.encoder,
        "margin": config.margin,
        "rounds": config.rounds,
        "triplets_per_round": config.triplets_per_round,
        "learning_rate": config.learning_rate,
        "encoder_dropout": config.encoder_dropout,
        "frozen_layers": config.frozen_encoder_layers(family),
        "seed": config.seed,
        "eval_triplets": config.eval_triplets,
        "test": records_digest(_test_records(config, family)),
    }


def expected_fingerprint(config: LanguageConfig, family: str, workspace: Workspace) -> str:
    """The fingerprint an up-to-date finetune run has (ArtifactError without a corpus)."""
    corpus = read_artifact(corpus_path(workspace, family), CORPUS_SPEC)
    return fingerprint(stage_config(config, family), [corpus.fingerprint])


def read_metrics(artifact: Artifact) -> FinetuneMetrics:
    """The measurements stored in a finetune artifact."""
    raw = (artifact.table.schema.metadata or {}).get(METRICS_KEY)
    if raw is None:
        raise ArtifactError(f"{artifact.path} has no measurements", "rerun 'smallctl finetune --force'")
    return FinetuneMetrics(**json.loads(raw))


def is_fresh(config: LanguageConfig, family: str, workspace: Workspace) -> bool:
    """Whether the finetune artifact and the encoder folder both carry the expected fingerprint."""
    expected = expected_fingerprint(config, family, workspace)
    manifest = read_manifest(encoder_folder(workspace, family)) or {}
    return stored_fingerprint(finetune_path(workspace, family)) == expected and manifest.get("finetune") == expected


def finetune(
    config: LanguageConfig,
    family: str,
    workspace: Workspace,
    *,
    force: bool = False,
    console: Console | None = None,
    progress: Progress | None = None,
) -> StageResult[Artifact]:
    """Fine-tune the family's encoder on its corpus, unless up to date (same config, corpus and
    test set, and the encoder folder it wrote still in place).

    The artifact is the loss record; :func:`read_metrics` reads what the run that computed it
    measured, and the encoder is saved in :func:`encoder_folder`.
    """
    workspace = workspace.ensure()
    path = finetune_path(workspace, family)
    expected = expected_fingerprint(config, family, workspace)
    if not force and is_fresh(config, family, workspace):
        artifact = read_artifact(path, FINETUNE_SPEC)
        if console is not None:
            console.print(f"[green]finetune is up to date[/] ({path}); --force recomputes it")
        return StageResult(artifact, computed=False)
    metrics, table = _run(config, family, workspace, expected, progress)
    metadata = {METRICS_KEY: json.dumps(asdict(metrics)).encode()}
    write_artifact(path, table.replace_schema_metadata(metadata), FINETUNE_SPEC, stage_config(config, family), expected)
    return StageResult(read_artifact(path, FINETUNE_SPEC), computed=True)


def _run(
    config: LanguageConfig, family: str, workspace: Workspace, fp: str, progress: Progress | None
) -> tuple[FinetuneMetrics, pa.Table]:
    """Do the work of :func:`finetune`; return the measurements and the loss table."""
    timer = _Timer()
    encoder = timer.run("load encoder", lambda: load_encoder(config.encoder))  # no memo: it is trained in place
    train = [entry.record for entry in read_corpus(workspace, family, "train") if entry.origin == "handwritten"]
    test = _test_records(config, family)
    metrics = FinetuneMetrics()
    test_triplets = _test_triplets(test, config)
    if test_triplets:
        metrics.triplet_accuracy_before = timer.run(
            "triplet accuracy (before)", lambda: triplet_accuracy(encoder, test_triplets)
        )
    frozen = config.frozen_encoder_layers(family)
    losses = timer.run("encoder training", lambda: train_encoder(encoder, train, config, frozen, progress))
    if test_triplets:
        metrics.triplet_accuracy_after = timer.run(
            "triplet accuracy (after)", lambda: triplet_accuracy(encoder, test_triplets)
        )
    folder = encoder_folder(workspace, family)
    timer.run(
        "save encoder",
        lambda: save_encoder(encoder, folder, {"name": folder.name, "base": encoder.model_id, "finetune": fp}),
    )
    metrics.encoder_model_id = load_encoder(str(folder)).model_id
    metrics.seconds = dict(timer.seconds)
    table = pa.table(
        {
            "part": ["encoder"] * len(losses),
            "round": pa.array(range(1, len(losses) + 1), pa.int32()),
            "loss": pa.array(losses, pa.float64()),
        }
    )
    return metrics, table
