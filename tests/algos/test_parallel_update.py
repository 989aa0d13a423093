"""Updating the critics on a second thread gives exactly the sequential update's result."""

from dataclasses import asdict

import numpy as np
import pytest
import torch

from smallctl.rl.algos.config import TrainConfig
from smallctl.rl.algos.happo import HAPPO
from smallctl.rl.algos.mappo import MAPPO


@pytest.mark.parametrize("cls,algo", [(MAPPO, "mappo-lag"), (HAPPO, "happo-lag"), (MAPPO, "mappo")])
def test_parallel_and_sequential_updates_are_identical(random_rollout, cls, algo):
    buffer, space, embeddings = random_rollout(steps=16, envs=6, agents=2, with_cost=algo.endswith("lag"))
    results = []
    for parallel in (False, True):
        torch.manual_seed(0)
        config = TrainConfig(algo=algo, minibatch_size=16, ppo_epochs=2, torch_threads=1, parallel_update=parallel)
        learner = cls(config, n_agents=2, obs_dim=6, state_dim=7, action_space=space, embeddings=embeddings)
        generator = torch.Generator().manual_seed(3)
        stats = [learner.update(buffer.rollout(), np.array([1.0, 2.0]), generator) for _ in range(2)]
        results.append((learner.state_dict(), learner.optimizer_state(), stats, generator.get_state()))
    (state_a, opt_a, stats_a, gen_a), (state_b, opt_b, stats_b, gen_b) = results
    assert state_a.keys() == state_b.keys() and all(torch.equal(state_a[k], state_b[k]) for k in state_a)
    assert torch.equal(gen_a, gen_b)
    for a, b in zip(stats_a, stats_b):
        assert str(asdict(a)) == str(asdict(b))  # the same numbers (NaN included)
    assert opt_a["critics"]["reward"]["state"][0]["exp_avg"].abs().sum() > 0  # the critics did train
