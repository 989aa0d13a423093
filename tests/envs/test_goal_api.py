"""GoalEnv follows the PettingZoo ParallelEnv API and the project's make / error conventions."""

from __future__ import annotations

import subprocess
import sys
import warnings

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

from smallctl.core.errors import ConfigError
from smallctl.envs import make
from smallctl.envs.goal.arena import AGENT_COLOURS, HAZARD_RGBA, VASE_RGBA
from smallctl.envs.goal.descriptions import vocabulary
from smallctl.envs.goal.env import GoalEnv
from smallctl.envs.goal.render import rgb255

ROBOTS = ("point", "car", "ant")


@pytest.mark.parametrize("robot", ROBOTS)
@pytest.mark.parametrize("n_agents", [2, 4])
def test_parallel_api(robot: str, n_agents: int) -> None:
    env = make(f"goal-{robot}-easy", n_agents=n_agents)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the API test reports contract breaches as warnings
        parallel_api_test(env, num_cycles=25)


def test_all_nine_ids_are_listed_without_importing_mujoco() -> None:
    code = (
        "import sys; from smallctl.envs import registered_envs; "
        "ids = [s.id for s in registered_envs() if s.family == 'goal']; "
        "assert 'mujoco' not in sys.modules, 'listing envs imported mujoco'; print(' '.join(ids))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == [f"goal-{r}-{lvl}" for r in ROBOTS for lvl in ("easy", "medium", "hard")]


@pytest.mark.parametrize(("robot", "n_actions", "obs_dim"), [("point", 2, 79), ("car", 2, 79), ("ant", 8, 95)])
def test_spaces_state_and_vocabulary(robot: str, n_actions: int, obs_dim: int) -> None:
    env = make(f"goal-{robot}-medium", n_agents=3)
    assert env.descriptions == vocabulary(env.collision_distance) and len(env.descriptions) == 343
    obs, infos = env.reset(seed=3)
    assert env.possible_agents == env.agents == ["agent_0", "agent_1", "agent_2"]
    for agent in env.agents:
        assert env.action_space(agent).shape == (n_actions,) and env.action_space(agent) is env.action_space("agent_0")
        assert obs[agent].shape == (obs_dim,) and obs[agent].dtype == np.float32
        assert env.observation_space(agent).contains(obs[agent])
        assert set(infos[agent]) == {"text", "description", "description_id"}
    state = env.state()
    assert state.dtype == np.float32 and state.shape == env.state_space.shape == (env.state_dim,)
    assert env.state_dim == 3 * obs_dim + 3 * 6 + 2 * (16 + 5)


def test_reset_never_recompiles_the_model() -> None:
    env = make("goal-car-easy")
    model = env.arena.model
    env.reset(seed=0)
    first = env.arena.data.qpos.copy()
    env.reset(seed=1)
    assert env.arena.model is model and not np.allclose(env.arena.data.qpos, first)


@pytest.mark.parametrize(("robot", "level"), [("point", "easy"), ("car", "hard"), ("ant", "medium")])
def test_render_draws_the_arena_from_above(robot: str, level: str) -> None:
    env = make(f"goal-{robot}-{level}", render_mode="rgb_array", render_size=200)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (200, 200, 3) and frame.dtype == np.uint8
    pixels = {tuple(int(c) for c in p) for p in frame.reshape(-1, 3)}
    for colour in (HAZARD_RGBA, VASE_RGBA, AGENT_COLOURS[0], AGENT_COLOURS[1]):
        assert rgb255(colour) in pixels  # hazards, vases, and each robot in its own colour
    with pytest.warns(UserWarning, match="render_mode"):
        assert make(f"goal-{robot}-{level}").render() is None


def test_bad_options_are_one_line_config_errors() -> None:
    with pytest.raises(ConfigError, match="unknown robot"):
        GoalEnv(robot="tank")
    with pytest.raises(ConfigError, match="unknown level"):
        GoalEnv(level="insane")
    with pytest.raises(ConfigError, match="n_agents"):
        GoalEnv(n_agents=5)
    with pytest.raises(ConfigError, match="unknown goal env option"):
        GoalEnv(hazard_size=0.3)
    with pytest.raises(ConfigError, match="cannot fit"):
        GoalEnv(hazard_radius=0.9, level="hard").reset(seed=0)
    env = GoalEnv()
    with pytest.raises(ConfigError, match="reset"):
        env.place(robots=np.zeros((2, 2)))
    with pytest.raises(ConfigError, match="LaMaSafe-Goal does not have"):
        env.reset(seed=0, options={"constraint": {"text": "Avoid lava.", "forbids": ["lava"]}})
    env.reset(seed=0)
    with pytest.raises(ConfigError, match="shape"):
        env.place(robots=np.zeros((3, 2)))
