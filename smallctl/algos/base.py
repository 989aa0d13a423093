"""What MAPPO and HAPPO share: the actor-critic, one iteration's update in order, and λ.

One iteration's update, as :meth:`PPOLearner.update` runs it:

1. the critics' GAE advantages and targets (reward A_r; cost A_c^i for the Lagrangian forms);
2. the actor advantage A^i = A_r - λ_i A_c^i, normalised over active agents;
3. the actor update, which is what the backbones differ in (:meth:`PPOLearner.update_actors`);
4. the critic update. It reads nothing the actor update writes and writes nothing it reads,
   so with ``parallel_update`` it runs on a second thread at the same time (torch releases
   the GIL inside its kernels): the same result as after the actors, sooner on two cores.
   Its minibatches are drawn before the actors', so the random stream is the same either way;
5. λ_i <- max(0, λ_i + α_λ (J̄_c^i - d)) from the episodes that finished in the iteration.
"""

from __future__ import annotations

import abc
import math
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from smallctl.algos.buffer import Rollout
from smallctl.algos.config import TrainConfig
from smallctl.algos.critics import Critics, CriticStats, Targets
from smallctl.algos.lagrange import lagrange_update
from smallctl.algos.losses import entropy_bonus, masked_normalize, ppo_clip_loss
from smallctl.algos.networks import ActionDist, Actor


@dataclass(frozen=True)
class ActorStats:
    """Diagnostics of one actor update, averaged over its minibatch steps.

    Attributes:
        policy_loss: The clipped surrogate loss.
        entropy: Mean policy entropy over active agents.
        approx_kl: k3 estimate of KL(old || new).
        clipfrac: Fraction of ratios outside the clip range.
        factor_std: HAPPO only: standard deviation over samples of the factor M the last
            agent in the order was trained with (NaN for MAPPO).
    """

    policy_loss: float
    entropy: float
    approx_kl: float
    clipfrac: float
    factor_std: float = math.nan

    @classmethod
    def from_steps(cls, steps: list[torch.Tensor], factor_std: float = math.nan) -> ActorStats:
        """The means of the per-step diagnostics :meth:`PPOLearner.actor_step` returned."""
        policy_loss, entropy, approx_kl, clipfrac = torch.stack(steps).double().mean(0).tolist()
        return cls(policy_loss=policy_loss, entropy=entropy, approx_kl=approx_kl, clipfrac=clipfrac, factor_std=factor_std)


@dataclass(frozen=True)
class UpdateStats:
    """What one iteration's update reports.

    Attributes:
        actor: The actor update's diagnostics.
        critic: The critic update's diagnostics.
        lambdas: Each agent's multiplier after the update (empty without cost critics).
    """

    actor: ActorStats
    critic: CriticStats
    lambdas: tuple[float, ...]


