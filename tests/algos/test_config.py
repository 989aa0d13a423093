"""The training config: paper defaults, documented fields, and CLI defaults that agree."""

import dataclasses
import json

import pytest
import typer.main

from smallctl.algos.config import ALGOS, TrainConfig, algo_spec
from smallctl.commands.train import train
from smallctl.errors import ConfigError


def test_defaults_are_the_papers_table_2():
    c = TrainConfig()
    assert (c.hidden, c.gamma, c.ppo_epochs, c.actor_lr, c.critic_lr, c.minibatch_size) == (64, 0.95, 5, 9e-5, 3e-4, 1024)
    assert (c.rollout_steps, c.eval_interval, c.eval_episodes, c.lambda_init, c.lambda_lr, c.clip) == (100, 1000, 10, 0.78, 1e-5, 0.2)


def test_every_field_is_documented():
    for f in dataclasses.fields(TrainConfig):
        assert len(f.metadata.get("help", "")) > 10, f.name


def test_cli_options_have_the_dataclass_defaults():
    command = typer.main.get_command_from_info(
        typer.models.CommandInfo(name="train", callback=train), pretty_exceptions_short=True, rich_markup_mode=None
    )
    options = {p.name: p for p in command.params}
    defaults = TrainConfig()
    for f in dataclasses.fields(TrainConfig):
        option = options[f.name]
        expected = getattr(defaults, f.name)
        if f.name == "env_kwargs":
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


def test_derived_sizes():
    c = TrainConfig(steps=1001, num_envs=5, rollout_steps=100)
    assert c.batch_steps == 500 and c.iterations == 3
    assert TrainConfig.from_dict(c.as_dict()) == c
