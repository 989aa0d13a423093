"""What MAPPO and HAPPO share: the actor-critic, one iteration's update in order, and λ.

One iteration's update, as :meth:`PPOLearner.update` runs it (with the networks' constraint
tables computed for the constraints of the rollout only: :func:`compact_rows`):

1. the critics' GAE advantages and targets (reward A_r; cost A_c^i for the Lagrangian forms);
2. the actor advantage A^i from A_r, λ_i and A_c^i (:func:`~smallctl.rl.algos.lagrange.actor_advantage`);
3. the actor update, which is what the backbones differ in (:meth:`PPOLearner.update_actors`);
4. the critic update. It reads nothing the actor update writes and writes nothing it reads,
   so with ``parallel_update`` it runs on a second thread at the same time (torch releases
   the GIL inside its kernels): the same result as after the actors, sooner on two cores.
   Its minibatches are drawn before the actors', so the random stream is the same either way;
5. the update of every λ_i from the iteration's estimate of J_c^i
   (:func:`~smallctl.rl.algos.lagrange.episode_cost_estimate`), by Adam
   (:func:`~smallctl.rl.algos.lagrange.adam_lagrange_update`) or the PID Lagrangian
   (:func:`~smallctl.rl.algos.lagrange.pid_lagrange_update`);
6. with ``obs_norm running``, the iteration's observations and states are folded into the
   input normalisers, which therefore stay fixed during each rollout and its update.

Every update also reports what explains a Lagrangian run that stops learning
(:class:`AdvantageStats`): the sizes of A_r and A_c^i before any normalisation, how large the
penalty λ_i A_c^i is against the reward term in the combined advantage, and whether that
advantage favours the actions that leave an agent where it stands.
"""

from __future__ import annotations

import abc
import math
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from smallctl.envs.layout import InputLayout
from smallctl.rl.algos.buffer import Rollout
from smallctl.rl.algos.config import TrainConfig
from smallctl.rl.algos.critics import Critics, CriticStats, Targets
from smallctl.rl.algos.lagrange import actor_advantage, adam_lagrange_update, pid_lagrange_update
from smallctl.rl.algos.losses import entropy_bonus, masked_mean, ppo_clip_loss
from smallctl.rl.algos.networks import ActionDist, Actor


@dataclass(frozen=True)
class ActorStats:
    """Diagnostics of one actor update, averaged over its minibatch steps.

    Attributes:
        policy_loss: The clipped surrogate loss.
        entropy: Mean policy entropy over active agents.
        approx_kl: k3 estimate of KL(old || new).
        clipfrac: Fraction of ratios outside the clip range.
        epochs: Passes over the data the actors made, averaged over HAPPO's agents: fewer
            than ``ppo_epochs`` when the approx-KL early stop ended the update.
        factor_std: HAPPO only: standard deviation over samples of the factor M the last
            agent in the order was trained with (NaN for MAPPO).
    """

    policy_loss: float
    entropy: float
    approx_kl: float
    clipfrac: float
    epochs: float
    factor_std: float = math.nan

    @classmethod
    def from_steps(cls, steps: list[torch.Tensor], epochs: float, factor_std: float = math.nan) -> ActorStats:
        """The means of the per-step diagnostics :meth:`PPOLearner.actor_step` returned."""
        policy_loss, entropy, approx_kl, clipfrac = torch.stack(steps).double().mean(0).tolist()
        return cls(
            policy_loss=policy_loss,
            entropy=entropy,
            approx_kl=approx_kl,
            clipfrac=clipfrac,
            epochs=epochs,
            factor_std=factor_std,
        )


def _std(x: torch.Tensor, mask: torch.Tensor) -> float:
    """Standard deviation of ``x`` over ``mask`` (0 when nothing is masked in)."""
    return masked_mean((x - masked_mean(x, mask)) ** 2, mask).sqrt().item()


