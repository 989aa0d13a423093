"""The finetune stage: triplet fine-tuning of the encoder, and the offline decoder's adaptation.

**Encoder** (the paper's §4.2 and Appendix F): ``rounds`` rounds (95), each one AdamW step
on ``triplets_per_round`` (30) triplets sampled afresh from the family's *finetune* split.
In a triplet (l1, l2, l3) the anchor l1 and the positive l2 forbid the same things (equal
``forbids`` and ``collisions`` labels) and the negative l3 does not. The loss is
sentence-transformers' ``TripletLoss`` with ``TripletDistanceMetric.COSINE``:
mean(max(0, α + (1 − cos(l1, l2)) − (1 − cos(l1, l3)))), α = ``margin``. The texts of a
round are embedded once each (a round has at most as many distinct texts as the split), so
repeated texts cost nothing extra. The result is saved as a sentence-transformers folder,
``models/encoder-<family>``, atomically, with a manifest.

**Decoder** (offline backend only, skipped with ``--no-adapt``; ``hf:``/``openai:`` models run
zero-shot as in the paper): :func:`smallctl.models.adapt.adapt_offline_decoder` on the
finetune split of *every* family, because the workspace holds one adapted decoder that
serves all families.

**Measured, before and after** (test split only, never fitted): triplet accuracy on
``eval_triplets`` test triplets (sentence-transformers' ``TripletEvaluator``, cosine), and
Yes/No balanced accuracy on ``eval_pairs`` (test constraint, description) pairs drawn from
``eval_constraints`` test constraints, half of them violations, through the whole decoder
pipeline: the model condenses the raw constraint, then answers the Appendix E prompt about
its own condensed form.

The ``finetune`` artifact, ``artifacts/<family>/finetune.parquet``, has one row per
optimiser step: ``part`` ("encoder" or "decoder"), ``round`` (1-based) and ``loss``; the
measurements and per-step timings are in its ``finetune.metrics`` schema metadata (JSON).
"""

from __future__ import annotations

import json
import random
import time
from collections import defaultdict
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from functools import lru_cache
from pathlib import Path
from typing import Any

import pyarrow as pa
from rich.console import Console

from smallctl.artifacts import Artifact, ArtifactSpec, fingerprint, read_artifact, stored_fingerprint, write_artifact
from smallctl.constraint_sets import HAZARDS, ConstraintRecord, constraint_set
from smallctl.cost_model import detection_scores
from smallctl.envs import make, registered_envs
from smallctl.errors import ArtifactError, ConfigError
from smallctl.hashing import stable_hash
from smallctl.memo import Memo
from smallctl.models.adapt import AdaptConfig, adapt_offline_decoder, violates
from smallctl.models.encoder import Encoder, load_encoder
from smallctl.models.files import atomic_directory, read_manifest, write_manifest
from smallctl.models.llm import LanguageModel, load_llm
from smallctl.prompts import PROMPT_VERSION, verify_prompt
from smallctl.stages.language_config import LanguageConfig, records_digest
from smallctl.workspace import Workspace

FINETUNE_SPEC = ArtifactSpec(
    name="finetune", stage="finetune", schema_version=1, columns=("part", "round", "loss"), made_by="smallctl finetune",
)
METRICS_KEY = b"finetune.metrics"
"""Schema-metadata key of the measurements and timings in the finetune artifact."""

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


@lru_cache(maxsize=None)
def family_descriptions(family: str) -> tuple[str, ...]:
    """Every description the family's registered envs can emit (their vocabularies' union, in order)."""
    out: dict[str, None] = {}
    for spec in registered_envs():
        if spec.family == family:
            env = make(spec.id)
            out.update(dict.fromkeys(env.descriptions))
            env.close()
    return tuple(out)


def _labelled(family: str, descriptions: Sequence[str]) -> bool:
    """Whether ground-truth labels exist for the family's descriptions."""
    try:
        violates(descriptions[0], {"forbids": [], "collisions": False}, family)
    except (ValueError, IndexError):
        return False
    return True


def adaptation_data() -> tuple[list[ConstraintRecord], dict[str, tuple[str, ...]]]:
    """Finetune-split records of every family, and the labelled description vocabularies."""
    records = [r for family in HAZARDS for r in constraint_set(family, "finetune")]
    descriptions = {}
    for family in HAZARDS:
        vocabulary = family_descriptions(family)
        if _labelled(family, vocabulary):
            descriptions[family] = vocabulary
    return records, descriptions


# --------------------------------------------------------------------------- encoder


