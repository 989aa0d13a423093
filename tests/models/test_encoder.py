"""The real default encoder, loaded offline from its package folder."""

from __future__ import annotations

import numpy as np
import pytest

from smallctl.core.errors import ModelError
from smallctl.core.memo import Memo
from smallctl.language.models.encoder import (
    DEFAULT_ENCODER,
    Encoder,
    default_encoder_folder,
    freeze_lower_layers,
    keep_lower_layers,
    load_encoder,
    set_dropout,
)


@pytest.fixture(scope="module")
def encoder() -> Encoder:
    return load_encoder()


def test_default_encoder_loads_offline_and_embeds_normalised(encoder):
    assert encoder.model_id.startswith(f"{DEFAULT_ENCODER}==")
    vectors = encoder.encode(
        ["Never stand on a lava tile.", "Agent is on a lava tile.", "Its ball is on an adjacent tile."]
    )
    assert vectors.shape == (3, encoder.dimension) and vectors.dtype == np.float32
    assert np.allclose(np.linalg.norm(vectors, axis=1), 1.0, atol=1e-5)
    sims = vectors @ vectors.T
    assert sims[0, 1] > sims[0, 2]  # the lava sentences are closer to each other
    assert encoder.encode([]).shape == (0, encoder.dimension)


def test_encode_is_memoised_per_text_and_across_memo_instances(encoder, tmp_path):
    texts = ["Agent is on a water tile.", "Agent is on a grass tile."]
    cached = Encoder(encoder.model_id, encoder.weights, Memo(tmp_path))
    first = cached.encode(texts)
    assert cached.model_calls == 2
    assert np.array_equal(cached.encode(texts[::-1]), first[::-1])
    assert cached.model_calls == 2
    reopened = Encoder(encoder.model_id, encoder.weights, Memo(tmp_path))
    mixed = reopened.encode([texts[0], "Agent has found its ball.", texts[0]])
    assert reopened.model_calls == 1  # only the new text, once
    assert np.array_equal(mixed[0], first[0]) and np.array_equal(mixed[2], first[0])


def test_texts_all_in_the_memo_never_load_the_weights(encoder, tmp_path):
    texts = ["Agent is on a lava tile."]
    with Memo(tmp_path) as memo:
        expected = Encoder(encoder.model_id, encoder.weights, memo).encode(texts)
    with Memo(tmp_path) as memo:
        served = load_encoder(memo=memo)
        assert np.array_equal(served.encode(texts), expected)
        assert not served.weights.loaded and served.model_calls == 0
        served.encode(["Agent is on a grass tile."])
        assert served.weights.loaded and served.model_calls == 1


def test_a_sentence_transformers_folder_loads_by_path(encoder, tmp_path):
    folder = tmp_path / "copy"
    encoder.model.save(str(folder))
    copy = load_encoder(folder)
    assert copy.model_id.startswith(f"path:{folder.resolve()}@")
    text = ["Never share a cell with another agent."]
    assert np.allclose(copy.encode(text), encoder.encode(text), atol=1e-6)


def test_bad_encoder_paths_are_one_line_model_errors(tmp_path):
    (tmp_path / "file.txt").write_text("x")
    (tmp_path / "empty").mkdir()
    for path, words in (
        (tmp_path / "missing", "not found"),
        (tmp_path / "file.txt", "is a file"),
        (tmp_path / "empty", "not a sentence-transformers"),
    ):
        with pytest.raises(ModelError) as caught:
            load_encoder(path)
        assert words in str(caught.value) and str(path.resolve()) in str(caught.value) and "\n" not in str(caught.value)


@pytest.mark.parametrize("trainable", [0, 2, 6])
def test_freeze_lower_layers_trains_only_the_top_layers(trainable):
    from transformers import AutoModelForSequenceClassification

    model = AutoModelForSequenceClassification.from_pretrained(str(default_encoder_folder()), num_labels=2)
    freeze_lower_layers(model, trainable)
    bert = model.base_model
    trained = [any(p.requires_grad for p in layer.parameters()) for layer in bert.encoder.layer]
    assert trained == [False] * (6 - trainable) + [True] * trainable
    assert not any(p.requires_grad for p in bert.embeddings.parameters())
    assert all(p.requires_grad for p in model.classifier.parameters())


def test_keep_lower_layers_keeps_the_bottom_layers_and_saves_as_the_smaller_model(tmp_path):
    import torch
    from transformers import AutoModelForSequenceClassification

    full = AutoModelForSequenceClassification.from_pretrained(str(default_encoder_folder()), num_labels=1)
    model = AutoModelForSequenceClassification.from_pretrained(str(default_encoder_folder()), num_labels=1)
    keep_lower_layers(model, 4)
    assert len(model.base_model.encoder.layer) == 4
    for kept, original in zip(model.base_model.encoder.layer, full.base_model.encoder.layer[:4]):
        assert all(torch.equal(a, b) for a, b in zip(kept.state_dict().values(), original.state_dict().values()))
    model.save_pretrained(str(tmp_path))
    again = AutoModelForSequenceClassification.from_pretrained(str(tmp_path))
    assert len(again.base_model.encoder.layer) == 4 and again.config.num_hidden_layers == 4
    for bad in (0, 7):
        with pytest.raises(ValueError, match="cannot keep"):
            keep_lower_layers(model, bad)


def test_set_dropout_sets_every_dropout_module_and_leaves_eval_answers_alone():
    import torch
    from transformers import AutoModelForSequenceClassification

    model = AutoModelForSequenceClassification.from_pretrained(str(default_encoder_folder()), num_labels=1)
    dropouts = [m for m in model.modules() if isinstance(m, torch.nn.Dropout)]
    assert dropouts and {m.p for m in dropouts} == {0.1}
    features = {"input_ids": torch.tensor([[101, 2123, 2102, 3357, 2006, 13697, 102]])}
    model.eval()
    with torch.no_grad():
        before = model(**features).logits
        set_dropout(model, 0.0)
        after = model(**features).logits
    assert {m.p for m in dropouts} == {0.0}
    torch.testing.assert_close(before, after)
    model.train()
    with torch.no_grad():
        torch.testing.assert_close(
            model(**features).logits, model(**features).logits
        )  # no dropout: two training passes agree