@dataclass(frozen=True)
class AdvantageStats:
    """The sizes behind one iteration's actor advantages, over the active agents' samples.

    Attributes:
        reward_adv_std: Standard deviation of A_r before any normalisation.
        reward_adv_abs: Mean |A_r| before any normalisation.
        cost_adv_std: Per agent, the standard deviation of A_c^i before any normalisation
            (empty without cost critics).
        cost_adv_abs: Per agent, mean |A_c^i| before any normalisation.
        penalty_ratio: Per agent, std(λ_i A_c^i) / std(A_r) in the units the two were combined
            in: above 1 the cost term dominates the advantage.
        still_share: Share of the samples whose action left the agent where it stood (NaN if
            the env does not tell).
        still_gap: Mean actor advantage of those samples minus that of the others, in units of
            the advantage's standard deviation: above 0 the update favours standing still.
    """

    reward_adv_std: float
    reward_adv_abs: float
    cost_adv_std: tuple[float, ...]
    cost_adv_abs: tuple[float, ...]
    penalty_ratio: tuple[float, ...]
    still_share: float
    still_gap: float

    @classmethod
    def of(
        cls,
        rollout: Rollout,
        targets: Targets,
        advantage: torch.Tensor,
        reward_term: torch.Tensor,
        penalty_term: torch.Tensor | None,
    ) -> AdvantageStats:
        """The statistics of one iteration (see :func:`~smallctl.rl.algos.lagrange.actor_advantage`)."""
        active = rollout.active
        n_agents = active.shape[-1]
        reward_adv = targets.reward_adv.unsqueeze(-1).expand_as(active)
        cost_std, cost_abs, ratio = (), (), ()
        if targets.cost_adv is not None:
            per_agent = [(active[..., i], targets.cost_adv[..., i]) for i in range(n_agents)]
            cost_std = tuple(_std(a_c, mask) for mask, a_c in per_agent)
            cost_abs = tuple(masked_mean(a_c.abs(), mask).item() for mask, a_c in per_agent)
            ratio = tuple(
                _std(penalty_term[..., i], active[..., i]) / max(_std(reward_term[..., i], active[..., i]), 1e-12)
                for i in range(n_agents)
            )
        still_share = still_gap = math.nan
        if rollout.still is not None and active.any():
            still, moving = rollout.still & active, ~rollout.still & active
            still_share = (still.sum() / active.sum()).item()
            if still.any() and moving.any():
                still_gap = (masked_mean(advantage, still) - masked_mean(advantage, moving)).item() / max(
                    _std(advantage, active), 1e-12
                )
        return cls(
            reward_adv_std=_std(reward_adv, active),
            reward_adv_abs=masked_mean(reward_adv.abs(), active).item(),
            cost_adv_std=cost_std,
            cost_adv_abs=cost_abs,
            penalty_ratio=ratio,
            still_share=still_share,
            still_gap=still_gap,
        )


@dataclass(frozen=True)
class UpdateStats:
    """What one iteration's update reports.

    Attributes:
        actor: The actor update's diagnostics.
        critic: The critic update's diagnostics.
        advantage: The sizes behind the actor advantages.
        lambdas: Each agent's multiplier after the update (empty without cost critics).
    """

    actor: ActorStats
    critic: CriticStats
    advantage: AdvantageStats
    lambdas: tuple[float, ...]


