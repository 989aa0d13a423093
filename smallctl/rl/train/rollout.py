"""Collecting one iteration's experience from the batched env, and the episode bookkeeping.

Two trackers watch the steps and are kept apart on purpose:

* :class:`EpisodeLog` (metrics only) sums each episode's reward, ground-truth cost (total
  and per component), predicted cost and length;
* :class:`TrainingEpisodes` sums each agent's *training* cost per episode, for the Lagrange
  multiplier update. It is fed the :class:`~smallctl.rl.train.costs.CostSource`'s output only.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import torch

from smallctl.envs.batch_api import BatchedEnv, BatchStep
from smallctl.rl.algos.base import PPOLearner
from smallctl.rl.algos.buffer import RolloutBuffer
from smallctl.rl.train.costs import CostSource, PredictedCost
from smallctl.rl.train.episode_sums import EPISODE_SUMS, EpisodeMetrics, metric_values, step_increments
from smallctl.rl.train.still import StillDetector


@dataclass
class Carry:
    """Where the batch stands between steps (and between iterations).

    Attributes:
        obs: float32 [B, N, obs_dim] the observation each agent acts on next.
        state: float32 [B, state_dim] the current global state.
        constraint_index: int64 [B] pool index of each env's current episode constraint.
        hidden: float32 [B, N, H] a recurrent actor's hidden state before the next step
            (zeros at an episode's start), or None for a feedforward actor.
    """

    obs: np.ndarray
    state: np.ndarray
    constraint_index: np.ndarray
    hidden: np.ndarray | None = None


@dataclass
class Timings:
    """Seconds spent in each part of training, accumulated over a run.

    Attributes:
        env: Stepping the batched env.
        policy: Actor forward passes that choose actions during rollouts.
        cost: Computing the training cost (the cost-table lookup for SMALL).
        update: Critic values, GAE and the actor and critic updates.
    """

    env: float = 0.0
    policy: float = 0.0
    cost: float = 0.0
    update: float = 0.0


@dataclass(frozen=True)
class EpisodeSummary(EpisodeMetrics):
    """The means of :class:`~smallctl.rl.train.episode_sums.EpisodeMetrics` over the episodes
    that finished in one iteration (NaN when none did).

    Attributes:
        episodes: How many finished.
    """

    episodes: int


@dataclass
class EpisodeLog:
    """Per-episode sums for metrics: reward, ground-truth costs, predicted cost, length.

    Args:
        num_envs: B.
        predicted: The cost-table lookup (logged for every algorithm).
    """

    num_envs: int
    predicted: PredictedCost
    running: dict[str, np.ndarray] = field(init=False)
    finished: dict[str, list[float]] = field(init=False)

    def __post_init__(self) -> None:
        self.running = {name: np.zeros(self.num_envs, np.float64) for name in EPISODE_SUMS}
        self.finished = {name: [] for name in EPISODE_SUMS}

    def observe(self, step: BatchStep) -> None:
        """Add one step; move the sums of episodes that ended into :attr:`finished`."""
        r = self.running
        for name, value in step_increments(step, self.predicted).items():
            r[name] += value
        if step.done.any():
            for name in EPISODE_SUMS:
                self.finished[name].extend(r[name][step.done].tolist())
                r[name][step.done] = 0.0

    def drain(self) -> EpisodeSummary:
        """The summary of the episodes finished since the last drain; forgets them."""
        f = self.finished
        count = len(f["reward"])

        def mean(name: str) -> float:
            return float(np.mean(f[name])) if count else math.nan

        rate = float(np.mean(np.asarray(f["violations"]) / np.asarray(f["length"]))) if count else math.nan
        summary = EpisodeSummary(**metric_values({name: mean(name) for name in EPISODE_SUMS}, rate), episodes=count)
        self.finished = {name: [] for name in EPISODE_SUMS}
        return summary

    def state_dict(self) -> dict:
        """The running sums of unfinished episodes (the finished ones are drained every iteration)."""
        return {name: torch.from_numpy(values.copy()) for name, values in self.running.items()}

    def load_state_dict(self, state: dict) -> None:
        """Restore :meth:`state_dict`."""
        self.running = {name: state[name].numpy().copy() for name in EPISODE_SUMS}


@dataclass
class TrainingEpisodes:
    """Each agent's training cost summed per episode: J_c^i for the multiplier update.

    Args:
        num_envs: B.
        n_agents: N.
    """

    num_envs: int
    n_agents: int
    running: np.ndarray = field(init=False)
    finished: list[np.ndarray] = field(init=False)

    def __post_init__(self) -> None:
        self.running = np.zeros((self.num_envs, self.n_agents), np.float64)
        self.finished = []

    def observe(self, cost: np.ndarray, done: np.ndarray) -> None:
        """Add one step's training cost [B, N]; close the episodes that ended (``done`` [B])."""
        self.running += cost
        if done.any():
            self.finished.extend(self.running[done])
            self.running[done] = 0.0

    def drain(self) -> np.ndarray | None:
        """[N] mean episode cost per agent since the last drain, or None if no episode ended."""
        if not self.finished:
            return None
        mean = np.mean(self.finished, axis=0)
        self.finished = []
        return mean

    def state_dict(self) -> dict:
        """The running sums of unfinished episodes."""
        return {"running": torch.from_numpy(self.running.copy())}

    def load_state_dict(self, state: dict) -> None:
        """Restore :meth:`state_dict`."""
        self.running = state["running"].numpy().copy()


def collect(
    env: BatchedEnv,
    learner: PPOLearner,
    buffer: RolloutBuffer,
    carry: Carry,
    *,
    pool_rows: np.ndarray,
    cost_source: CostSource | None,
    episode_log: EpisodeLog,
    training_episodes: TrainingEpisodes | None,
    timings: Timings,
    still: StillDetector | None = None,
) -> Carry:
    """Step every env ``buffer``'s T times with the current actor; return the new carry.

    Per step: one actor pass for all envs and agents, one batched env step, one training
    cost computation; everything is written into ``buffer`` at index t (and, with a ``still``
    detector, which agents did not move). A recurrent actor's hidden state before the step is
    stored too, and zeroed in the envs whose episode ended with the step.
    """
    actor = learner.actor
    steps = buffer.reward.shape[0]
    clock = time.perf_counter
    with actor.net.fixed():  # the actor does not change during a rollout
        for t in range(steps):
            start = clock()
            rows = pool_rows[carry.constraint_index]
            hidden = None if carry.hidden is None else torch.from_numpy(carry.hidden)
            with torch.inference_mode():
                actions, log_prob, hidden = actor.act(
                    torch.from_numpy(carry.obs), torch.from_numpy(rows), hidden=hidden
                )
                env_actions = actor.to_env(actions).numpy()
            if hidden is not None:
                buffer.hidden[t] = carry.hidden
                hidden = hidden.numpy()
            buffer.obs[t] = carry.obs
            buffer.state[t] = carry.state
            buffer.rows[t] = rows
            buffer.actions[t] = actions.numpy()
            buffer.log_prob[t] = log_prob.numpy()
            after_policy = clock()
            step = env.step(env_actions)
            after_env = clock()
            if cost_source is not None:
                cost = cost_source(step)
                buffer.cost[t] = cost
                training_episodes.observe(cost, step.done)
            after_cost = clock()
            buffer.reward[t] = step.reward
            buffer.active[t] = step.active
            buffer.terminated[t] = step.terminated
            buffer.truncated[t] = step.truncated
            buffer.done[t] = step.done
            if step.done.any():  # the state the ended episodes ended in, which truncated ones bootstrap from
                buffer.final_state[t][step.done] = step.final_state[step.done]
            if still is not None:
                buffer.still[t] = still(carry.state, step.final_state)
            if hidden is not None and step.done.any():
                hidden[step.done] = 0.0
            episode_log.observe(step)
            carry = Carry(obs=step.obs, state=step.state, constraint_index=step.next_constraint_index, hidden=hidden)
            timings.policy += after_policy - start
            timings.env += after_env - after_policy
            timings.cost += after_cost - after_env
    buffer.last_state[:] = carry.state
    buffer.last_rows[:] = pool_rows[carry.constraint_index]
    return carry
