"""HAPPO's sequential update and its compounding factor M, and MAPPO's shared update."""

import numpy as np
import torch

from smallctl.rl.algos.config import TrainConfig
from smallctl.rl.algos.happo import HAPPO, compound_factor
from smallctl.rl.algos.lagrange import adam_lagrange_update, pid_lagrange_update
from smallctl.rl.algos.mappo import MAPPO


def _learner(cls, algo, space, embeddings, agents=3, **fields):
    config = TrainConfig(
        **{"algo": algo, "minibatch_size": 16, "ppo_epochs": 3, "actor_lr": 3e-3, "torch_threads": 1, **fields}
    )
    return cls(config, n_agents=agents, obs_dim=6, state_dim=7, action_space=space, embeddings=embeddings)


def test_compound_factor_multiplies_ratios_of_active_agents_only():
    factor = torch.tensor([2.0, 2.0, 2.0])
    new = torch.tensor([-1.0, -1.0, -1.0])
    old = torch.tensor([-1.5, -0.5, -9.0])
    active = torch.tensor([True, True, False])
    expected = torch.tensor([2.0 * torch.exp(torch.tensor(0.5)), 2.0 * torch.exp(torch.tensor(-0.5)), 2.0])
    torch.testing.assert_close(compound_factor(factor, new, old, active), expected)


def test_each_agents_factor_is_the_product_of_the_earlier_agents_ratios(random_rollout):
    torch.manual_seed(0)
    buffer, space, embeddings = random_rollout(agents=3, with_cost=False)
    learner = _learner(HAPPO, "happo", space, embeddings)
    rollout = buffer.rollout()
    with torch.no_grad():  # the data was collected by the initial actors
        old = learner.actor.dist_agents(rollout.flat("obs"), rollout.flat("rows")).log_prob(rollout.flat("actions"))
        rollout.log_prob.copy_(old.reshape(rollout.log_prob.shape))
    advantages = torch.randn(rollout.steps, rollout.num_envs, 3)
    learner.update_actors(rollout, advantages, torch.Generator().manual_seed(1))

    order, factors = learner.last_order, learner.last_factors
    assert sorted(order) == [0, 1, 2]
    # Direct computation with the final actors, through the all-agents path (not the per-member one the update used).
    with torch.no_grad():
        new = learner.actor.dist_agents(rollout.flat("obs"), rollout.flat("rows")).log_prob(rollout.flat("actions"))
    old, active = rollout.flat("log_prob"), rollout.flat("active")
    ratio = torch.where(active, (new - old).exp(), torch.ones_like(new))
    assert torch.equal(factors[0], torch.ones(rollout.steps * rollout.num_envs))
    for m in range(1, 3):
        direct = torch.prod(ratio[:, order[:m]], dim=1)
        torch.testing.assert_close(factors[m], direct, rtol=1e-5, atol=1e-6)
        assert not torch.allclose(direct, torch.ones_like(direct))  # the earlier agents did move


def test_happo_draws_a_fresh_order_each_iteration(random_rollout):
    buffer, space, embeddings = random_rollout(agents=3, with_cost=False)
    learner = _learner(HAPPO, "happo", space, embeddings)
    generator = torch.Generator().manual_seed(0)
    orders = set()
    for _ in range(8):
        learner.update_actors(buffer.rollout(), torch.randn(8, 5, 3), generator)
        orders.add(tuple(learner.last_order))
    assert len(orders) > 1


def test_mappo_has_one_shared_actor_and_happo_one_per_agent(random_rollout):
    _, space, embeddings = random_rollout(with_cost=False)
    assert _learner(MAPPO, "mappo", space, embeddings).actor.members == 1
    assert _learner(HAPPO, "happo", space, embeddings).actor.members == 3
    assert len(_learner(HAPPO, "happo", space, embeddings).actor_opts) == 3


def test_lagrangian_update_learns_cost_critics_and_moves_lambda(random_rollout):
    buffer, space, embeddings = random_rollout(agents=2, with_cost=True)
    costs = np.array([9.0, 0.0])
    for cls, algo, update in (
        (MAPPO, "mappo-lag", "adam"),
        (HAPPO, "small-happo", "adam"),
        (HAPPO, "happo-lag", "pid"),
    ):
        learner = _learner(
            cls, algo, space, embeddings, agents=2, lambda_init=0.5, cost_limit=5.0, lambda_update=update, pid_kp=0.05
        )  # the budget lies between the two costs
        stats = learner.update(buffer.rollout(), mean_episode_cost=costs, generator=torch.Generator().manual_seed(0))
        assert learner.critics.cost is not None and len(learner.critics.cost.net.members) == 2
        c = learner.config
        if update == "adam":
            expected = adam_lagrange_update(
                np.full(2, c.lambda_init),
                np.zeros(2),
                np.zeros(2),
                0,
                costs,
                c.cost_limit,
                lr=c.lambda_lr,
                lambda_max=c.lambda_max,
            ).lambdas
            assert learner.lambda_steps.item() == 1 and learner.lambda_moments.abs().sum() > 0
        else:
            expected = pid_lagrange_update(
                np.full(2, c.lambda_init),
                np.full(2, np.inf),
                costs,
                c.cost_limit,
                ki=c.lambda_lr,
                kp=c.pid_kp,
                kd=c.pid_kd,
                lambda_max=c.lambda_max,
            ).lambdas
        assert stats.lambdas == tuple(expected) and stats.lambdas[0] > c.lambda_init > stats.lambdas[1]
        assert torch.isfinite(
            torch.tensor([stats.actor.policy_loss, stats.critic.value_loss, stats.critic.cost_value_loss])
        ).all()


def test_the_paper_preset_moves_lambda_by_plain_gradient_ascent(random_rollout):
    buffer, space, embeddings = random_rollout(agents=2, with_cost=True)
    config = TrainConfig.from_preset("paper", algo="mappo-lag", minibatch_size=16, ppo_epochs=3, torch_threads=1)
    learner = MAPPO(config, n_agents=2, obs_dim=6, state_dim=7, action_space=space, embeddings=embeddings)
    stats = learner.update(
        buffer.rollout(), mean_episode_cost=np.array([5.0, 0.0]), generator=torch.Generator().manual_seed(0)
    )
    assert stats.lambdas == (0.78 + 1e-5 * 5.0, 0.78 - 1e-5 * 0.0)


def test_the_approx_kl_early_stop_ends_the_actor_passes(random_rollout):
    buffer, space, embeddings = random_rollout(agents=2, with_cost=False)
    for cls, algo in ((MAPPO, "mappo"), (HAPPO, "happo")):
        full = _learner(cls, algo, space, embeddings, agents=2, ppo_epochs=4)
        stats = full.update_actors(buffer.rollout(), torch.randn(8, 5, 2), torch.Generator().manual_seed(0))
        assert stats.epochs == 4 and stats.approx_kl > 1e-6
        stopped = _learner(cls, algo, space, embeddings, agents=2, ppo_epochs=4, target_kl=1e-9)
        stats = stopped.update_actors(buffer.rollout(), torch.randn(8, 5, 2), torch.Generator().manual_seed(0))
        assert stats.epochs == 1  # the first pass already moved the policy by more than 1.5e-9
