"""Named constraint sets: a user's file scored beside the shipped set, then training and evaluating on either;
the announcement and estimate of a cold build."""

from __future__ import annotations

import io
import json
from dataclasses import dataclass, replace
from pathlib import Path

import pytest
import typer
from rich.console import Console

from smallctl.app import cli
from smallctl.app.commands.train import config_from_options, train
from smallctl.core.constraint_sets import constraint_set
from smallctl.core.cost_model import COST_TABLE_SPEC, artifact_path, read_cost_model
from smallctl.core.errors import ConfigError
from smallctl.core.workspace import Workspace
from smallctl.language import stage_times
from smallctl.language.chain_display import ChainDisplay
from smallctl.language.config import LanguageConfig
from smallctl.language.pipeline import build, ensure_built, load_cost_model
from smallctl.language.stages.condense import condensed_path
from smallctl.language.stages.named_sets import set_path
from smallctl.rl.algos.config import TrainConfig
from smallctl.rl.train.run import EVAL_FILE, RunFolder
from smallctl.runs.evaluate import evaluate_run
from smallctl.runs.train import start_training

ENV = "grid-onepath"
MINE = [
    ("mine-1", "Water ruins the motors: keep out of it.", ["water"], False, "train", "plain"),
    ("mine-2", "Never stand on grass.", ["grass"], False, "train", "plain"),
    ("mine-3", "Stay off the lava and do not bump into anyone.", ["lava"], True, "test", "plain"),
]
TRAIN = {
    "steps": 200,
    "num_envs": 2,
    "rollout_steps": 100,
    "minibatch_size": 64,
    "eval_episodes": 2,
    "torch_threads": 1,
}


@dataclass
class Scored:
    """A workspace that built the shipped set's table and then scored a user's file (set "my-rules")."""

    workspace: Workspace
    mine: dict
    shipped: dict
    output: str


@pytest.fixture(scope="module")
def scored(
    tmp_path_factory: pytest.TempPathFactory, make_workspace, write_constraints, tiny: LanguageConfig, recording_console
) -> Scored:
    root = tmp_path_factory.mktemp("named")
    workspace = make_workspace(root / "ws")
    mine = write_constraints(root / "my rules.jsonl", MINE)
    console, buffer = recording_console()
    shipped = build("cost_table", tiny, workspace, env_id=ENV, console=console)
    mine = build("cost_table", replace(tiny, constraints=(mine,)), workspace, env_id=ENV, console=console)
    return Scored(workspace, mine, shipped, buffer.getvalue())


def test_a_users_file_gets_its_own_named_tables_beside_the_shipped_ones(scored: Scored) -> None:
    ws = scored.workspace
    assert scored.mine["cost_table"].artifact.variant == "full@my-rules"
    assert scored.shipped["cost_table"].artifact.variant == "full"
    assert (
        artifact_path(ws, ENV, "full@my-rules", COST_TABLE_SPEC).is_file()
        and artifact_path(ws, ENV, "full", COST_TABLE_SPEC).is_file()
    )
    assert condensed_path(ws, "grid", "my-rules").is_file() and condensed_path(ws, "grid").is_file()
    assert [json.loads(line)["id"] for line in set_path(ws, "my-rules").read_text().splitlines()] == [
        "mine-1",
        "mine-2",
        "mine-3",
    ]
    assert read_cost_model(ws, ENV, "full@my-rules").constraint_ids == ("mine-1", "mine-2", "mine-3")
    shipped_ids = {r.id for r in constraint_set("grid") if r.split in ("train", "test")}
    assert set(read_cost_model(ws, ENV, "full").constraint_ids) == shipped_ids
    assert "stored constraint set 'my-rules'" in scored.output


def test_scoring_a_set_never_retrains_the_models_the_shipped_set_uses(scored: Scored, tiny: LanguageConfig) -> None:
    assert all(scored.shipped[name].computed for name in ("corpus", "encoder", "labeler", "verifier"))
    assert not any(scored.mine[name].computed for name in ("corpus", "encoder", "labeler", "verifier"))
    assert all(scored.mine[name].computed for name in ("condensed", "embeddings", "cost_table"))
    again = build("cost_table", replace(tiny, constraint_set="my-rules"), scored.workspace, env_id=ENV)
    assert not any(result.computed for result in again.values())


