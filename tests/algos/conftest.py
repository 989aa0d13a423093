"""Fixtures for the learner tests: random rollouts."""

import gymnasium as gym
import numpy as np
import pytest
import torch

from smallctl.rl.algos.buffer import RolloutBuffer


def _random_rollout(
    *, steps=8, envs=5, agents=2, obs_dim=6, state_dim=7, constraints=3, discrete=True, with_cost=True, seed=0
):
    """A filled RolloutBuffer with random data, episode ends, truncations and inactive agents."""
    rng = np.random.default_rng(seed)
    space = gym.spaces.Discrete(3) if discrete else gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
    buffer = RolloutBuffer(
        steps=steps,
        num_envs=envs,
        n_agents=agents,
        obs_dim=obs_dim,
        state_dim=state_dim,
        action_shape=() if discrete else (2,),
        action_dtype=np.int64 if discrete else np.float32,
        with_cost=with_cost,
    )
    buffer.obs[:] = rng.normal(size=buffer.obs.shape)
    buffer.state[:] = rng.normal(size=buffer.state.shape)
    buffer.rows[:] = rng.integers(constraints, size=buffer.rows.shape)
    buffer.actions[:] = (
        rng.integers(3, size=buffer.actions.shape) if discrete else rng.normal(size=buffer.actions.shape)
    )
    buffer.log_prob[:] = np.log(1 / 3) if discrete else -2.0
    buffer.reward[:] = rng.normal(size=buffer.reward.shape)
    if with_cost:
        buffer.cost[:] = rng.random(buffer.cost.shape) < 0.3
    buffer.active[:] = rng.random(buffer.active.shape) < 0.8
    buffer.done[:] = rng.random(buffer.done.shape) < 0.15
    buffer.truncated[:] = buffer.done & (rng.random(buffer.done.shape) < 0.5)
    buffer.terminated[:] = buffer.active & (rng.random(buffer.active.shape) < 0.1)
    buffer.final_state[:] = rng.normal(size=buffer.final_state.shape)
    buffer.last_state[:] = rng.normal(size=buffer.last_state.shape)
    buffer.last_rows[:] = rng.integers(constraints, size=envs)
    embeddings = torch.as_tensor(rng.normal(size=(constraints, 4)), dtype=torch.float32)
    return buffer, space, embeddings


@pytest.fixture(autouse=True)
def one_torch_thread():
    """Tiny tensors run fastest on one thread (and the test machine's cores are shared)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture
def random_rollout():
    """``random_rollout(**sizes) -> (buffer, action_space, embeddings)``."""
    return _random_rollout
