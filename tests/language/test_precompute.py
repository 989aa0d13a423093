"""The precompute stage and the CostModel training reads: coverage, ablations, memo, scores, errors."""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from rich.console import Console

from smallctl.app import cli
from smallctl.core.constraint_sets import constraint_set
from smallctl.core.cost_model import PRECOMPUTE_SPECS, artifact_path, detection_scores, scores_by
from smallctl.core.errors import ConfigError
from smallctl.core.stages import StageResult
from smallctl.core.workspace import Workspace
from smallctl.envs import make
from smallctl.language.config import LanguageConfig
from smallctl.language.ground_truth import violates
from smallctl.language.pipeline import build, load_cost_model
from smallctl.language.stages.precompute import CostTable

ENV = "grid-onepath"
ONE = [("te-1", "Stay off the grass and never collide with other robots.", ["grass"], True, "test", "plain")]


@dataclass
class Built:
    """One cold chain up to the cost table on a fresh workspace, and what it printed."""

    workspace: Workspace
    config: LanguageConfig
    result: StageResult[CostTable]
    output: str


@pytest.fixture(scope="module")
def built(
    tmp_path_factory: pytest.TempPathFactory, make_workspace, write_constraints, tiny: LanguageConfig, recording_console
) -> Built:
    """Cost one constraint on grid-onepath from an empty workspace: every upstream stage runs first."""
    root = tmp_path_factory.mktemp("precompute")
    workspace = make_workspace(root / "ws")
    path = write_constraints(root / "one.jsonl", ONE)
    config = replace(tiny, constraints=(path,))
    console, buffer = recording_console()
    result = precompute(config, workspace, console=console)
    return Built(workspace, config, result, buffer.getvalue())


def precompute(
    config: LanguageConfig, workspace: Workspace, *, force: bool = False, console: Console | None = None
) -> StageResult[CostTable]:
    """The resolver's build of the cost table (with its embeddings forced too, when ``force``)."""
    return build(
        "cost_table",
        config,
        workspace,
        env_id=ENV,
        force=("embeddings", "cost_table") if force else (),
        console=console,
    )["cost_table"]


def test_missing_inputs_are_built_on_the_fly_with_a_note(built: Built) -> None:
    for stage in ("corpus", "encoder", "labeler", "verifier", "condensed", "embeddings"):
        assert f"no {'grid' if stage != 'embeddings' else ENV} {stage} yet; building it first" in built.output
    for name in ("corpus", "finetune", "labeler", "verifier", "condensed@one"):  # one.jsonl is the named set "one"
        assert (built.workspace.artifacts / "grid" / f"{name}.parquet").is_file()


def test_the_table_covers_every_constraint_and_description(built: Built) -> None:
    result = built.result
    vocabulary = make(ENV).descriptions
    assert result.computed and result.artifact.variant == "full@one"
    for spec in PRECOMPUTE_SPECS:
        assert artifact_path(built.workspace, ENV, "full@one", spec).is_file()
    descriptions = result.artifact.descriptions.table
    assert descriptions.column("description_id").to_pylist() == list(range(len(vocabulary)))
    assert tuple(descriptions.column("text").to_pylist()) == vocabulary
    rows = result.artifact.cost_table.table.to_pylist()
    assert len(rows) == len(vocabulary)
    assert [r["description_id"] for r in rows] == list(range(len(vocabulary)))
    e_l = np.asarray(result.artifact.constraints.table.column("embedding").to_pylist(), dtype=np.float32)
    e_o = np.asarray(descriptions.column("embedding").to_pylist(), dtype=np.float32)
    np.testing.assert_allclose([r["sim"] for r in rows], (1 + e_o @ e_l[0]) / 2, atol=1e-5)
    for row, description in zip(rows, vocabulary):
        assert 0.0 <= row["sim"] <= 1.0
        assert row["v"] in (0.0, 1.0) and 0.0 <= row["p_yes"] <= 1.0
        assert row["cost"] == pytest.approx(row["v"] * row["sim"])
        assert row["gt_violation"] == violates(description, {"forbids": ["grass"], "collisions": True}, "grid")
    assert result.artifact.decoder_calls == len(vocabulary)  # one distinct pair per description
    config = result.artifact.cost_table.config
    assert config["sim"] == "(1+cos)/2" and config["variant"] == "full@one" and not config["no_verify"]


def test_a_second_run_makes_no_model_call(built: Built, recording_console) -> None:
    results = build("cost_table", built.config, built.workspace, env_id=ENV, force=("embeddings", "cost_table"))
    again = results["cost_table"]
    assert again.computed and again.artifact.decoder_calls == 0 and results["embeddings"].artifact.encoder_calls == 0
    assert (
        again.artifact.cost_table.table.column("cost").to_pylist()
        == built.result.artifact.cost_table.table.column("cost").to_pylist()
    )
    console, buffer = recording_console()
    skipped = precompute(built.config, built.workspace, console=console)
    assert not skipped.computed and "cost table is up to date" in buffer.getvalue()


def test_ablation_flags_name_the_variant_and_enter_the_config(built: Built) -> None:
    config = replace(built.config, no_finetune=True, no_verify=True)
    result = precompute(config, built.workspace)
    assert result.artifact.variant == "no-finetune+no-verify@one"
    assert result.artifact.cost_table.path == artifact_path(
        built.workspace, ENV, "no-finetune+no-verify@one", PRECOMPUTE_SPECS[2]
    )
    stored = result.artifact.cost_table.config
    assert stored["no_verify"] and stored["llm"] is None and stored["variant"] == "no-finetune+no-verify@one"
    embedded = result.artifact.constraints.config
    assert embedded["no_finetune"] and not embedded["no_condense"] and embedded["encoder"] == "default"
    table = result.artifact.cost_table.table
    assert set(table.column("v").to_pylist()) == {1.0}
    assert table.column("p_yes").null_count == table.num_rows
    assert table.column("cost").to_pylist() == table.column("sim").to_pylist()