def train_encoder(encoder: Encoder, records: Sequence[ConstraintRecord], config: LanguageConfig, progress: Progress | None = None) -> list[float]:
    """Fine-tune ``encoder.model`` in place with TripletLoss (cosine distance); the loss of each round."""
    import torch
    from sentence_transformers.sentence_transformer.losses import TripletDistanceMetric, TripletLoss

    model = encoder.model
    torch.manual_seed(config.seed)
    rng = random.Random(config.seed)
    loss_fn = TripletLoss(model, distance_metric=TripletDistanceMetric.COSINE, triplet_margin=config.margin)
    optimiser = torch.optim.AdamW(model.parameters(), lr=config.learning_rate)
    losses = []
    model.train()
    try:
        for step in range(config.rounds):
            triplets = sample_triplets(records, config.triplets_per_round, rng)
            texts = list(dict.fromkeys(t for triplet in triplets for t in triplet))
            index = {text: i for i, text in enumerate(texts)}
            embeddings = model(model.preprocess(texts))["sentence_embedding"]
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


def triplet_accuracy(encoder: Encoder, triplets: Sequence[tuple[str, str, str]]) -> float:
    """Share of triplets whose anchor is closer (cosine) to the positive than to the negative."""
    from sentence_transformers.sentence_transformer.evaluation import TripletEvaluator

    evaluator = TripletEvaluator(
        [a for a, _, _ in triplets], [p for _, p, _ in triplets], [n for _, _, n in triplets],
        similarity_fn_names=["cosine"], write_csv=False,
    )
    return float(evaluator(encoder.model)["cosine_accuracy"])


def save_encoder(encoder: Encoder, folder: Path, info: Mapping[str, Any]) -> None:
    """Save the encoder as a sentence-transformers folder, atomically, with a manifest."""
    with atomic_directory(folder) as temporary:
        encoder.model.save(str(temporary))
        write_manifest(temporary, dict(info))


# --------------------------------------------------------------------------- decoder measurement


def sample_verify_pairs(
    records: Sequence[ConstraintRecord], descriptions: Sequence[str], family: str, n: int, n_constraints: int, seed: int
) -> list[tuple[ConstraintRecord, str, bool]]:
    """``n`` (record, description, violates) pairs, alternately violating and not, seeded.

    ``n_constraints`` records are drawn, then taken in turn, so each appears about
    n / n_constraints times.
    """
    rng = random.Random(seed)
    order = rng.sample(list(records), min(len(records), n_constraints))
    pairs = []
    for i in range(n):
        record = order[i % len(order)]
        labelled = [(d, violates(d, record, family)) for d in descriptions]
        wanted = [p for p in labelled if p[1] == (i % 2 == 0)] or labelled
        description, label = rng.choice(wanted)
        pairs.append((record, description, label))
    return pairs


def yes_no_accuracy(llm: LanguageModel, pairs: Sequence[tuple[ConstraintRecord, str, bool]], family: str, method: str) -> float:
    """Balanced accuracy of the model's Yes on ``pairs``, asked about its own condensed forms
    (condensed with ``method``, see :func:`smallctl.stages.condense.condense_texts`)."""
    from smallctl.stages.condense import condense_texts

    texts = list(dict.fromkeys(r.text for r, _, _ in pairs))
    condensed = dict(zip(texts, (c for c, _ in condense_texts(llm, texts, family, method))))
    answers = llm.yes_no_many([verify_prompt(condensed[r.text], d) for r, d, _ in pairs])
    return detection_scores([a == "Yes" for a, _ in answers], [label for _, _, label in pairs]).balanced_accuracy


# --------------------------------------------------------------------------- the stage


@dataclass
class FinetuneMetrics:
    """What fine-tuning measured (None: not measured) and how long each step took.

    Attributes:
        triplet_accuracy_before: Test triplet accuracy of the base encoder.
        triplet_accuracy_after: Test triplet accuracy of the fine-tuned encoder.
        yes_no_before: Yes/No balanced accuracy on test pairs of the decoder before adaptation.
        yes_no_after: The same after adaptation (None without adaptation).
        encoder_model_id: Model id of the fine-tuned encoder.
        decoder_model_id: Model id of the adapted decoder, or None without adaptation.
        seconds: Wall-clock seconds per step, in the order they ran.
    """

    triplet_accuracy_before: float | None = None
    triplet_accuracy_after: float | None = None
    yes_no_before: float | None = None
    yes_no_after: float | None = None
    encoder_model_id: str = ""
    decoder_model_id: str | None = None
    seconds: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class FinetuneResult:
    """What :func:`finetune` made.

    Attributes:
        artifact: The ``finetune`` artifact (losses per step).
        computed: False when everything was up to date and read back.
        metrics: Measurements and timings (of the run that computed it).
        encoder_folder: The fine-tuned encoder's folder.
    """

    artifact: Artifact
    computed: bool
    metrics: FinetuneMetrics
    encoder_folder: Path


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