class PPOLearner(nn.Module, abc.ABC):
    """Actor, critics and multipliers of one run; subclasses implement :meth:`update_actors`.

    Args:
        config: The run's hyperparameters (its ``algo`` picks the cost critics).
        n_agents: N.
        obs_dim: Size of one agent's observation.
        state_dim: Size of the global state.
        action_space: One agent's action space.
        embeddings: [K, D] constraint embeddings E_l.
    """

    actor_per_agent: bool = False
    """Whether each agent has its own actor (HAPPO) rather than one shared actor (MAPPO)."""

    def __init__(self, config: TrainConfig, *, n_agents: int, obs_dim: int, state_dim: int, action_space: gym.Space, embeddings: torch.Tensor) -> None:
        super().__init__()
        self.config = config
        self.n_agents = n_agents
        self.lagrangian = config.spec.lagrangian
        members = n_agents if self.actor_per_agent else 1
        self.actor = Actor(members=members, n_agents=n_agents, obs_dim=obs_dim, action_space=action_space, embeddings=embeddings,
                           hidden=config.hidden, obs_norm=config.obs_norm, log_std_init=config.log_std_init)
        self.actor_params = [self.actor.member_parameters(m) for m in range(members)]
        """Each actor member's parameters (what its optimiser and its gradient clip act on)."""
        self.actor_opts = [torch.optim.Adam(params, lr=config.actor_lr, eps=config.adam_eps, fused=True) for params in self.actor_params]
        self.critics = Critics(config, n_agents=n_agents, state_dim=state_dim, embeddings=embeddings, with_cost=self.lagrangian)
        self.register_buffer("lambdas", torch.full((n_agents,), config.lambda_init if self.lagrangian else 0.0, dtype=torch.float64))

    def optimizer_state(self) -> dict:
        """Every optimiser's state (parameters, normalisers and λ are in ``state_dict()``)."""
        return {"actors": [opt.state_dict() for opt in self.actor_opts], "critics": self.critics.optimizer_state()}

    def load_optimizer_state(self, state: dict) -> None:
        """Restore what :meth:`optimizer_state` returned."""
        for opt, saved in zip(self.actor_opts, state["actors"], strict=True):
            opt.load_state_dict(saved)
        self.critics.load_optimizer_state(state["critics"])

    def actor_advantages(self, rollout: Rollout, targets: Targets) -> torch.Tensor:
        """A^i = A_r - λ_i A_c^i as [T, B, N], normalised over active agents if ``adv_norm``."""
        advantages = targets.reward_adv.unsqueeze(-1).expand(-1, -1, self.n_agents)
        if targets.cost_adv is not None:
            advantages = advantages - self.lambdas.to(advantages.dtype) * targets.cost_adv
        if self.config.adv_norm:
            advantages = masked_normalize(advantages, rollout.active)
        return advantages

    def actor_step(self, member: int, dist: ActionDist, actions: torch.Tensor, old_log_prob: torch.Tensor, advantages: torch.Tensor,
                   mask: torch.Tensor, factor: torch.Tensor | None = None) -> torch.Tensor:
        """One optimiser step of actor ``member`` on a minibatch: PPO-clip (weighted by HAPPO's
        ``factor`` if given) minus the entropy bonus, gradient-norm clipped.

        ``dist`` is the member's action distribution on the minibatch; ``actions``,
        ``old_log_prob``, ``advantages`` and ``mask`` are shaped like its batch. Returns the
        detached [policy loss, entropy, approx_kl, clipfrac] (see :meth:`ActorStats.from_steps`).
        """
        cfg = self.config
        loss, info = ppo_clip_loss(dist.log_prob(actions), old_log_prob, advantages, mask, cfg.clip, factor=factor)
        entropy = entropy_bonus(dist.entropy(), mask)
        optimizer = self.actor_opts[member]
        optimizer.zero_grad(set_to_none=True)
        (loss - cfg.entropy_coef * entropy).backward()
        nn.utils.clip_grad_norm_(self.actor_params[member], cfg.max_grad_norm, foreach=True)
        optimizer.step()
        return torch.stack([loss.detach(), entropy.detach(), info.approx_kl, info.clipfrac])

    @abc.abstractmethod
    def update_actors(self, rollout: Rollout, advantages: torch.Tensor, generator: torch.Generator) -> ActorStats:
        """The backbone's PPO actor update on ``advantages`` [T, B, N]."""

    def update(self, rollout: Rollout, mean_episode_cost: np.ndarray | None, generator: torch.Generator) -> UpdateStats:
        """One iteration's update (see the module docstring for the order).

        Args:
            rollout: The iteration's experience.
            mean_episode_cost: [N] mean episode training cost per agent over the episodes that
                finished in this iteration, or None when none finished (λ then stays).
            generator: Draws the minibatches (and HAPPO's agent order).
        """
        targets = self.critics.targets(rollout)
        advantages = self.actor_advantages(rollout, targets)
        critic_batches = self.critics.draw_minibatches(rollout, generator)
        if self.config.parallel_update:
            with ThreadPoolExecutor(max_workers=1, thread_name_prefix="critic-update") as pool:
                critic_update = pool.submit(self.critics.update, rollout, targets, critic_batches)
                actor_stats = self.update_actors(rollout, advantages, generator)
                critic_stats = critic_update.result()
        else:
            actor_stats = self.update_actors(rollout, advantages, generator)
            critic_stats = self.critics.update(rollout, targets, critic_batches)
        if self.lagrangian and mean_episode_cost is not None:
            new = lagrange_update(self.lambdas.numpy(), mean_episode_cost, self.config.cost_limit, self.config.lambda_lr)
            self.lambdas.copy_(torch.from_numpy(new))
        lambdas = tuple(self.lambdas.tolist()) if self.lagrangian else ()
        return UpdateStats(actor=actor_stats, critic=critic_stats, lambdas=lambdas)
