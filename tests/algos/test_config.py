"""The training config: paper defaults, documented fields, and CLI defaults that agree."""

import dataclasses
import json

import pytest
import typer.main

from smallctl.app.commands.train import config_from_options, train
from smallctl.core.errors import ConfigError
from smallctl.rl.algos.config import ALGOS, PRESETS, TrainConfig, algo_spec

PAPER_TABLE_2 = {
    "hidden": 64,
    "gamma": 0.95,
    "ppo_epochs": 5,
    "actor_lr": 9e-5,
    "critic_lr": 3e-4,
    "minibatch_size": 1024,
    "rollout_steps": 100,
    "eval_interval": 1000,
    "eval_episodes": 10,
    "lambda_init": 0.78,
    "lambda_lr": 1e-5,
}
"""The SMALL paper's Table 2, as TrainConfig fields."""


def test_the_paper_preset_is_table_2_with_the_first_multiplier_update():
    c = TrainConfig.from_preset("paper")
    assert {name: getattr(c, name) for name in PAPER_TABLE_2} == PAPER_TABLE_2
    assert (c.adv_norm, c.cost_adv_norm, c.penalty_scaling, c.lambda_update, c.pid_kp, c.pid_kd, c.cost_limit) == (
        True,
        "combined",
        False,
        "pid",
        0.0,
        0.0,
        0.0,
    )
    assert c.lambda_max == 100.0  # no bound λ reaches at lr 1e-5
    assert TrainConfig.from_preset("paper", lambda_lr=0.5).lambda_lr == 0.5  # overrides win
    assert set(PRESETS["paper"]) >= set(PAPER_TABLE_2)


def test_the_defaults_are_table_2_except_the_multiplier_update_and_the_input_norm():
    c, paper = TrainConfig(), TrainConfig.from_preset("paper")
    # As the config module documents them.
    assert (
        c.cost_adv_norm,
        c.penalty_scaling,
        c.lambda_update,
        c.lambda_init,
        c.lambda_lr,
        c.lambda_max,
        c.cost_limit,
    ) == ("standard", True, "adam", 0.0, 0.035, 10.0, 0.0)  # cost_limit: the default env grid-onepath's own budget
    assert (c.obs_norm, paper.obs_norm) == ("running", "layer")
    assert TrainConfig.from_preset("default") == c
    differ = {f.name for f in dataclasses.fields(TrainConfig) if getattr(c, f.name) != getattr(paper, f.name)}
    assert differ <= LAGRANGIAN_FIELDS | {"obs_norm"}, differ - LAGRANGIAN_FIELDS
    assert (c.hidden, c.gamma, c.ppo_epochs, c.actor_lr, c.critic_lr, c.minibatch_size, c.rollout_steps, c.clip) == (
        64,
        0.95,
        5,
        9e-5,
        3e-4,
        1024,
        100,
        0.2,
    )


LAGRANGIAN_FIELDS = {
    "cost_adv_norm",
    "penalty_scaling",
    "lambda_update",
    "lambda_init",
    "lambda_lr",
    "pid_kp",
    "pid_kd",
    "lambda_max",
    "cost_limit",
}
"""The fields only the Lagrangian algorithms read: the only ones the default departs from the paper in."""


def test_presets_from_the_command_line(tmp_path):
    command = typer.main.get_command_from_info(
        typer.models.CommandInfo(name="train", callback=train), pretty_exceptions_short=True, rich_markup_mode=None
    )
    options = {p.name: p.default for p in command.params if p.name not in ("resume", "preset")}
    assert config_from_options(options, preset="paper", given=frozenset()) == TrainConfig.from_preset("paper")
    given = config_from_options({**options, "lambda_lr": 0.02}, preset="paper", given=frozenset({"lambda_lr"}))
    assert given == TrainConfig.from_preset("paper", lambda_lr=0.02)
    assert config_from_options(options, given=frozenset()) == TrainConfig()
    with pytest.raises(ConfigError, match="unknown preset 'papr'"):
        config_from_options(options, preset="papr", given=frozenset())


def test_every_field_is_documented():
    for f in dataclasses.fields(TrainConfig):
        assert len(f.metadata.get("help", "")) > 10, f.name


def test_cli_options_have_the_dataclass_defaults():
    command = typer.main.get_command_from_info(
        typer.models.CommandInfo(name="train", callback=train), pretty_exceptions_short=True, rich_markup_mode=None
    )
    options = {p.name: p for p in command.params}
    defaults = TrainConfig()
    assert options["preset"].default == "default"
    for f in dataclasses.fields(TrainConfig):
        option = options[f.name]
        expected = getattr(defaults, f.name)
        if f.name == "cost_limit":  # None on the command line: the env's own, resolved by the config
            assert option.default is None and f.default is None and expected == 0.0
        elif f.name == "env_kwargs":
            assert json.loads(option.default) == expected
        else:
            assert option.default == expected, f.name
        assert option.help == f.metadata["help"]
        if isinstance(expected, bool):
            assert option.secondary_opts == [f"--no-{f.name.replace('_', '-')}"]


def test_six_algorithms_and_their_costs():
    assert list(ALGOS) == ["mappo", "happo", "mappo-lag", "happo-lag", "small-mappo", "small-happo"]
    assert algo_spec("small-happo").backbone == "happo" and algo_spec("small-happo").cost == "predicted"
    assert algo_spec("mappo-lag").cost == "ground-truth" and not algo_spec("mappo").lagrangian


def test_bad_values_are_one_line_config_errors():
    with pytest.raises(ConfigError, match="unknown algorithm 'ppo'"):
        TrainConfig(algo="ppo")
    with pytest.raises(ConfigError, match="--num-envs must be at least 1"):
        TrainConfig(num_envs=0)
    with pytest.raises(ConfigError, match=r"--cost-gamma must be in \(0, 1\], not 0.0"):
        TrainConfig(cost_gamma=0.0)
    with pytest.raises(ConfigError, match=r"--cost-gae-lambda must be in \[0, 1\], not 1.5"):
        TrainConfig(cost_gae_lambda=1.5)


def test_derived_sizes():
    c = TrainConfig(steps=1001, num_envs=5, rollout_steps=100)
    assert c.batch_steps == 500 and c.iterations == 3
    assert TrainConfig.from_dict(c.as_dict()) == c


def test_the_cost_budget_defaults_to_the_envs_own_and_is_recorded():
    onepath = TrainConfig(env="grid-onepath", algo="mappo-lag")
    assert (
        onepath.cost_limit == 0.0 and TrainConfig(env="grid-random", algo="mappo-lag").cost_limit == 3.0
    )  # 1% of 300 steps
    assert TrainConfig(env="goal-point-hard", algo="mappo-lag").cost_limit == 10.0  # 1% of 1000 steps
    assert TrainConfig(env="grid-onepath", algo="mappo-lag", cost_limit=2.0).cost_limit == 2.0
    assert onepath.as_dict()["cost_limit"] == 0.0 and TrainConfig.from_dict(onepath.as_dict()) == onepath