def stage_config(config: LanguageConfig, family: str, base_encoder_id: str, workspace: Workspace) -> dict[str, Any]:
    """The finetune stage's resolved config (what its fingerprint covers)."""
    train = constraint_set(family, "finetune", paths=list(config.constraints) if config.constraints else None)
    test = constraint_set(family, "test", paths=list(config.constraints) if config.constraints else None)
    out: dict[str, Any] = {
        "family": family, "encoder_spec": config.encoder, "base_encoder": base_encoder_id,
        "data": records_digest([*train, *test]), "n_finetune": len(train), "n_test": len(test),
        "margin": config.margin, "rounds": config.rounds, "triplets_per_round": config.triplets_per_round,
        "learning_rate": config.learning_rate, "seed": config.seed, "eval_triplets": config.eval_triplets,
        "eval_pairs": config.eval_pairs, "eval_constraints": config.eval_constraints, "llm": config.llm, "adapt_decoder": config.offline_adapted,
        "prompt_version": PROMPT_VERSION, "descriptions": stable_hash(list(family_descriptions(family))),
    }
    if config.offline_adapted:
        from smallctl.models.llm.offline import base_folder, model_id_for

        records, descriptions = adaptation_data()
        out["decoder_base"] = model_id_for(base_folder(workspace))
        out["adapt_config"] = asdict(AdaptConfig(seed=config.seed))
        out["adapt_data"] = stable_hash(records_digest(records), {k: list(v) for k, v in descriptions.items()})
    return out


def _models_present(workspace: Workspace, family: str, metrics: FinetuneMetrics, fp: str) -> bool:
    """Whether the models a finetune run with fingerprint ``fp`` wrote are still in place."""
    manifest = read_manifest(encoder_folder(workspace, family))
    if manifest is None or manifest.get("finetune") != fp:
        return False
    if metrics.decoder_model_id is None:
        return True
    from smallctl.models.llm.offline import adapted_folder, model_id_for

    folder = adapted_folder(workspace)
    return folder is not None and model_id_for(folder) == metrics.decoder_model_id


def read_metrics(artifact: Artifact) -> FinetuneMetrics:
    """The measurements stored in a finetune artifact."""
    raw = (artifact.table.schema.metadata or {}).get(METRICS_KEY)
    if raw is None:
        raise ArtifactError(f"{artifact.path} has no measurements", "rerun 'smallctl finetune --force'")
    return FinetuneMetrics(**json.loads(raw))


def finetune(
    config: LanguageConfig,
    family: str,
    workspace: Workspace,
    *,
    force: bool = False,
    console: Console | None = None,
    progress: Progress | None = None,
) -> FinetuneResult:
    """Fine-tune the family's encoder and adapt the offline decoder, unless up to date.

    Up to date means: the stored fingerprint matches this config, data, base models and
    descriptions, and the models it wrote are still on disk.
    """
    workspace = workspace.ensure()
    timer = _Timer()
    path = finetune_path(workspace, family)
    with Memo(workspace.cache) as memo:
        base = timer.run("load encoder", lambda: load_encoder(config.encoder))  # no memo: it is trained in place
        resolved = stage_config(config, family, base.model_id, workspace)
        fp = fingerprint(resolved)
        if not force and stored_fingerprint(path) == fp:
            try:
                artifact = read_artifact(path, FINETUNE_SPEC)
                metrics = read_metrics(artifact)
            except ArtifactError:
                pass
            else:
                if _models_present(workspace, family, metrics, fp):
                    if console is not None:
                        console.print(f"[green]finetune is up to date[/] ({path}); --force recomputes it")
                    return FinetuneResult(artifact, False, metrics, encoder_folder(workspace, family))
        metrics, table = _run(config, family, workspace, memo, base, fp, timer, progress)
    metadata = {METRICS_KEY: json.dumps(asdict(metrics)).encode()}
    write_artifact(path, table.replace_schema_metadata(metadata), FINETUNE_SPEC, resolved, fp)
    return FinetuneResult(read_artifact(path, FINETUNE_SPEC), True, metrics, encoder_folder(workspace, family))


