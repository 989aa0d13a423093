"""Truncated episodes bootstrap from the value of the state they really ended in.

Both batched forms reset ended episodes at once, so the state after the last step belongs to
the next episode. The trainer must bootstrap a truncated episode from V(s_T), the state it
ended in (``BatchStep.final_state``), not from V(s_{T-1}) or the next episode's first state.
The check: replay the rollout's first episodes in the ParallelEnv to get each s_T, and compare
the advantages ``Critics.targets`` computes with r + gamma V(s_T) - V(s_{T-1}), computed directly.
"""

import copy
from dataclasses import replace

import numpy as np
import pytest
import torch

from smallctl.envs import make
from smallctl.rl.algos.config import TrainConfig
from smallctl.rl.train.trainer import Trainer

MAX_STEPS = 20


def _first_episode_ends(trainer: Trainer, seeds: np.ndarray, picks: np.ndarray) -> list[tuple[int, int, np.ndarray]]:
    """(t, b, s_T) of every env's first episode, replayed in GridEnv with the rollout's actions."""
    buffer, ends = trainer.buffer, []
    for b in range(trainer.config.num_envs):
        mirror = make("grid-onepath", n_agents=2, max_steps=MAX_STEPS)
        mirror.reset(seed=int(seeds[b]), options={"constraint": trainer.env.constraints[picks[b]]})
        for t in range(buffer.reward.shape[0]):
            live = list(mirror.agents)
            mirror.step({a: int(buffer.actions[t, b, i]) for i, a in enumerate(mirror.possible_agents) if a in live})
            if not mirror.agents:
                assert buffer.done[t, b]
                ends.append((t, b, mirror.state()))
                break
    return ends


@pytest.mark.parametrize(("native", "cost_gamma"), [(True, None), (False, None), (True, 0.8)])
def test_truncated_episodes_bootstrap_from_the_true_final_state(cost_model_for, native, cost_gamma):
    config = TrainConfig(
        env="grid-onepath",
        algo="mappo-lag",
        seed=4,
        num_envs=6,
        rollout_steps=2 * MAX_STEPS + 5,
        minibatch_size=64,
        native_batch=native,
        env_kwargs={"max_steps": MAX_STEPS},
        torch_threads=1,
        cost_gamma=cost_gamma,
    )
    trainer = Trainer(config, cost_model_for("grid-onepath"))
    env = trainer.env
    seeds, picks = (env.episode_seeds, env.constraint_index) if native else (env._seeds, env._constraint)
    seeds, picks = seeds.copy(), picks.copy()
    trainer.collect_rollout()
    rollout = trainer.buffer.rollout()
    truncations = [
        (t, b, final) for t, b, final in _first_episode_ends(trainer, seeds, picks) if rollout.truncated[t, b]
    ]
    assert len(truncations) >= 3

    critics, gamma = trainer.learner.critics, config.gamma
    t_idx = torch.tensor([t for t, _, _ in truncations])
    b_idx = torch.tensor([b for _, b, _ in truncations])
    rows = rollout.rows[t_idx, b_idx]
    with torch.no_grad():  # before targets(), which moves the value normalisers

        def values(states):
            states = torch.as_tensor(np.asarray(states), dtype=torch.float32)
            return (
                critics.reward_norm.denormalize(critics.reward(states, rows)[:, 0]),
                critics.cost_norm.denormalize(critics.cost(states, rows)),
            )

        v_final, c_final = values([final for _, _, final in truncations])
        v_last, c_last = values(rollout.state[t_idx, b_idx])
    expected = rollout.reward[t_idx, b_idx] + gamma * v_final - v_last
    cost_gamma = gamma if cost_gamma is None else cost_gamma  # the cost critics' own discount, when given
    expected_cost = rollout.cost[t_idx, b_idx] + cost_gamma * c_final - c_last
    # The test can tell: the step's start state (the old stand-in) has another value, for some of
    # the cut-off steps at least (two different states can be worth nearly the same).
    assert (v_final - v_last).abs().max() > 1e-4

    targets = critics.targets(rollout)
    torch.testing.assert_close(targets.reward_adv[t_idx, b_idx], expected, rtol=1e-5, atol=1e-6)
    # Each cost critic likewise, for the agents still acting when the episode was cut off.
    acting = rollout.active[t_idx, b_idx] & ~rollout.terminated[t_idx, b_idx]
    assert acting.any()
    torch.testing.assert_close(targets.cost_adv[t_idx, b_idx][acting], expected_cost[acting], rtol=1e-5, atol=1e-6)


def test_the_cost_gae_lambda_reaches_the_cost_advantages_only(cost_model_for):
    config = TrainConfig(
        env="grid-onepath", algo="mappo-lag", seed=4, num_envs=6, rollout_steps=30, minibatch_size=64, torch_threads=1
    )
    trainer = Trainer(config, cost_model_for("grid-onepath"))
    trainer.collect_rollout()
    rollout = trainer.buffer.rollout()
    default, one_step = (copy.deepcopy(trainer.learner.critics) for _ in range(2))  # targets() moves the normalisers
    one_step.config = replace(config, cost_gae_lambda=0.0)
    a, b = default.targets(rollout), one_step.targets(rollout)
    torch.testing.assert_close(a.reward_adv, b.reward_adv)
    assert not torch.allclose(a.cost_adv, b.cost_adv)
