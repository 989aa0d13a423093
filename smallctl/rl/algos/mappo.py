"""MAPPO (Yu et al. 2022) and its Lagrangian forms (MAPPO-L, SMALL-MAPPO).

One actor with parameters shared by all agents, conditioned on [o^i ; E_l]; every agent's
samples enter the same PPO-clip loss and the same optimiser step, so all agents are updated
at once. (The public MAPPO-Lagrangian code's "MAPPO" updates agents one by one in a random
order with HAPPO's factor; this one does not: that is :mod:`smallctl.rl.algos.happo`.)

A recurrent actor (``--recurrent``) is updated on chunks of ``chunk_length`` consecutive steps
of each env and agent instead of single steps: every chunk re-runs the GRU from the hidden
state the rollout had at its first step (truncated backpropagation through time).
"""

from __future__ import annotations

import torch

from smallctl.rl.algos.base import ActorStats, PPOLearner
from smallctl.rl.algos.buffer import Rollout, Sequences, minibatches, take


class MAPPO(PPOLearner):
    """Shared-parameter actor, centralised critic V(s, E_l); cost critics and λ when Lagrangian."""

    actor_per_agent = False

    def update_actors(self, rollout: Rollout, advantages: torch.Tensor, generator: torch.Generator) -> ActorStats:
        """Up to ``ppo_epochs`` passes of minibatch PPO-clip over all agents' samples together
        (:meth:`~smallctl.rl.algos.base.PPOLearner.actor_epochs`).

        A minibatch is a random set of env steps with every agent of each; its [steps, N]
        samples are flattened into one batch of the shared actor. With a recurrent actor it is
        a random set of chunks, with every agent of each, and every agent's chunk is a sequence.
        """
        if self.actor.recurrent:
            return self._update_recurrent(rollout, advantages, generator)
        cfg = self.config
        n, agents = rollout.steps * rollout.num_envs, self.n_agents
        obs, actions = self.actor.net.prepare(rollout.flat("obs")), rollout.flat("actions")  # [n, N, ...]
        rows = rollout.flat("rows").unsqueeze(1).expand(n, agents).contiguous()  # each agent's constraint row
        old_log_prob, active, advantages = (
            rollout.flat("log_prob"),
            rollout.flat("active"),
            advantages.reshape(n, agents),
        )

        def epoch() -> list[torch.Tensor]:
            steps = []
            for idx in minibatches(n, cfg.minibatch_size, generator):
                o, r, a, old, adv, mask = (
                    x.flatten(0, 1) for x in take(idx, obs, rows, actions, old_log_prob, advantages, active)
                )
                steps.append(self.actor_step(0, self.actor.dist_member(0, o, r, prepared=True), a, old, adv, mask))
            return steps

        steps, epochs = self.actor_epochs(epoch)
        return ActorStats.from_steps(steps, epochs)

    def _update_recurrent(self, rollout: Rollout, advantages: torch.Tensor, generator: torch.Generator) -> ActorStats:
        """:meth:`update_actors` for a recurrent actor, on minibatches of chunks."""
        cfg = self.config
        obs = self.actor.net.prepare(rollout.flat("obs")).reshape(rollout.steps, rollout.num_envs, self.n_agents, -1)
        sequences = Sequences.of(rollout, obs, advantages, cfg.chunk_length)

        def epoch() -> list[torch.Tensor]:
            steps = []
            for idx in sequences.minibatches(cfg.minibatch_size, generator):
                s = sequences.take(idx).merged()
                dist = self.actor.dist_sequence(0, s.obs, s.rows, s.hidden, s.resets, prepared=True)
                steps.append(self.actor_step(0, dist, s.actions, s.old_log_prob, s.advantages, s.active))
            return steps

        steps, epochs = self.actor_epochs(epoch)
        return ActorStats.from_steps(steps, epochs)