def _run(
    config: LanguageConfig, family: str, workspace: Workspace, memo: Memo, encoder: Encoder, fp: str, timer: _Timer, progress: Progress | None
) -> tuple[FinetuneMetrics, pa.Table]:
    """Do the work of :func:`finetune`; return the measurements and the loss table."""
    paths = list(config.constraints) if config.constraints else None
    train = constraint_set(family, "finetune", paths=paths)
    test = constraint_set(family, "test", paths=paths)
    metrics = FinetuneMetrics()
    test_triplets = sample_triplets(test, config.eval_triplets, random.Random(config.seed + 1)) if config.eval_triplets else []
    if test_triplets:
        metrics.triplet_accuracy_before = timer.run("triplet accuracy (before)", lambda: triplet_accuracy(encoder, test_triplets))
    encoder_losses = timer.run("encoder training", lambda: train_encoder(encoder, train, config, progress))
    if test_triplets:
        metrics.triplet_accuracy_after = timer.run("triplet accuracy (after)", lambda: triplet_accuracy(encoder, test_triplets))
    folder = encoder_folder(workspace, family)
    timer.run("save encoder", lambda: save_encoder(encoder, folder, {"name": folder.name, "base": encoder.model_id, "finetune": fp}))
    metrics.encoder_model_id = load_encoder(str(folder)).model_id

    descriptions = family_descriptions(family)
    pairs = []
    if config.eval_pairs and _labelled(family, descriptions):
        pairs = sample_verify_pairs(test, descriptions, family, config.eval_pairs, config.eval_constraints, config.seed + 2)
    if pairs:
        before = timer.run("load decoder", lambda: load_llm(config.llm, workspace=workspace, memo=memo, adapt=False))
        metrics.yes_no_before = timer.run("yes/no accuracy (before)", lambda: yes_no_accuracy(before, pairs, family, config.condense_method))
    decoder_losses: list[float] = []
    if config.offline_adapted:
        records, labelled = adaptation_data()
        report = None if progress is None else (lambda step, steps, loss: progress("decoder", step, steps, loss))
        result = timer.run("decoder adaptation", lambda: adapt_offline_decoder(
            records, labelled, config=AdaptConfig(seed=config.seed), workspace=workspace, progress=report,
        ))
        decoder_losses = list(result.losses)
        metrics.decoder_model_id = result.model_id
        if pairs:
            after = timer.run("load decoder", lambda: load_llm(config.llm, workspace=workspace, memo=memo, adapt=True))
            metrics.yes_no_after = timer.run("yes/no accuracy (after)", lambda: yes_no_accuracy(after, pairs, family, config.condense_method))
    metrics.seconds = dict(timer.seconds)
    parts = ["encoder"] * len(encoder_losses) + ["decoder"] * len(decoder_losses)
    rounds = list(range(1, len(encoder_losses) + 1)) + list(range(1, len(decoder_losses) + 1))
    table = pa.table({"part": parts, "round": pa.array(rounds, pa.int32()), "loss": pa.array(encoder_losses + decoder_losses, pa.float64())})
    return metrics, table


def ensure_finetuned(config: LanguageConfig, family: str, workspace: Workspace, *, console: Console | None = None) -> Path:
    """The fine-tuned encoder folder, running :func:`finetune` first (with a note) if it is missing.

    An existing run is used as it is (whatever its data, rounds or margin: a user who ran
    ``smallctl finetune`` with their own options keeps that result) if it started from the same
    base encoder, its models are on disk and, when ``config`` needs it, it adapted the offline
    decoder. Otherwise finetune runs with ``config``'s settings on the shipped finetune split.
    """
    path = finetune_path(workspace, family)
    reason = None
    try:
        artifact = read_artifact(path, FINETUNE_SPEC)
        metrics = read_metrics(artifact)
    except ArtifactError:
        reason = "is missing or unreadable"
    else:
        stored = artifact.config
        if stored.get("encoder_spec") != config.encoder:
            reason = f"was made from encoder {stored.get('encoder_spec')!r}"
        elif config.offline_adapted and not stored.get("adapt_decoder"):
            reason = "was made without decoder adaptation"
        elif not _models_present(workspace, family, metrics, artifact.fingerprint):
            reason = "lacks its model folders"
    if reason is None:
        return encoder_folder(workspace, family)
    console = console or Console(stderr=True)
    console.print(f"[yellow]note[/]: the {family} finetune artifact {reason}; running 'smallctl finetune' for it first")
    return finetune(replace(config, constraints=None), family, workspace, console=console).encoder_folder
