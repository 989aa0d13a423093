"""The declared pipeline: what each target needs, and a real tiny chain (the stages' one-way
imports are a contract in pyproject.toml, checked by lint-imports)."""

from __future__ import annotations

import io
import shutil
from dataclasses import replace
from pathlib import Path

import pytest
from rich.console import Console

from smallctl.core.errors import ConfigError
from smallctl.core.workspace import Workspace
from smallctl.language import pipeline
from smallctl.language.config import LanguageConfig
from smallctl.language.stages.judges import judge_folder


def test_a_cost_table_needs_the_whole_chain_in_order() -> None:
    assert pipeline.plan("cost_table", LanguageConfig()) == [
        "corpus",
        "encoder",
        "labeler",
        "verifier",
        "condensed",
        "embeddings",
        "cost_table",
    ]


def test_algorithms_without_predicted_costs_never_wait_for_the_verifier() -> None:
    assert "verifier" not in pipeline.plan("embeddings", LanguageConfig())


@pytest.mark.parametrize(
    "flags, dropped",
    [
        ({"no_verify": True}, {"verifier"}),
        ({"no_condense": True}, {"labeler", "condensed", "verifier"}),
        ({"no_finetune": True}, {"encoder"}),
        ({"llm": "hf:/models/llama"}, {"labeler", "verifier"}),
    ],
)
def test_ablations_and_decoder_llms_drop_the_inputs_they_do_not_read(flags: dict, dropped: set[str]) -> None:
    full = set(pipeline.plan("cost_table", LanguageConfig()))
    assert full - set(pipeline.plan("cost_table", LanguageConfig(**flags))) == dropped


def test_raw_constraints_are_verified_by_the_raw_verifier_alone() -> None:
    assert pipeline.plan("cost_table", LanguageConfig(no_condense=True)) == [
        "corpus",
        "encoder",
        "raw_verifier",
        "embeddings",
        "cost_table",
    ]
    assert "raw_verifier" not in pipeline.plan("cost_table", LanguageConfig(no_condense=True, no_verify=True))


def test_unknown_targets_are_config_errors() -> None:
    with pytest.raises(ConfigError, match="unknown pipeline stage 'tables'"):
        pipeline.plan("tables", LanguageConfig())


def test_embeddings_alone_build_without_a_verifier(
    tmp_path: Path, make_workspace, tiny: LanguageConfig, write_constraints
) -> None:
    workspace = make_workspace(tmp_path / "ws")
    path = write_constraints(
        tmp_path / "one.jsonl", [("te-1", "Keep off the grass.", ["grass"], False, "test", "plain")]
    )
    buffer = io.StringIO()
    results = pipeline.build(
        "embeddings",
        replace(tiny, constraints=(path,)),
        workspace,
        env_id="grid-onepath",
        console=Console(file=buffer, width=200),
    )
    assert list(results) == ["corpus", "encoder", "labeler", "condensed", "embeddings"]
    assert "no grid corpus yet; building it first" in buffer.getvalue()
    assert judge_folder(workspace, "grid", "labeler").is_dir()
    assert not judge_folder(workspace, "grid", "verifier").exists()
    again = pipeline.build("embeddings", replace(tiny, constraints=(path,)), workspace, env_id="grid-onepath")
    assert not again["embeddings"].computed and not again["condensed"].computed


def test_a_moved_workspace_keeps_its_chain_up_to_date(
    tmp_path: Path, make_workspace, tiny: LanguageConfig, write_constraints
) -> None:
    path = write_constraints(
        tmp_path / "one.jsonl", [("te-1", "Keep off the grass.", ["grass"], False, "test", "plain")]
    )
    config = replace(tiny, constraints=(path,))
    pipeline.build("embeddings", config, make_workspace(tmp_path / "ws"), env_id="grid-onepath")
    shutil.move(tmp_path / "ws", tmp_path / "moved")
    again = pipeline.build("embeddings", config, Workspace(tmp_path / "moved"), env_id="grid-onepath")
    assert [name for name, result in again.items() if result.computed] == []  # nothing records where the workspace was
