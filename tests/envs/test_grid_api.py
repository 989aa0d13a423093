"""GridEnv follows the PettingZoo ParallelEnv API and the project's make / error conventions."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

from smallctl.core.errors import ConfigError
from smallctl.envs import make
from smallctl.envs.grid.descriptions import DESCRIPTIONS, vocabulary
from smallctl.envs.grid.env import GridEnv

IDS = ("grid-random", "grid-onepath")


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("n_agents", [2, 4])
def test_parallel_api(env_id: str, n_agents: int) -> None:
    env = make(env_id, n_agents=n_agents)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the API test reports contract breaches as warnings
        parallel_api_test(env, num_cycles=400)


@pytest.mark.parametrize("env_id", IDS)
def test_pettingzoo_seed_test(env_id: str) -> None:
    parallel_seed_test(lambda: make(env_id, n_agents=3))


@pytest.mark.parametrize("env_id", IDS)
def test_spaces_shapes_and_vocabulary_before_reset(env_id: str) -> None:
    env = make(env_id, n_agents=3)
    assert env.possible_agents == ["agent_0", "agent_1", "agent_2"]
    assert env.descriptions == vocabulary() == DESCRIPTIONS
    obs, infos = env.reset(seed=1)
    assert len({id(env.observation_space(a)) for a in env.agents}) == 3
    assert all(env.observation_space(a) is env.observation_space(a) for a in env.agents)
    assert all(env.action_space(a).n == 3 for a in env.agents)
    for i, agent in enumerate(env.agents):
        assert obs[agent].dtype == np.float32 and env.observation_space(agent).contains(obs[agent])
        if env_id == "grid-onepath":  # and the agent's route figures
            assert set(infos[agent]) == {"text", "description", "description_id", "layout"}
            assert infos[agent]["layout"] == env.layout_figures[i].as_dict()
        else:
            assert set(infos[agent]) == {"text", "description", "description_id"} and env.layout_figures == ()
    state = env.state()
    assert state.dtype == np.float32 and env.state_space.contains(state)
    assert env.state_space.shape[0] == env.width * env.height * 3 + 3 * 6 + 1


def test_observation_shape_is_the_same_for_every_layout_and_team_size() -> None:
    shapes = {make(env_id, n_agents=n).observation_space("agent_0").shape for env_id in IDS for n in (1, 2, 4)}
    assert shapes == {(7 * 7 * 3 + 4 + 6,)}


@pytest.mark.parametrize(("env_id", "size"), [("grid-random", 14), ("grid-onepath", 8)])
def test_render_draws_the_whole_grid(env_id: str, size: int) -> None:
    env = make(env_id, n_agents=4, render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (size * 32, size * 32, 3) and frame.dtype == np.uint8
    # Each agent's colour appears (its triangle), e.g. pure red for agent_0 and yellow for agent_2.
    pixels = {tuple(p) for p in frame.reshape(-1, 3)}
    assert (255, 0, 0) in pixels and (255, 255, 0) in pixels and (112, 39, 195) in pixels
    with pytest.warns(UserWarning, match="render_mode"):
        assert make(env_id).render() is None


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"n_agents": 5}, "n_agents"),
        ({"n_agents": 0}, "n_agents"),
        ({"layout": "maze"}, "unknown grid layout"),
        ({"layout": "random", "layout_seed": 3}, "layout_seed applies to grid-onepath only"),
        ({"layout": "onepath", "layout_seed": -1}, "layout_seed"),
        ({"render_mode": "human"}, "render_mode"),
        ({"max_steps": 0}, "max_steps"),
    ],
)
def test_bad_options_give_one_line_errors(kwargs: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        GridEnv(**kwargs)


def test_bad_constraint_and_seed_give_one_line_errors() -> None:
    env = GridEnv()
    with pytest.raises(ConfigError, match="text"):
        env.reset(seed=0, options={"constraint": {"forbids": ["lava"]}})
    with pytest.raises(ConfigError, match="not grid tiles"):
        env.reset(seed=0, options={"constraint": {"text": "mind the vases", "forbids": ["vase"]}})
    with pytest.raises(ConfigError, match="seed"):
        env.reset(seed=-3)


def test_constraint_from_options_or_drawn_from_the_seed() -> None:
    env = GridEnv()
    env.reset(seed=0, options={"constraint": {"text": "Avoid the grass.", "forbids": ["grass"], "collisions": False}})
    assert env.constraint.forbids == ("grass",) and not env.constraint.collisions
    drawn = set()
    for seed in range(40):
        env.reset(seed=seed)
        drawn.add(env.constraint.id)
        again = GridEnv()
        again.reset(seed=seed)
        assert again.constraint == env.constraint
    assert len(drawn) > 1


def test_step_rejects_bad_actions() -> None:
    env = GridEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="no action"):
        env.step({"agent_0": 0})
    with pytest.raises(ValueError, match="forward"):
        env.step({"agent_0": 3, "agent_1": 0})