def compact_rows(rollout: Rollout) -> tuple[Rollout, torch.Tensor]:
    """``rollout`` with its constraint rows renumbered 0..U-1 over the U constraints it holds,
    and those constraints' table rows (for :meth:`~smallctl.rl.algos.networks.ConditionedMLP.restricted`)."""
    t_b = rollout.steps * rollout.num_envs
    constraints, compact = torch.unique(torch.cat([rollout.rows.reshape(-1), rollout.last_rows]), return_inverse=True)
    return replace(rollout, rows=compact[:t_b].reshape(rollout.rows.shape), last_rows=compact[t_b:]), constraints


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

    def __init__(
        self,
        config: TrainConfig,
        *,
        n_agents: int,
        obs_dim: int,
        state_dim: int,
        action_space: gym.Space,
        embeddings: torch.Tensor,
        obs_layout: InputLayout | None = None,
    ) -> None:
        super().__init__()
        self.config = config
        self.n_agents = n_agents
        self.lagrangian = config.spec.lagrangian
        members = n_agents if self.actor_per_agent else 1
        self.actor = Actor(
            members=members,
            n_agents=n_agents,
            obs_dim=obs_dim,
            action_space=action_space,
            embeddings=embeddings,
            hidden=config.hidden,
            obs_norm=config.obs_norm,
            log_std_init=config.log_std_init,
            layout=obs_layout if config.onehot_codes else None,
            recurrent=config.recurrent,
        )
        self.actor_params = [self.actor.member_parameters(m) for m in range(members)]
        """Each actor member's parameters (what its optimiser and its gradient clip act on)."""
        self.actor_opts = [
            torch.optim.Adam(params, lr=config.actor_lr, eps=config.adam_eps, fused=True)
            for params in self.actor_params
        ]
        self.critics = Critics(
            config, n_agents=n_agents, state_dim=state_dim, embeddings=embeddings, with_cost=self.lagrangian
        )
        initial = config.lambda_init if self.lagrangian else 0.0
        self.register_buffer("lambdas", torch.full((n_agents,), initial, dtype=torch.float64))
        self.register_buffer("lambda_integral", torch.full((n_agents,), initial, dtype=torch.float64))
        """The PID Lagrangian's integral terms I_i."""
        self.register_buffer("lambda_last_cost", torch.full((n_agents,), math.inf, dtype=torch.float64))
        """J_c^i at the last multiplier update (+inf before the first: no derivative term)."""
        self.register_buffer("lambda_moments", torch.zeros((2, n_agents), dtype=torch.float64))
        """Adam's first and second moments of each multiplier's gradient (``lambda_update adam``)."""
        self.register_buffer("lambda_steps", torch.zeros((), dtype=torch.int64))
        """Multiplier updates so far (Adam's bias correction)."""

    def optimizer_state(self) -> dict:
        """Every optimiser's state (parameters, normalisers and λ are in ``state_dict()``)."""
        return {"actors": [opt.state_dict() for opt in self.actor_opts], "critics": self.critics.optimizer_state()}

    def load_optimizer_state(self, state: dict) -> None:
        """Restore what :meth:`optimizer_state` returned."""
        for opt, saved in zip(self.actor_opts, state["actors"], strict=True):
            opt.load_state_dict(saved)
        self.critics.load_optimizer_state(state["critics"])

    def actor_advantages(self, rollout: Rollout, targets: Targets) -> tuple[torch.Tensor, AdvantageStats]:
        """A^i as [T, B, N] (:func:`~smallctl.rl.algos.lagrange.actor_advantage`) and its statistics."""
        cfg = self.config
        advantages, reward_term, penalty_term = actor_advantage(
            targets.reward_adv,
            targets.cost_adv,
            self.lambdas,
            rollout.active,
            normalize=cfg.adv_norm,
            cost_adv_norm=cfg.cost_adv_norm,
            penalty_scaling=cfg.penalty_scaling and self.lagrangian,
        )
        return advantages, AdvantageStats.of(rollout, targets, advantages, reward_term, penalty_term)

    def update_lambdas(self, mean_episode_cost: np.ndarray) -> None:
        """One step of every λ_i from the iteration's mean episode costs J_c^i, by Adam or the PID
        Lagrangian (``lambda_update``)."""
        cfg = self.config
        self.lambda_steps += 1
        if cfg.lambda_update == "adam":
            moments = self.lambda_moments.numpy()
            adam = adam_lagrange_update(
                self.lambdas.numpy(),
                moments[0],
                moments[1],
                int(self.lambda_steps) - 1,
                mean_episode_cost,
                cfg.cost_limit,
                lr=cfg.lambda_lr,
                lambda_max=cfg.lambda_max,
            )
            self.lambdas.copy_(torch.from_numpy(adam.lambdas))
            self.lambda_moments.copy_(torch.from_numpy(np.stack([adam.first_moment, adam.second_moment])))
            return
        step = pid_lagrange_update(
            self.lambda_integral.numpy(),
            self.lambda_last_cost.numpy(),
            mean_episode_cost,
            cfg.cost_limit,
            ki=cfg.lambda_lr,
            kp=cfg.pid_kp,
            kd=cfg.pid_kd,
            lambda_max=cfg.lambda_max,
        )
        self.lambdas.copy_(torch.from_numpy(step.lambdas))
        self.lambda_integral.copy_(torch.from_numpy(step.integral))
        self.lambda_last_cost.copy_(torch.from_numpy(step.last_cost))

    def fold_inputs(self, rollout: Rollout) -> None:
        """Fold the rollout's active agents' observations and its states into the running
        input normalisers (a no-op without ``obs_norm running``)."""
        self.actor.net.fold(rollout.obs, rollout.active)
        self.critics.reward.net.fold(rollout.state)  # the cost critics share its normaliser

    def actor_step(
        self,
        member: int,
        dist: ActionDist,
        actions: torch.Tensor,
        old_log_prob: torch.Tensor,
        advantages: torch.Tensor,
        mask: torch.Tensor,
        factor: torch.Tensor | None = None,
    ) -> torch.Tensor:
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

    def actor_epochs(self, epoch: Callable[[], list[torch.Tensor]]) -> tuple[list[torch.Tensor], int]:
        """Run ``epoch`` (one pass of minibatch :meth:`actor_step` s, returning their diagnostics)
        up to ``ppo_epochs`` times; stop after a pass whose mean approx_kl exceeds 1.5 times
        ``target_kl`` (Stable-Baselines3's rule), so no update moves the policy far from the
        one that collected the data. Returns every step's diagnostics and the passes made."""
        cfg, steps = self.config, []
        for done in range(1, cfg.ppo_epochs + 1):
            passed = epoch()
            steps += passed
            if cfg.target_kl is not None and torch.stack(passed)[:, 2].mean().item() > 1.5 * cfg.target_kl:
                return steps, done
        return steps, cfg.ppo_epochs

    @abc.abstractmethod
    def update_actors(self, rollout: Rollout, advantages: torch.Tensor, generator: torch.Generator) -> ActorStats:
        """The backbone's PPO actor update on ``advantages`` [T, B, N]."""

    def update(self, rollout: Rollout, mean_episode_cost: np.ndarray | None, generator: torch.Generator) -> UpdateStats:
        """One iteration's update (see the module docstring for the order).

        Args:
            rollout: The iteration's experience.
            mean_episode_cost: [N] J_c^i, each agent's episode training cost as the trainer
                estimates it from this rollout (:func:`~smallctl.rl.algos.lagrange.episode_cost_estimate`),
                or None (λ then stays).
            generator: Draws the minibatches (and HAPPO's agent order).
        """
        rollout, constraints = compact_rows(rollout)
        with self.actor.net.restricted(constraints), self.critics.restricted(constraints):
            targets = self.critics.targets(rollout)
            advantages, advantage_stats = self.actor_advantages(rollout, targets)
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
            self.update_lambdas(mean_episode_cost)
        self.fold_inputs(rollout)
        lambdas = tuple(self.lambdas.tolist()) if self.lagrangian else ()
        return UpdateStats(actor=actor_stats, critic=critic_stats, advantage=advantage_stats, lambdas=lambdas)
