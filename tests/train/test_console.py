"""The console of train and eval shows only the costs that apply: the env's declared parts, ĉ only for SMALL."""

import pytest
from rich.console import Console

from smallctl.app import cli
from smallctl.app.commands.train import _summary
from smallctl.core.workspace import Workspace
from smallctl.rl.algos.config import TrainConfig
from smallctl.rl.applicable import cost_metrics, episode_metrics
from smallctl.runs.train import start_training

TINY = {"num_envs": 2, "rollout_steps": 100, "minibatch_size": 64, "eval_episodes": 2, "torch_threads": 1}
SPREAD = ["--env", "mpe2.simple_spread_v4:parallel_env", "--env-kwargs", '{"N": 2, "max_cycles": 10}']


def _text(renderable) -> str:
    console = Console(record=True, width=250)
    console.print(renderable)
    return console.export_text()


def test_cost_columns_come_from_the_env_and_the_algorithm():
    assert cost_metrics("grid-onepath", "mappo-lag") == ("cost", "cost_hazard", "cost_collision")
    assert cost_metrics("goal-point-easy", "small-happo") == (
        "cost",
        "cost_hazard",
        "cost_vase",
        "cost_collision",
        "cost_predicted",
    )
    assert episode_metrics("mpe2.simple_spread_v4:parallel_env", "happo") == (
        "reward",
        "cost",
        "violation_rate",
        "length",
    )


@pytest.mark.parametrize(
    ("algo", "shown", "hidden"),
    [
        ("mappo-lag", ["gt hazard", "gt collision"], ["predicted cost", "gt vase"]),
        ("small-mappo", ["gt hazard", "predicted cost"], ["gt vase"]),
    ],
)
def test_the_end_of_run_table_of_a_grid_run(tmp_path, shortcut_env, cost_model_for, algo, shown, hidden):
    config = TrainConfig(env=shortcut_env, algo=algo, steps=200, **TINY)
    text = _text(_summary(start_training(config, Workspace(tmp_path), cost_model=cost_model_for(shortcut_env))))
    assert all(header in text for header in shown) and not any(header in text for header in hidden)
    assert "nan" not in text


def test_train_and_eval_of_an_env_without_declared_cost_parts_print_no_nan(tmp_path, capsys):
    ws = ["--workspace", str(tmp_path)]
    small = ["--num-envs", "2", "--rollout-steps", "100", "--minibatch-size", "64", "--torch-threads", "1"]
    assert cli.main([*ws, "train", *SPREAD, "--algo", "mappo-lag", "--steps", "200", *small]) == 0
    (run_dir,) = (tmp_path / "runs").iterdir()
    assert cli.main([*ws, "eval", str(run_dir), "--episodes", "2"]) == 0
    out = capsys.readouterr().out
    assert "gt cost" in out and "violation rate" in out
    for absent in ("nan", "predicted cost", "gt vase", "gt hazard", "gt collision", "hazard + vase"):
        assert absent not in out, absent
