"""MAPPO (Yu et al. 2022) and its Lagrangian forms (MAPPO-L, SMALL-MAPPO).

One actor with parameters shared by all agents, conditioned on [o^i ; E_l]; every agent's
samples enter the same PPO-clip loss and the same optimiser step, so all agents are updated
at once. (The public MAPPO-Lagrangian code's "MAPPO" updates agents one by one in a random
order with HAPPO's factor; this one does not: that is :mod:`smallctl.algos.happo`.)
"""

from __future__ import annotations

import torch
from torch import nn

from smallctl.algos.base import ActorStats, PPOLearner
from smallctl.algos.buffer import Rollout, minibatches, take
from smallctl.algos.losses import entropy_bonus, ppo_clip_loss


class MAPPO(PPOLearner):
    """Shared-parameter actor, centralised critic V(s, E_l); cost critics and λ when Lagrangian."""

    actor_per_agent = False

    def update_actors(self, rollout: Rollout, advantages: torch.Tensor, generator: torch.Generator) -> ActorStats:
        """``ppo_epochs`` passes of minibatch PPO-clip over all agents' samples together."""
        cfg = self.config
        n = rollout.steps * rollout.num_envs
        obs, rows, actions = self.actor.net.prepare(rollout.flat("obs")), rollout.flat("rows"), rollout.flat("actions")
        old_log_prob, active = rollout.flat("log_prob"), rollout.flat("active")
        advantages = advantages.reshape(n, self.n_agents)
        optimizer = self.actor_opts[0]
        totals = torch.zeros(4, dtype=torch.float64)
        steps = 0
        for _ in range(cfg.ppo_epochs):
            for idx in minibatches(n, cfg.minibatch_size, generator):
                o, r, a, old, adv, mask = take(idx, obs, rows, actions, old_log_prob, advantages, active)
                dist = self.actor.dist_agents(o, r, prepared=True)
                loss, info = ppo_clip_loss(dist.log_prob(a), old, adv, mask, cfg.clip)
                entropy = entropy_bonus(dist.entropy(), mask)
                optimizer.zero_grad(set_to_none=True)
                (loss - cfg.entropy_coef * entropy).backward()
                nn.utils.clip_grad_norm_(self.actor.parameters(), cfg.max_grad_norm)
                optimizer.step()
                totals += torch.tensor([loss.item(), entropy.item(), info.approx_kl, info.clipfrac], dtype=torch.float64)
                steps += 1
        policy_loss, entropy_mean, approx_kl, clipfrac = (totals / steps).tolist()
        return ActorStats(policy_loss=policy_loss, entropy=entropy_mean, approx_kl=approx_kl, clipfrac=clipfrac)
