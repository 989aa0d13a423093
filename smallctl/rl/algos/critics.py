"""The centralised critics every algorithm shares: V(s, E_l) and, for the Lagrangian forms,
one cost critic V_c^i(s, E_l) per agent, each with its own value normaliser.

:meth:`Critics.targets` turns a rollout into advantages and value targets (GAE with
truncations bootstrapped); :meth:`Critics.update` fits the critics to those targets with the
clipped Huber loss. Both backbones call them the same way (see
:meth:`smallctl.rl.algos.base.PPOLearner.update`).

The critics stay feedforward when the actor is recurrent (``--recurrent``): the global state
they read is Markov for smallctl's envs given the constraint's E_l. LaMaSafe-Grid's state holds
the whole grid (tiles and balls still in it), every agent's position, direction and ball, and
the time; LaMaSafe-Goal's holds every agent's observation (velocities and, for the Ant, its
joints included), every robot's position, heading and goal, and every hazard and vase position
(not the time, which the bootstrapping of truncated episodes makes unnecessary, nor a pushed
vase's velocity, which lasts a few steps). What an agent cannot see from its own view, the
reason its actor gets a memory, the state shows.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass

import torch
from torch import nn

from smallctl.rl.algos.buffer import Rollout, minibatches, take
from smallctl.rl.algos.config import TrainConfig
from smallctl.rl.algos.gae import gae
from smallctl.rl.algos.losses import clipped_huber_value_loss, masked_mean
from smallctl.rl.algos.networks import Critic, critic_values
from smallctl.rl.algos.normalizer import ValueNormalizer


@dataclass
class Targets:
    """Advantages and targets of one rollout, in reward / cost units unless said otherwise.

    Attributes:
        reward_adv: [T, B] A_r, shared by the team.
        reward_ret: [T, B] value targets of the reward critic.
        reward_old: [T, B] the reward critic's normalised predictions during the rollout.
        cost_adv: [T, B, N] A_c^i, or None without cost critics.
        cost_ret: [T, B, N] value targets of the cost critics, or None.
        cost_old: [T, B, N] their normalised predictions, or None.
    """

    reward_adv: torch.Tensor
    reward_ret: torch.Tensor
    reward_old: torch.Tensor
    cost_adv: torch.Tensor | None
    cost_ret: torch.Tensor | None
    cost_old: torch.Tensor | None


@dataclass(frozen=True)
class CriticStats:
    """Diagnostics of one critic update.

    Attributes:
        value_loss: Mean reward-critic loss over all minibatches.
        cost_value_loss: Mean cost-critic loss (NaN without cost critics).
        explained_variance: 1 - Var(target - prediction) / Var(target) of the reward critic's
            rollout-time predictions.
        cost_explained_variance: The same for the cost critics over active agents (NaN without).
    """

    value_loss: float
    cost_value_loss: float
    explained_variance: float
    cost_explained_variance: float


def explained_variance(prediction: torch.Tensor, target: torch.Tensor, mask: torch.Tensor | None = None) -> float:
    """1 - Var(target - prediction) / Var(target) over ``mask``; NaN when the target is constant."""
    mask = torch.ones_like(target, dtype=torch.bool) if mask is None else mask
    var_target = masked_mean((target - masked_mean(target, mask)) ** 2, mask)
    residual = target - prediction
    var_residual = masked_mean((residual - masked_mean(residual, mask)) ** 2, mask)
    return float("nan") if var_target.item() == 0.0 else 1.0 - (var_residual / var_target).item()


class Critics(nn.Module):
    """The reward critic and the optional per-agent cost critics, their normalisers and optimisers.

    Every critic has its own normaliser statistics: ``reward_norm`` for V, and ``cost_norm``
    of shape (N,), whose entry i only ever sees agent i's cost targets, for the V_c^i.

    Args:
        config: The run's hyperparameters.
        n_agents: N.
        state_dim: Size of the global state.
        embeddings: [K, D] constraint embeddings.
        with_cost: Build the cost critics (Lagrangian algorithms).
    """

    def __init__(
        self, config: TrainConfig, *, n_agents: int, state_dim: int, embeddings: torch.Tensor, with_cost: bool
    ) -> None:
        super().__init__()
        self.config = config
        self.reward = Critic(
            members=1, state_dim=state_dim, embeddings=embeddings, hidden=config.hidden, obs_norm=config.obs_norm
        )
        self.reward_norm = ValueNormalizer((), beta=config.value_norm_beta, enabled=config.value_norm)
        self.reward_params = list(self.reward.parameters())
        self.reward_opt = torch.optim.Adam(self.reward_params, lr=config.critic_lr, eps=config.adam_eps, fused=True)
        self.cost: Critic | None = None
        self.cost_norm: ValueNormalizer | None = None
        self.cost_params: list[nn.Parameter] = []
        self.cost_opt: torch.optim.Adam | None = None
        if with_cost:
            self.cost = Critic(
                members=n_agents,
                state_dim=state_dim,
                embeddings=embeddings,
                hidden=config.hidden,
                obs_norm=config.obs_norm,
                input_norm=self.reward.net.input_norm,
            )  # both read the same states: one normaliser
            self.cost_norm = ValueNormalizer((n_agents,), beta=config.value_norm_beta, enabled=config.value_norm)
            self.cost_params = list(self.cost.parameters())
            self.cost_opt = torch.optim.Adam(self.cost_params, lr=config.critic_lr, eps=config.adam_eps, fused=True)

    @contextmanager
    def restricted(self, constraints: torch.Tensor) -> Iterator[None]:
        """Every critic's :meth:`~smallctl.rl.algos.networks.ConditionedMLP.restricted` block."""
        with ExitStack() as stack:
            for critic in (self.reward, self.cost):
                if critic is not None:
                    stack.enter_context(critic.net.restricted(constraints))
            yield

    def values(self, states: torch.Tensor, rows: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Normalised V [n] and V_c [n, N] (None without cost critics) of prepared states [n, ...]
        with constraint rows [n]: both critics in one pass (:func:`~smallctl.rl.algos.networks.critic_values`)."""
        if self.cost is None:
            (reward,) = critic_values([self.reward], states, rows)
            return reward[:, 0], None
        reward, cost = critic_values([self.reward, self.cost], states, rows)
        return reward[:, 0], cost

    def optimizer_state(self) -> dict:
        """The optimisers' state (module parameters and buffers are in ``state_dict()``)."""
        return {
            "reward": self.reward_opt.state_dict(),
            "cost": None if self.cost_opt is None else self.cost_opt.state_dict(),
        }

    def load_optimizer_state(self, state: dict) -> None:
        """Restore what :meth:`optimizer_state` returned."""
        self.reward_opt.load_state_dict(state["reward"])
        if self.cost_opt is not None:
            self.cost_opt.load_state_dict(state["cost"])

    @torch.no_grad()
    def targets(self, rollout: Rollout) -> Targets:
        """GAE advantages and value targets of ``rollout``; updates the normalisers once.

        Every state's value comes from one batched pass: the T * B rollout states, the B
        states after the last step, and the final states of episodes that ended. A truncated
        episode bootstraps from its final state's value; a terminated one does not. A cost
        critic's agent ends its own episode when it terminates (finds its ball).
        """
        cfg = self.config
        t_len, b = rollout.steps, rollout.num_envs
        ended = rollout.done.nonzero(as_tuple=True)
        states = self.reward.net.prepare(
            torch.cat([rollout.flat("state"), rollout.last_state, rollout.final_state[ended]])
        )
        rows = torch.cat([rollout.flat("rows"), rollout.last_rows, rollout.rows[ended]])
        n_roll = t_len * b

        def next_values(all_values: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
            """Split one pass's values into (values [T, B, ...], next values [T, B, ...])."""
            values = all_values[:n_roll].reshape(t_len, b, *all_values.shape[1:])
            following = torch.cat([values[1:], all_values[n_roll : n_roll + b].unsqueeze(0)])
            following[ended] = all_values[n_roll + b :]
            return values, following

        reward_values, cost_values = self.values(states, rows)
        reward_norm_values, reward_next_norm = next_values(reward_values)
        terminated_team = rollout.done & ~rollout.truncated
        reward_adv, reward_ret = gae(
            rollout.reward,
            self.reward_norm.denormalize(reward_norm_values),
            self.reward_norm.denormalize(reward_next_norm),
            terminated_team,
            rollout.done,
            cfg.gamma,
            cfg.gae_lambda,
        )
        self.reward_norm.update(reward_ret)
        if self.cost is None:
            return Targets(reward_adv, reward_ret, reward_norm_values, None, None, None)
        cost_norm_values, cost_next_norm = next_values(cost_values)
        cost_adv, cost_ret = gae(
            rollout.cost,
            self.cost_norm.denormalize(cost_norm_values),
            self.cost_norm.denormalize(cost_next_norm),
            rollout.terminated,
            rollout.terminated | rollout.done.unsqueeze(-1),
            cfg.cost_discount,
            cfg.cost_trace,
        )
        self.cost_norm.update(cost_ret, rollout.active)
        return Targets(reward_adv, reward_ret, reward_norm_values, cost_adv, cost_ret, cost_norm_values)

    def draw_minibatches(self, rollout: Rollout, generator: torch.Generator) -> list[torch.Tensor]:
        """The index sets of :meth:`update`'s ``ppo_epochs`` passes over ``rollout``'s env
        steps, drawn now: a fresh random split into minibatches per pass."""
        n, cfg = rollout.steps * rollout.num_envs, self.config
        return [idx for _ in range(cfg.ppo_epochs) for idx in minibatches(n, cfg.minibatch_size, generator)]

    def update(self, rollout: Rollout, targets: Targets, batches: Sequence[torch.Tensor]) -> CriticStats:
        """Minibatch regression onto the (normalised) targets: one optimiser step per index set
        of ``batches`` (from :meth:`draw_minibatches`)."""
        cfg = self.config
        n = rollout.steps * rollout.num_envs
        states, rows = (
            self.reward.net.prepare(rollout.flat("state")),
            rollout.flat("rows"),
        )  # both critics share the transform
        reward_target = self.reward_norm.normalize(targets.reward_ret).reshape(n)
        reward_old = targets.reward_old.reshape(n)
        with_cost = self.cost is not None
        if with_cost:
            cost_target = self.cost_norm.normalize(targets.cost_ret).reshape(n, -1)
            cost_old = targets.cost_old.reshape(n, -1)
            active = rollout.flat("active")
        losses = []  # [reward loss, cost loss] of every step, detached
        optimizers = [self.reward_opt] + ([self.cost_opt] if with_cost else [])
        for idx in batches:
            s, r, old, target = take(idx, states, rows, reward_old, reward_target)
            reward_values, cost_values = self.values(s, r)
            reward_loss = clipped_huber_value_loss(reward_values, old, target, None, cfg.value_clip, cfg.huber_delta)
            loss, cost_loss = reward_loss, torch.full((), float("nan"))
            if with_cost:
                c_old, c_target, c_active = take(idx, cost_old, cost_target, active)
                cost_loss = clipped_huber_value_loss(
                    cost_values, c_old, c_target, c_active, cfg.value_clip, cfg.huber_delta
                )
                loss = loss + cost_loss  # disjoint parameters: one backward gives each critic its own gradient
            for optimizer in optimizers:
                optimizer.zero_grad(set_to_none=True)
            loss.backward()
            nn.utils.clip_grad_norm_(self.reward_params, cfg.max_grad_norm, foreach=True)
            if with_cost:
                nn.utils.clip_grad_norm_(self.cost_params, cfg.max_grad_norm, foreach=True)
            for optimizer in optimizers:
                optimizer.step()
            losses.append(torch.stack([reward_loss.detach(), cost_loss.detach()]))
        nan = float("nan")
        value_loss, cost_value_loss = torch.stack(losses).double().mean(0).tolist()
        return CriticStats(
            value_loss=value_loss,
            cost_value_loss=cost_value_loss,
            explained_variance=explained_variance(targets.reward_ret - targets.reward_adv, targets.reward_ret),
            cost_explained_variance=(
                explained_variance(targets.cost_ret - targets.cost_adv, targets.cost_ret, rollout.active)
                if with_cost
                else nan
            ),
        )
