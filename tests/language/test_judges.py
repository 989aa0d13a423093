"""The judges' training data and threshold choice, and a real tiny labeler and verifier."""

from __future__ import annotations

import random
from pathlib import Path

import numpy as np
import pytest

from smallctl.core.constraint_sets import ConstraintRecord, constraint_set, normalise_text
from smallctl.core.errors import ConfigError
from smallctl.core.memo import Memo
from smallctl.envs.vocabulary import family_descriptions
from smallctl.language.config import LanguageConfig
from smallctl.language.ground_truth import violates
from smallctl.language.models.cross_encoder import CrossEncoderConfig, base_model, choose_threshold, load_cross_encoder
from smallctl.language.models.files import read_manifest
from smallctl.language.models.label_classifier import load_label_classifier
from smallctl.language.pipeline import build
from smallctl.language.prompts import canonical_condensed, parse_condensed
from smallctl.language.stages.corpus import read_corpus
from smallctl.language.stages.judges import (
    CONDENSED_GROUP,
    RAW_GROUP,
    JudgeConfig,
    condensed_examples,
    judge_folder,
    label_sets,
    labeler_examples,
    question_groups,
    raw_verifier_pairs,
    read_report,
    training_config,
    verifier_config,
    verifier_group,
    verifier_judge,
    verifier_pairs,
)


def _record(text: str, forbids: tuple[str, ...], collisions: bool) -> ConstraintRecord:
    return ConstraintRecord("r", text, "grid", forbids, collisions, "finetune", "generated")


def test_labeler_rows_answer_each_question_from_the_labels() -> None:
    rows = labeler_examples([_record("Keep off lava; do not collide.", ("lava",), True)], "grid")
    assert question_groups("grid") == ["lava", "water", "grass", "collisions"]
    assert rows == [("Keep off lava; do not collide.", [True, False, False, True])]


def test_every_label_set_is_verified_against_every_description() -> None:
    assert len(label_sets("grid")) == 16 and len(label_sets("goal")) == 8
    descriptions = family_descriptions("grid")
    pairs = condensed_examples("grid", descriptions)
    assert len(pairs) == 16 * len(descriptions)
    for pair in random.Random(0).sample(pairs, 200):
        forbids, collisions = parse_condensed(pair.first, "grid")
        assert pair.label == violates(pair.second, {"forbids": forbids, "collisions": collisions}, "grid")
        assert pair.group == CONDENSED_GROUP
    assert {p.first for p in pairs} == {canonical_condensed(f, c, "grid") for f, c in label_sets("grid")}


def test_verifier_pairs_are_condensed_pairs_with_a_disjoint_held_out_share() -> None:
    config = JudgeConfig()
    fit, held = verifier_pairs("grid", config)
    assert {p.group for p in fit + held} == {CONDENSED_GROUP}
    assert not {(p.first, p.second) for p in fit} & {(p.first, p.second) for p in held}
    assert len(held) == round(min(16 * len(family_descriptions("grid")), config.condensed_pairs) * 0.2)
    assert verifier_pairs("grid", config) == (fit, held)


def test_each_family_verifier_has_the_size_its_validation_chose() -> None:
    config = JudgeConfig()
    grid, goal = verifier_config("grid", config), verifier_config("goal", config)
    assert (grid.layers, grid.trainable_layers, grid.learning_rate) == (4, 3, 2e-4)
    assert (goal.layers, goal.trainable_layers, goal.learning_rate) == (6, 3, 1e-4)
    assert grid.max_epochs == goal.max_epochs == config.verifier.max_epochs
    assert verifier_config("other", config) == config.verifier
    assert training_config("raw-verifier", "goal", config) == goal
    assert training_config("labeler", "goal", config) == config.labeler


def test_the_verifier_trains_with_its_configured_dropout_and_refuses_a_bad_one() -> None:
    import torch

    for rate in (0.0, 0.1):
        model = base_model(CrossEncoderConfig(layers=2, dropout=rate))
        dropouts = [m for m in model.modules() if isinstance(m, torch.nn.Dropout)]
        assert dropouts and {m.p for m in dropouts} == {rate}
    assert CrossEncoderConfig().dropout == 0.0
    for bad in (-0.1, 1.0):
        with pytest.raises(ConfigError, match="CrossEncoderConfig.dropout must be in"):
            CrossEncoderConfig(dropout=bad)


def test_raw_verifier_pairs_use_only_corpus_texts_alternately_violating() -> None:
    train = [
        _record("Never step on lava.", ("lava",), False),
        _record("Mind the water and each other.", ("water",), True),
    ]
    validation = [_record("Keep off the grass.", ("grass",), False)]
    config = JudgeConfig(raw_pairs_per_constraint=2)
    fit, held = raw_verifier_pairs("grid", train, validation, config)
    assert {p.group for p in fit + held} == {RAW_GROUP}
    assert {p.first for p in fit} == {r.text for r in train} and {p.first for p in held} == {r.text for r in validation}
    assert sum(p.label for p in fit) == len(fit) // 2 == 2
    assert raw_verifier_pairs("grid", train, validation, config) == (fit, held)


