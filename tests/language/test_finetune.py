"""The finetune stage: triplet sampling, the written encoder and loss table, skipping and --force."""

from __future__ import annotations

import math
import random
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from rich.console import Console

from smallctl.core.constraint_sets import constraint_set
from smallctl.core.errors import ConfigError
from smallctl.core.workspace import Workspace
from smallctl.language.config import LanguageConfig
from smallctl.language.models.encoder import load_encoder
from smallctl.language.models.files import read_manifest
from smallctl.language.stages.corpus import CorpusConfig, build_corpus
from smallctl.language.stages.finetune import (
    embed_by_length,
    encoder_folder,
    finetune,
    label_key,
    read_metrics,
    sample_triplets,
    train_encoder,
    triplet_accuracy,
)


def test_triplets_pair_equal_labels_against_other_labels(constraints_file: Path) -> None:
    records = constraint_set("grid", "finetune", paths=[constraints_file])
    by_text = {r.text: label_key(r) for r in records}
    triplets = sample_triplets(records, 50, random.Random(0))
    assert len(triplets) == 50
    for anchor, positive, negative in triplets:
        assert anchor != positive
        assert by_text[anchor] == by_text[positive] != by_text[negative]
    with pytest.raises(ConfigError, match="cannot form triplets"):
        sample_triplets(records[:1] + records[2:3], 1, random.Random(0))


def test_embedding_in_length_sorted_chunks_equals_one_padded_batch() -> None:
    import torch

    model = load_encoder("default").model
    model.eval()
    texts = [
        "Never step on lava.",
        "Keep away from the water, and never bump into the other robots.",
        "Grass is fine.",
        "No.",
    ] * 5
    with torch.no_grad():
        chunked = embed_by_length(model, texts, chunk=3)
        whole = model(model.preprocess(texts))["sentence_embedding"]
    torch.testing.assert_close(chunked, whole, atol=1e-5, rtol=1e-5)


def test_triplet_accuracy_agrees_with_sentence_transformers_evaluator() -> None:
    from sentence_transformers.sentence_transformer.evaluation import TripletEvaluator

    encoder = load_encoder("default")
    triplets = sample_triplets(constraint_set("grid", "finetune"), 60, random.Random(3))
    evaluator = TripletEvaluator(
        *(list(column) for column in zip(*triplets)), similarity_fn_names=["cosine"], write_csv=False
    )
    expected = float(evaluator(encoder.model)["cosine_accuracy"])
    assert 0.0 < expected < 1.0, "the check needs triplets the base encoder gets both right and wrong"
    assert triplet_accuracy(encoder, triplets) == pytest.approx(expected)


def test_frozen_encoder_layers_stay_as_shipped_and_the_rest_trains(tiny: LanguageConfig) -> None:
    import torch

    records = constraint_set("grid", "finetune")
    shipped = load_encoder("default").model[0].auto_model
    encoder = load_encoder("default")
    train_encoder(encoder, records, replace(tiny, rounds=1), frozen_layers=1)
    trained = encoder.model[0].auto_model

    def same(a: torch.nn.Module, b: torch.nn.Module) -> bool:
        return all(torch.equal(x, y) for x, y in zip(a.state_dict().values(), b.state_dict().values()))

    assert same(trained.embeddings, shipped.embeddings) and same(trained.encoder.layer[0], shipped.encoder.layer[0])
    assert not same(trained.encoder.layer[1], shipped.encoder.layer[1]) and not same(
        trained.encoder.layer[5], shipped.encoder.layer[5]
    )
    assert {m.p for m in trained.modules() if isinstance(m, torch.nn.Dropout)} == {tiny.encoder_dropout}
    with pytest.raises(ConfigError, match="cannot freeze 6 of the encoder's 6 layers"):
        train_encoder(load_encoder("default"), records, tiny, frozen_layers=6)
    assert LanguageConfig().frozen_encoder_layers("grid") == 1 and LanguageConfig().frozen_encoder_layers("goal") == 0


def test_finetune_writes_the_encoder_and_the_loss_table_then_skips(
    workspace: Workspace, constraints_file: Path, tiny: LanguageConfig, capsys: pytest.CaptureFixture[str]
) -> None:
    config = replace(tiny, constraints=(constraints_file,))
    build_corpus(CorpusConfig(size=config.corpus_size), "grid", workspace)
    result = finetune(config, "grid", workspace)
    assert result.computed
    folder = encoder_folder(workspace, "grid")
    assert (folder / "modules.json").is_file()
    assert read_manifest(folder)["finetune"] == result.artifact.fingerprint
    table = result.artifact.table
    assert table.column("part").to_pylist() == ["encoder", "encoder"]
    assert table.column("round").to_pylist() == [1, 2]
    assert all(math.isfinite(x) and x >= 0 for x in table.column("loss").to_pylist())
    metrics = read_metrics(result.artifact)
    for value in (metrics.triplet_accuracy_before, metrics.triplet_accuracy_after):
        assert value is not None and 0.0 <= value <= 1.0
    assert {"encoder training", "triplet accuracy (before)", "triplet accuracy (after)"} <= set(metrics.seconds)
    tuned = load_encoder(str(folder)).encode(["Never step on lava."])
    base = load_encoder().encode(["Never step on lava."])
    assert not np.allclose(tuned, base), "two AdamW steps must move the encoder"

    again = finetune(config, "grid", workspace, console=Console())
    assert not again.computed and again.artifact.fingerprint == result.artifact.fingerprint
    assert read_metrics(again.artifact) == metrics
    assert "finetune is up to date" in capsys.readouterr().out
    forced = finetune(config, "grid", workspace, force=True)
    assert forced.computed
    changed = finetune(replace(config, margin=0.5), "grid", workspace)
    assert changed.computed and changed.artifact.fingerprint != result.artifact.fingerprint
    build_corpus(CorpusConfig(size=config.corpus_size + 1), "grid", workspace)
    assert finetune(replace(config, margin=0.5), "grid", workspace).computed, "a new corpus must retrain the encoder"