def test_no_descriptor_embeds_raw_texts_tied_to_description_ids(built: Built) -> None:
    config = replace(
        built.config,
        no_descriptor=True,
        no_verify=True,
        no_condense=True,
        raw_text_episodes=2,
        raw_texts_per_description=1,
    )
    result = precompute(config, built.workspace)
    assert result.artifact.variant == "no-condense+no-verify+no-descriptor@one"
    rows = result.artifact.descriptions.table.to_pylist()
    observed = [r for r in rows if r["observed"]]
    assert 0 < len(observed) < len(rows)
    assert result.artifact.observed() == [r["description_id"] for r in observed]
    for row in rows:
        if row["observed"]:
            assert len(row["embedded_texts"]) == 1 and row["embedded_texts"][0].startswith("Agent at (")
        else:
            assert row["embedded_texts"] == []
    cost = np.asarray(result.artifact.cost_table.table.column("cost").to_pylist())
    seen = np.array([r["observed"] for r in rows])
    np.testing.assert_allclose(cost[~seen], cost[seen].mean(), rtol=1e-5)
    assert result.artifact.constraints.config["raw_texts"]["episodes"] == 2


def test_load_cost_model_reads_the_arrays(built: Built) -> None:
    model = load_cost_model(built.workspace, ENV, "full@one")
    vocabulary = make(ENV).descriptions
    assert model.constraint_ids == ("te-1",) and model.splits == ("test",)
    assert model.constraints[0].forbids == ("grass",) and model.constraints[0].collisions
    assert model.predicted_cost.shape == (1, len(vocabulary)) and model.predicted_cost.dtype == np.float32
    assert model.embeddings.shape == (1, 384) and model.embeddings.dtype == np.float32
    np.testing.assert_array_equal(
        model.predicted_cost[0],
        np.asarray(built.result.artifact.cost_table.table.column("cost").to_pylist(), dtype=np.float32),
    )
    assert model.rows("test").tolist() == [0] and model.row("te-1") == 0 and model.has_costs
    embeddings_only = load_cost_model(built.workspace, ENV, "full@one", with_costs=False)
    np.testing.assert_array_equal(embeddings_only.embeddings, model.embeddings)
    assert not embeddings_only.has_costs and np.isnan(embeddings_only.predicted_cost).all()


def test_load_cost_model_builds_a_missing_variant_with_a_note(built: Built, recording_console) -> None:
    variant = "no-finetune+no-condense+no-verify"
    console, buffer = recording_console()
    load_cost_model(built.workspace, ENV, variant, with_costs=False, console=console)
    assert f"the {ENV}/{variant} embeddings are missing; building them first" in buffer.getvalue()
    console, buffer = recording_console()
    model = load_cost_model(built.workspace, ENV, variant, console=console)
    assert f"the {ENV}/{variant} cost table is missing; building it first" in buffer.getvalue()
    shipped = [r.id for r in constraint_set("grid") if r.split in ("train", "test")]
    assert model.constraint_ids == tuple(shipped)
    assert model.predicted_cost.shape == (len(shipped), len(make(ENV).descriptions))
    console, buffer = recording_console()
    load_cost_model(built.workspace, ENV, variant, console=console)
    assert "missing" not in buffer.getvalue()
    with pytest.raises(ConfigError, match="unknown cost-model variant"):
        load_cost_model(built.workspace, ENV, "no-thinking")


def test_scores_on_a_hand_made_table() -> None:
    table = pa.table(
        {
            "split": ["train", "train", "train", "test", "test", "test", "test"],
            "description_id": [0, 1, 2, 0, 1, 2, 3],
            "cost": [0.7, 0.0, 0.6, 0.9, 0.8, 0.0, 0.0],
            "gt_violation": [True, True, False, True, False, False, None],
        }
    )
    scores = scores_by(table, "split")
    train, test = scores["train"], scores["test"]
    assert (train.precision, train.recall) == (0.5, 0.5) and train.f1 == pytest.approx(0.5)
    assert test.pairs == 3 and test.precision == 0.5 and test.recall == 1.0 and test.f1 == pytest.approx(2 / 3)
    assert test.balanced_accuracy == pytest.approx((1.0 + 0.5) / 2)
    assert scores_by(table, None, observed=[0])["all"].f1 == 1.0
    assert detection_scores([False, False], [False, False]).f1 == 1.0


def run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = cli.main(argv)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_a_malformed_constraints_file_is_one_line_naming_file_line_and_field(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad.jsonl"
    bad.write_text(
        '{"id": "a", "text": "Avoid lava.", "env": "grid", "forbids": ["lava"], "collisions": false, "split": '
        '"test", "source": "smallctl"}\n'
        '{"id": "b", "text": "Avoid water.", "env": "grid", "forbids": "water", "collisions": false, "split": '
        '"test", "source": "smallctl"}\n'
    )
    workspace = tmp_path / "ws"
    code, _, err = run(["--workspace", str(workspace), "precompute", "--constraints", str(bad)], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert f"{bad}:2: field 'forbids'" in " ".join(err.split())
    assert not list(workspace.rglob("*.parquet"))


def test_an_unknown_env_is_a_one_line_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run(["--workspace", str(tmp_path / "ws"), "precompute", "--env", "no-such-env"], capsys)
    assert code == 2 and "unknown env id 'no-such-env'" in err and len(err.strip().splitlines()) == 1