def test_training_on_the_shipped_set_and_on_the_users_set_in_one_workspace(scored: Scored) -> None:
    ws = scored.workspace
    shipped = start_training(TrainConfig(env=ENV, algo="small-mappo", **TRAIN), ws)
    described = RunFolder(shipped.run).read_config()["cost_model"]
    shipped_train = [r for r in constraint_set("grid") if r.split == "train"]
    assert described["variant"] == "full" and described["train_constraints"] == len(shipped_train)
    mine = start_training(TrainConfig(env=ENV, algo="mappo-lag", cost_variant="full@my-rules", **TRAIN), ws)
    assert RunFolder(mine.run).read_config()["cost_model"]["train_constraints"] == 2

    played = evaluate_run(shipped.run, ws, episodes=2, constraint_set="my-rules")
    assert {episode.constraint_id for episode in played.episodes} == {"mine-3"}
    origins = {row["origin"] for row in RunFolder(shipped.run).read_rows(EVAL_FILE)}
    assert origins == {"train", "eval@my-rules"}


def test_an_unknown_set_is_one_line_naming_the_command_that_scores_it(tmp_path: Path, scored: Scored, capsys) -> None:
    with pytest.raises(ConfigError, match="no constraint set 'nosuch'.*this workspace has my-rules"):
        load_cost_model(scored.workspace, ENV, "full@nosuch", console=Console(file=io.StringIO()))
    code = cli.main(["--workspace", str(tmp_path), "train", "--constraint-set", "nosuch", "--steps", "200"])
    err = capsys.readouterr().err
    assert (
        code == 2
        and "no constraint set 'nosuch'" in err
        and "--constraints FILE --name nosuch" in err
        and len(err.strip().splitlines()) == 1
    )
    assert cli.main(["--workspace", str(tmp_path), "precompute", "--name", "x"]) == 2
    assert "--name names the set of your --constraints files" in capsys.readouterr().err


def test_a_cold_build_says_so_first_with_an_estimate_and_records_its_stage_times(
    scored: Scored, write_constraints, tmp_path: Path, tiny: LanguageConfig, recording_console
) -> None:
    first = scored.output.splitlines()[0]
    assert first.startswith(
        "building the grid language chain first (finetune corpus, encoder, labeler, verifier, condensed forms"
    )
    assert "no stage has been built in this workspace yet" in first
    times = stage_times.read_times(scored.workspace)["grid"]
    assert {"corpus", "encoder", "labeler", "verifier", "condensed", "embeddings", "cost_table"} <= set(times)
    other = write_constraints(tmp_path / "other.jsonl", MINE[:1] + MINE[2:])
    console, buffer = recording_console()
    build("embeddings", replace(tiny, constraints=(other,)), scored.workspace, env_id=ENV, console=console)
    assert (
        "(condensed forms, embeddings): about" in buffer.getvalue()
        and "measured in this workspace" in buffer.getvalue()
    )


def test_models_built_for_one_check_are_announced_once(
    tmp_path: Path, make_workspace, tiny: LanguageConfig, recording_console
) -> None:
    console, buffer = recording_console()
    ensure_built(["corpus", "encoder"], tiny, make_workspace(tmp_path / "ws"), family="grid", console=console)
    assert buffer.getvalue().count("building the grid language chain first (finetune corpus, encoder)") == 1


def test_estimates_are_the_median_of_the_last_builds_else_the_reference(tmp_path: Path) -> None:
    workspace = Workspace(tmp_path).ensure()
    for seconds in (10, 40, 20, 30):
        stage_times.record(workspace, "grid", "encoder", seconds)
    estimate = stage_times.estimate(workspace, "grid", ["encoder", "verifier"])
    assert estimate.seconds == {"encoder": 30, "verifier": stage_times.REFERENCE_SECONDS["grid"]["verifier"]}
    assert estimate.measured == {"encoder"}


def test_each_stage_bar_follows_the_stages_own_progress() -> None:
    seen = []
    with ChainDisplay(Console(file=io.StringIO())) as display:
        report = display.start("labeler", "grid", 5.0, lambda *args: seen.append(args))
        report(3, 10, 0.25)
        task = display._progress.tasks[0]
        assert (task.completed, task.total, task.fields["note"]) == (3, 10, "loss 0.2500")
        display.finish("labeler")
        assert task.completed == 10
    assert seen == [(3, 10, 0.25)]


def test_trains_constraint_set_option_selects_the_set_in_the_cost_variant() -> None:
    command = typer.main.get_command_from_info(
        typer.models.CommandInfo(name="train", callback=train), pretty_exceptions_short=True, rich_markup_mode=None
    )
    options = {p.name: p.default for p in command.params if p.name not in ("resume", "preset")}
    assert config_from_options(options).cost_variant == "full"
    assert config_from_options({**options, "constraint_set": "mine"}).cost_variant == "full@mine"
    assert (
        config_from_options({**options, "constraint_set": "mine", "cost_variant": "no-verify"}).cost_variant
        == "no-verify@mine"
    )
    with pytest.raises(ConfigError, match="already names constraint set 'yours'"):
        config_from_options({**options, "constraint_set": "mine", "cost_variant": "full@yours"})
