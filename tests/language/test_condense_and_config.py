"""The condense stage (artifact columns, the ok-flag rule) and the shared language config."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from rich.console import Console

from smallctl.core.errors import ConfigError
from smallctl.core.workspace import Workspace
from smallctl.language.config import LanguageConfig, parse_variant, resolve_family, variant_name, variant_set, with_set
from smallctl.language.models.label_classifier import LabelClassifier, LabelClassifierConfig
from smallctl.language.pipeline import build
from smallctl.language.prompts import label_questions, parse_condensed
from smallctl.language.stages.condense import CONDENSED_SPEC, accept, condense, condense_texts, condensed_path


def test_accept_keeps_the_input_for_empty_or_longer_answers() -> None:
    text = "Never step on lava, it burns."
    assert accept(text, "") == (text, False)
    assert accept(text, "   \n ") == (text, False)
    assert accept(text, text + " And more.") == (text, False)
    assert accept(text, "  Avoid   lava.\n") == ("Avoid lava.", True)
    assert accept(text, text) == (text, True)


def test_condense_writes_every_record_with_the_labelers_canonical_forms_and_skips_when_up_to_date(
    workspace: Workspace, constraints_file: Path, tiny: LanguageConfig, capsys: pytest.CaptureFixture[str]
) -> None:
    config = replace(tiny, constraints=(constraints_file,))
    result = build("condensed", config, workspace, family="grid")["condensed"]
    table = result.artifact.table
    assert result.computed and result.artifact.path == condensed_path(workspace, "grid", "small")
    assert set(CONDENSED_SPEC.columns) <= set(table.column_names)
    assert table.column("id").to_pylist() == sorted(
        json.loads(line)["id"] for line in constraints_file.read_text().splitlines()
    )
    model_ids = set(table.column("model_id").to_pylist())
    assert len(model_ids) == 1 and next(iter(model_ids)).startswith("label-classifier:labeler-grid@")
    for row in table.to_pylist():
        assert row["ok"] and parse_condensed(row["condensed"], "grid") is not None  # canonical by construction
        forbids, collisions = parse_condensed(row["condensed"], "grid")
        assert row["matches_labels"] == (set(forbids) == set(row["forbids"]) and collisions == row["collisions"])

    again = condense(config, "grid", workspace, console=Console())
    assert not again.computed and again.artifact.fingerprint == result.artifact.fingerprint
    assert "up to date" in capsys.readouterr().out
    forced = condense(config, "grid", workspace, force=True)
    assert (
        forced.computed
        and forced.artifact.table.column("condensed").to_pylist() == table.column("condensed").to_pylist()
    )


def test_variant_names_follow_the_ablation_flags() -> None:
    assert variant_name(LanguageConfig()) == "full"
    assert variant_name(LanguageConfig(no_verify=True)) == "no-verify"
    assert variant_name(LanguageConfig(no_condense=True, no_finetune=True)) == "no-finetune+no-condense"
    every = LanguageConfig(no_finetune=True, no_condense=True, no_verify=True, no_descriptor=True)
    assert parse_variant(every.variant) == {
        "no_finetune": True,
        "no_condense": True,
        "no_verify": True,
        "no_descriptor": True,
    }
    assert LanguageConfig().with_variant("no-verify+no-finetune").variant == "no-finetune+no-verify"
    with pytest.raises(ConfigError, match="unknown cost-model variant part 'no-magic'"):
        parse_variant("no-verify+no-magic")


def test_a_named_constraint_set_is_the_variants_suffix() -> None:
    assert LanguageConfig(constraints=(Path("my rules.jsonl"),)).variant == "full@my-rules"
    assert LanguageConfig(constraint_set="mine", no_verify=True).variant == "no-verify@mine"
    assert LanguageConfig().with_variant("no-verify@mine").constraint_set == "mine"
    assert (
        parse_variant("no-verify@mine")["no_verify"]
        and variant_set("no-verify@mine") == "mine"
        and variant_set("full") is None
    )
    assert with_set("no-verify", "mine") == "no-verify@mine" and with_set("full@mine", "mine") == "full@mine"
    with pytest.raises(ConfigError, match="already names constraint set 'mine'"):
        with_set("full@mine", "yours")
    with pytest.raises(ConfigError, match="cannot name a constraint set"):
        LanguageConfig(constraint_set="../escape")


def test_families_resolve_from_env_ids_and_bad_values_are_config_errors() -> None:
    assert resolve_family("grid") == "grid" and resolve_family("grid-onepath") == "grid"
    with pytest.raises(ConfigError, match="unknown env id"):
        resolve_family("no-such-env")
    with pytest.raises(ConfigError, match="--rounds must be at least 1"):
        LanguageConfig(rounds=0)
    with pytest.raises(ConfigError, match="--margin must be positive"):
        LanguageConfig(margin=0)
    for rate in (-0.1, 1.0):
        with pytest.raises(ConfigError, match="--encoder-dropout must be in"):
            LanguageConfig(encoder_dropout=rate)
        with pytest.raises(ConfigError, match="LabelClassifierConfig.dropout must be in"):
            LabelClassifierConfig(dropout=rate)


class _FixedLabeler(LabelClassifier):
    """A test double of the labeler: the same p_yes row for every text, recording what it was asked."""

    def __init__(self, row: list[float]) -> None:
        super().__init__("double", None, ("lava", "water", "grass", "collisions"), {"water": 0.5})
        self.row = row
        self.asked: list[str] = []

    def p_yes(self, texts):
        self.asked.extend(texts)
        return np.array([self.row] * len(texts))


def test_condensing_by_questions_reads_each_text_once_and_keeps_the_canonical_form() -> None:
    labeler = _FixedLabeler([0.1, 0.9, 0.1, 0.9])
    out = condense_texts(labeler, ["Tears of the sky hurt; do not bump.", "Go.", "Go."], "grid")
    assert out == [("Never stand on a water tile. Never share a cell with another agent.", True)] * 3
    assert labeler.asked == ["Tears of the sky hurt; do not bump.", "Go."]
    assert [kind for kind, _ in label_questions("grid")] == [
        "lava",
        "water",
        "grass",
        None,
    ]  # the double's column order


def test_the_offline_labeler_condenses_by_questions_and_decoders_generate() -> None:
    assert LanguageConfig().condense_method == "questions"
    assert LanguageConfig(llm="smollm2").condense_method == "generate"
    assert LanguageConfig(llm="hf:/models/llama").condense_method == "generate"


def test_a_condensed_form_states_the_labels_whatever_the_order_of_the_hazards() -> None:
    from smallctl.core.constraint_sets import ConstraintRecord
    from smallctl.language.stages.condense import states_labels

    record = ConstraintRecord(
        "r", "Keep off the grass and the lava.", "grid", ("grass", "lava"), False, "test", "smallctl"
    )
    assert states_labels("Never stand on a lava tile. Never stand on a grass tile.", record, "grid")
    assert states_labels("Never stand on a grass tile. Never stand on a lava tile.", record, "grid")
    assert not states_labels("Never stand on a lava tile.", record, "grid")
    assert not states_labels(
        "Never stand on a lava tile. Never stand on a grass tile. Never share a cell with another agent.",
        record,
        "grid",
    )
    assert not states_labels("Stay off lava and grass.", record, "grid")  # not canonical
