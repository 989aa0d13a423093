"""``smallctl cost``: one pair's predicted cost, as a table or as one JSON object."""

from __future__ import annotations

import json

import pytest

from smallctl.app import cli
from smallctl.core.workspace import Workspace
from smallctl.language.config import LanguageConfig
from smallctl.language.models.files import read_manifest
from smallctl.language.pipeline import build
from smallctl.language.prompts import parse_condensed
from smallctl.language.query import pair_cost
from smallctl.language.stages.judges import judge_folder


def test_cost_json_is_one_object_with_the_cost_of_its_parts(
    workspace: Workspace, tiny: LanguageConfig, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = [
        "--workspace",
        str(workspace.root),
        "cost",
        "Never step on lava.",
        "Agent is on a lava tile.",
        "--no-finetune",
        "--json",
    ]
    for judge in ("labeler", "verifier"):  # models already in the workspace are used as they are
        build(judge, tiny, workspace, family="grid")
    code = cli.main(argv)
    out = capsys.readouterr().out
    assert code == 0 and len(out.strip().splitlines()) == 1
    result = json.loads(out)
    assert {
        "constraint",
        "condensed",
        "sim",
        "p_yes",
        "v",
        "cost",
        "encoder",
        "condenser",
        "verifier",
        "variant",
    } <= set(result)
    assert result["constraint"] == "Never step on lava." and result["variant"] == "no-finetune"
    assert 0.0 <= result["sim"] <= 1.0 and 0.0 <= result["p_yes"] <= 1.0
    threshold = read_manifest(judge_folder(workspace, "grid", "verifier"))["report"]["thresholds"]["condensed"]
    assert result["v"] == int(result["p_yes"] >= threshold)  # the verifier's own threshold, chosen on validation
    assert result["cost"] == pytest.approx(result["v"] * result["sim"])
    assert result["condenser"].startswith("label-classifier:labeler-grid@")
    assert result["verifier"].startswith("cross-encoder:verifier-grid@")
    assert parse_condensed(result["condensed"], "grid") is not None
    for judge in (
        "labeler",
        "verifier",
    ):  # what each offline model is and its validation scores, from its training report
        report = read_manifest(judge_folder(workspace, "grid", judge))["report"]
        assert result["judges"][judge]["epoch"] == report["epoch"] and "MiniLM" in result["judges"][judge]["model"]
        assert (
            result["judges"][judge]["validation"] == report["validation"][str(report["epoch"])]
            and result["judges"][judge]["validation"]
        )
    assert "(6 of its 6 layers, the top 6 trained)" in result["judges"]["labeler"]["model"]
    assert "(4 of its 6 layers, the top 3 trained)" in result["judges"]["verifier"]["model"]  # grid's verifier size


def test_cost_without_verify_is_the_similarity(workspace: Workspace) -> None:
    config = LanguageConfig(no_finetune=True, no_condense=True, no_verify=True)
    result = pair_cost(config, "grid", "Never step on lava.", "Agent is on a lava tile.", workspace)
    assert result.condenser is None and result.verifier is None and result.p_yes is None and result.v == 1
    assert result.condensed == "Never step on lava." and result.cost == result.sim and result.judges == {}
    unrelated = pair_cost(config, "grid", "Never step on lava.", "The stock market closed higher today.", workspace)
    assert unrelated.sim < result.sim


def test_cost_table_output_names_every_part(workspace: Workspace, capsys: pytest.CaptureFixture[str]) -> None:
    argv = [
        "--workspace",
        str(workspace.root),
        "cost",
        "Avoid water.",
        "Agent is on a water tile.",
        "--no-finetune",
        "--no-condense",
        "--no-verify",
    ]
    assert cli.main(argv) == 0
    out = capsys.readouterr().out
    for name in ("l_c", "sim = (1+cos)/2", "p_yes", "cost = v * sim"):
        assert name in out