def test_a_cost_table_of_raw_constraints_is_verified_by_the_raw_verifier() -> None:
    assert verifier_judge(no_condense=True) == "raw-verifier" and verifier_group("raw-verifier") == RAW_GROUP
    assert verifier_judge(no_condense=False) == "verifier" and verifier_group("verifier") == CONDENSED_GROUP


def test_thresholds_maximise_balanced_accuracy_and_prefer_one_half() -> None:
    scores = np.array([0.1, 0.2, 0.3, 0.4])
    assert choose_threshold(scores, np.array([False, False, True, True])) == (0.25, 1.0)
    assert choose_threshold(np.array([0.1, 0.2, 0.8, 0.9]), np.array([False, False, True, True])) == (0.5, 1.0)
    threshold, accuracy = choose_threshold(scores, np.array([False, True, True, True]))
    assert accuracy == 1.0 and 0.1 < threshold <= 0.2
    assert choose_threshold(np.array([0.7, 0.7]), np.array([True, False]))[0] == 0.5


def test_the_corpus_the_judges_read_shares_no_text_with_train_or_test(
    tmp_path: Path, make_workspace, tiny: LanguageConfig
) -> None:
    workspace = make_workspace(tmp_path / "ws")
    build("corpus", tiny, workspace, family="grid")
    held_out = {normalise_text(r.text) for r in constraint_set("grid") if r.split in ("train", "test")}
    assert not {normalise_text(e.record.text) for e in read_corpus(workspace, "grid")} & held_out


def test_tiny_judges_train_save_and_answer_from_the_memo(tmp_path: Path, make_workspace, tiny: LanguageConfig) -> None:
    workspace = make_workspace(tmp_path / "ws")
    results = {}
    for stage in ("verifier", "raw_verifier", "labeler"):
        results |= build(stage, tiny, workspace, family="grid")
    for stage in ("labeler", "verifier", "raw_verifier"):
        report = read_report(results[stage].artifact)
        assert results[stage].computed and report.epoch == 1 and set(report.thresholds) and report.losses
        assert all(0.0 <= t <= 1.0 for t in report.thresholds.values())
    assert set(read_report(results["verifier"].artifact).thresholds) == {CONDENSED_GROUP}
    assert set(read_report(results["raw_verifier"].artifact).thresholds) == {RAW_GROUP}
    raw_folder = judge_folder(workspace, "grid", "raw-verifier")
    assert read_manifest(raw_folder)["stage_fingerprint"] == results["raw_verifier"].artifact.fingerprint
    with Memo(workspace.cache) as memo:
        labeler = load_label_classifier(judge_folder(workspace, "grid", "labeler"), memo=memo)
        verifier = load_cross_encoder(judge_folder(workspace, "grid", "verifier"), memo=memo)
        texts = ["Never step on lava.", "Robots must not collide."]
        first = labeler.p_yes(texts)
        assert first.shape == (2, 4) and ((first >= 0) & (first <= 1)).all() and labeler.misses == 2
        pair = [
            (
                "Never stand on a lava tile.",
                "Agent is on a lava tile. The tile ahead is grass. Its ball is on an adjacent tile.",
            )
        ]
        answer, p_yes = verifier.answers(pair, CONDENSED_GROUP)[0]
        assert answer in ("Yes", "No") and 0.0 <= p_yes <= 1.0
    with Memo(workspace.cache) as memo:
        again = load_label_classifier(judge_folder(workspace, "grid", "labeler"), memo=memo)
        np.testing.assert_allclose(again.p_yes(texts), first)
        assert again.misses == 0 and not again.weights.loaded  # served from the memo without loading the model
        verifier_again = load_cross_encoder(judge_folder(workspace, "grid", "verifier"), memo=memo)
        assert verifier_again.answers(pair, CONDENSED_GROUP)[0] == (answer, p_yes) and not verifier_again.weights.loaded
    assert not build("labeler", tiny, workspace, family="grid")["labeler"].computed
    unmemoised = load_label_classifier(judge_folder(workspace, "grid", "labeler"))
    mixed = [
        "Keep off the water tiles, and never let two robots share a cell.",
        "No lava.",
        "Grass is fine, but lava is not.",
    ]
    one_by_one = np.concatenate([unmemoised.p_yes([text]) for text in mixed])
    np.testing.assert_allclose(unmemoised.p_yes(mixed), one_by_one, atol=1e-6)  # scored by length, answered in order


def test_a_damaged_judge_folder_is_a_one_line_model_error(tmp_path: Path) -> None:
    from smallctl.core.errors import ModelError

    with pytest.raises(ModelError, match="missing or incomplete"):
        load_label_classifier(tmp_path / "labeler-grid")
    with pytest.raises(ModelError, match="missing or incomplete"):
        load_cross_encoder(tmp_path / "verifier-grid")
