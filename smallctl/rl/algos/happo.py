"""HAPPO (Kuba et al. 2022) and its Lagrangian forms (HAPPO-L, SMALL-HAPPO).

Each agent has its own actor. Every iteration draws a fresh random order i_1, ..., i_n of
the agents and updates them one after another; agent i_m's clipped surrogate is weighted by

    M^{i_m}(s, a) = prod_{k < m} pi^{i_k}_new(a^{i_k} | o^{i_k}) / pi^{i_k}_old(a^{i_k} | o^{i_k}),

the compounding importance factor of the agents updated before it, computed with their
freshly updated actors and held fixed (no gradient). Inactive agents contribute a ratio of 1.
The critics are updated by :class:`~smallctl.rl.algos.base.PPOLearner`, independently of the
actors: the same result as updating them after all actors.

A recurrent actor (``--recurrent``) is updated on chunks of ``chunk_length`` consecutive steps
of each env instead of single steps, re-running the agent's GRU from the hidden state the
rollout had at each chunk's first step; M is then held per step of each chunk.
"""

from __future__ import annotations

from typing import Any

import torch

from smallctl.rl.algos.base import ActorStats, PPOLearner
from smallctl.rl.algos.buffer import Rollout, Sequences, minibatches, take


def compound_factor(
    factor: torch.Tensor, new_log_prob: torch.Tensor, old_log_prob: torch.Tensor, active: torch.Tensor
) -> torch.Tensor:
    """The next agent's factor: ``factor`` times this agent's ratio pi_new / pi_old where it
    was active (times 1 where it was not)."""
    ratio = torch.where(active, (new_log_prob - old_log_prob).exp(), torch.ones_like(factor))
    return factor * ratio


class HAPPO(PPOLearner):
    """One actor per agent, sequential updates in a random order with the factor M."""

    actor_per_agent = True

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.last_order: list[int] = []
        """The agent order of the latest update."""
        self.last_factors: list[torch.Tensor] = []
        """The factor M each agent of :attr:`last_order` was trained with: [T * B], or [L, S]
        in the chunks of a recurrent actor (:class:`~smallctl.rl.algos.buffer.Sequences`)."""

    def update_actors(self, rollout: Rollout, advantages: torch.Tensor, generator: torch.Generator) -> ActorStats:
        """Update the agents' actors one by one in a fresh random order, compounding M; each
        agent's passes stop early on its own approx-KL
        (:meth:`~smallctl.rl.algos.base.PPOLearner.actor_epochs`)."""
        if self.actor.recurrent:
            return self._update_recurrent(rollout, advantages, generator)
        cfg = self.config
        n = rollout.steps * rollout.num_envs
        obs, rows, actions = self.actor.net.prepare(rollout.flat("obs")), rollout.flat("rows"), rollout.flat("actions")
        old_log_prob, active = rollout.flat("log_prob"), rollout.flat("active")
        advantages = advantages.reshape(n, self.n_agents)
        factor = torch.ones(n)
        order = torch.randperm(self.n_agents, generator=generator).tolist()
        self.last_order, self.last_factors = order, []
        steps, epochs = [], []
        for agent in order:
            self.last_factors.append(factor)
            agent_obs, agent_actions = obs[:, agent].contiguous(), actions[:, agent].contiguous()
            agent_old, agent_active, agent_adv = (
                old_log_prob[:, agent].contiguous(),
                active[:, agent].contiguous(),
                advantages[:, agent].contiguous(),
            )

            def epoch(agent: int = agent, factor: torch.Tensor = factor) -> list[torch.Tensor]:
                passed = []
                for idx in minibatches(n, cfg.minibatch_size, generator):
                    o, r, a, old, adv, mask, m = take(
                        idx, agent_obs, rows, agent_actions, agent_old, agent_adv, agent_active, factor
                    )
                    passed.append(
                        self.actor_step(
                            agent, self.actor.dist_member(agent, o, r, prepared=True), a, old, adv, mask, factor=m
                        )
                    )
                return passed

            agent_steps, agent_epochs = self.actor_epochs(epoch)
            steps += agent_steps
            epochs.append(agent_epochs)
            with torch.no_grad():
                new_log_prob = self.actor.dist_member(agent, agent_obs, rows, prepared=True).log_prob(agent_actions)
            factor = compound_factor(factor, new_log_prob, agent_old, agent_active)
        return ActorStats.from_steps(steps, sum(epochs) / len(epochs), factor_std=self.last_factors[-1].std().item())

    def _update_recurrent(self, rollout: Rollout, advantages: torch.Tensor, generator: torch.Generator) -> ActorStats:
        """:meth:`update_actors` for recurrent actors, on minibatches of chunks."""
        cfg = self.config
        obs = self.actor.net.prepare(rollout.flat("obs")).reshape(rollout.steps, rollout.num_envs, self.n_agents, -1)
        sequences = Sequences.of(rollout, obs, advantages, cfg.chunk_length)
        factor = torch.ones(sequences.length, sequences.count)
        order = torch.randperm(self.n_agents, generator=generator).tolist()
        self.last_order, self.last_factors = order, []
        steps, epochs = [], []
        for agent in order:
            self.last_factors.append(factor)
            mine = sequences.agent(agent)

            def epoch(agent: int = agent, mine: Sequences = mine, factor: torch.Tensor = factor) -> list[torch.Tensor]:
                passed = []
                for idx in mine.minibatches(cfg.minibatch_size, generator):
                    s, m = mine.take(idx), factor.index_select(1, idx)
                    dist = self.actor.dist_sequence(agent, s.obs, s.rows, s.hidden, s.resets, prepared=True)
                    passed.append(
                        self.actor_step(agent, dist, s.actions, s.old_log_prob, s.advantages, s.active, factor=m)
                    )
                return passed

            agent_steps, agent_epochs = self.actor_epochs(epoch)
            steps += agent_steps
            epochs.append(agent_epochs)
            with torch.no_grad():
                new_log_prob = self.actor.dist_sequence(
                    agent, mine.obs, mine.rows, mine.hidden, mine.resets, prepared=True
                ).log_prob(mine.actions)
            factor = compound_factor(factor, new_log_prob, mine.old_log_prob, mine.active)
        return ActorStats.from_steps(steps, sum(epochs) / len(epochs), factor_std=self.last_factors[-1].std().item())
