"""Storage for one iteration's experience, filled step by step and read as tensors.

Arrays are preallocated once and indexed ``[t, env]`` or ``[t, env, agent]``; the rollout
writes numpy into them and the learner reads them through zero-copy torch views.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch


@dataclass
class Rollout:
    """One iteration's experience as tensors. T = steps per env, B = envs, N = agents.

    Attributes:
        obs: float32 [T, B, N, obs_dim]; the observation each agent acted on.
        state: float32 [T, B, state_dim]; the global state the step started from.
        rows: int64 [T, B]; the embedding-table row of the episode's constraint.
        actions: [T, B, N] int64 (Discrete) or [T, B, N, act_dim] float32 (Box, unclipped).
        log_prob: float32 [T, B, N]; log-probability of the action when it was taken.
        reward: float32 [T, B]; team reward.
        cost: float32 [T, B, N]; the cost the algorithm learns from (ground-truth for the
            oracles, predicted for SMALL), or None for algorithms without cost critics.
        active: bool [T, B, N]; the agent acted at this step (else masked out of losses).
        terminated: bool [T, B, N]; the agent's episode ended for good with this step.
        truncated: bool [T, B]; the episode hit its time limit with this step.
        done: bool [T, B]; the episode ended with this step.
        final_state: float32 [T, B, state_dim]; where ``done``, the state the episode ended
            in (bootstrapped from when truncated); zeros elsewhere.
        last_state: float32 [B, state_dim]; the state after the last step.
        last_rows: int64 [B]; its constraint rows.
        still: bool [T, B, N]; the agent's action left it where it stood (a diagnostic only;
            None when the env does not tell).
        hidden: float32 [T, B, N, H]; a recurrent actor's hidden state at the start of the
            step (zeros at an episode's first step), or None for a feedforward actor.
    """

    obs: torch.Tensor
    state: torch.Tensor
    rows: torch.Tensor
    actions: torch.Tensor
    log_prob: torch.Tensor
    reward: torch.Tensor
    cost: torch.Tensor | None
    active: torch.Tensor
    terminated: torch.Tensor
    truncated: torch.Tensor
    done: torch.Tensor
    final_state: torch.Tensor
    last_state: torch.Tensor
    last_rows: torch.Tensor
    still: torch.Tensor | None = None
    hidden: torch.Tensor | None = None

    @property
    def steps(self) -> int:
        """T."""
        return self.reward.shape[0]

    @property
    def num_envs(self) -> int:
        """B."""
        return self.reward.shape[1]

    def flat(self, name: str) -> torch.Tensor:
        """Field ``name`` with its [T, B] dimensions merged into one of size T * B."""
        x = getattr(self, name)
        return x.reshape(self.steps * self.num_envs, *x.shape[2:])


class RolloutBuffer:
    """Preallocated numpy storage for one iteration; :meth:`rollout` views it as tensors.

    Args:
        steps: T.
        num_envs: B.
        n_agents: N.
        obs_dim, state_dim: Observation and state sizes.
        action_shape: Shape of one agent's action, ``()`` for Discrete.
        action_dtype: int64 for Discrete, float32 for Box.
        with_cost: Whether to store a training cost.
        with_still: Whether to store which agents stood still.
        hidden_size: H, the width of a recurrent actor's hidden state to store (0: none).
    """

    def __init__(
        self,
        *,
        steps: int,
        num_envs: int,
        n_agents: int,
        obs_dim: int,
        state_dim: int,
        action_shape: tuple[int, ...],
        action_dtype: np.dtype,
        with_cost: bool,
        with_still: bool = False,
        hidden_size: int = 0,
    ) -> None:
        t, b, n = steps, num_envs, n_agents
        self.obs = np.zeros((t, b, n, obs_dim), np.float32)
        self.state = np.zeros((t, b, state_dim), np.float32)
        self.rows = np.zeros((t, b), np.int64)
        self.actions = np.zeros((t, b, n, *action_shape), action_dtype)
        self.log_prob = np.zeros((t, b, n), np.float32)
        self.reward = np.zeros((t, b), np.float32)
        self.cost = np.zeros((t, b, n), np.float32) if with_cost else None
        self.active = np.zeros((t, b, n), bool)
        self.terminated = np.zeros((t, b, n), bool)
        self.truncated = np.zeros((t, b), bool)
        self.done = np.zeros((t, b), bool)
        self.final_state = np.zeros((t, b, state_dim), np.float32)
        self.last_state = np.zeros((b, state_dim), np.float32)
        self.last_rows = np.zeros(b, np.int64)
        self.still = np.zeros((t, b, n), bool) if with_still else None
        self.hidden = np.zeros((t, b, n, hidden_size), np.float32) if hidden_size else None

    def rollout(self) -> Rollout:
        """The stored iteration as tensors sharing this buffer's memory."""
        t = torch.from_numpy
        return Rollout(
            obs=t(self.obs),
            state=t(self.state),
            rows=t(self.rows),
            actions=t(self.actions),
            log_prob=t(self.log_prob),
            reward=t(self.reward),
            cost=None if self.cost is None else t(self.cost),
            active=t(self.active),
            terminated=t(self.terminated),
            truncated=t(self.truncated),
            done=t(self.done),
            final_state=t(self.final_state),
            last_state=t(self.last_state),
            last_rows=t(self.last_rows),
            still=None if self.still is None else t(self.still),
            hidden=None if self.hidden is None else t(self.hidden),
        )


def minibatches(n: int, size: int, generator: torch.Generator) -> tuple[torch.Tensor, ...]:
    """A fresh random split of ``range(n)`` into ``max(1, n // size)`` near-equal index sets."""
    return torch.randperm(n, generator=generator).tensor_split(max(1, n // size))


def chunked(x: torch.Tensor, length: int) -> torch.Tensor:
    """[T, B, ...] -> [L, C * B, ...]: every env's T steps cut into C = ceil(T / L) chunks of
    L consecutive steps, time first; sequence ``c * B + b`` is chunk c of env b. A last,
    shorter chunk is padded with zeros (False for bool tensors, so masks leave it out)."""
    steps, envs = x.shape[0], x.shape[1]
    count = -(-steps // length)
    if count * length != steps:
        x = torch.cat([x, x.new_zeros((count * length - steps, *x.shape[1:]))])
    return x.reshape(count, length, *x.shape[1:]).transpose(0, 1).reshape(length, count * envs, *x.shape[2:])


@dataclass
class Sequences:
    """A rollout's actor samples cut into chunks of L consecutive steps (:func:`chunked`), for
    the truncated backpropagation through time of a recurrent actor's update. S = C * B
    sequences; every tensor is [L, S, N, ...] (``hidden`` [S, N, H]), or, after :meth:`agent`
    or :meth:`merged`, has no agent dimension.

    Attributes:
        obs: The (prepared) observations.
        rows: int64 constraint rows, one per agent.
        actions: The actions taken.
        old_log_prob: Their log-probabilities when they were taken.
        advantages: The actor advantages.
        active: bool; the sample counts (False in the padding of a last, shorter chunk).
        resets: bool; the hidden state is zeroed before the step (an episode ended with the
            step before, inside the chunk).
        hidden: The hidden state the rollout had before each chunk's first step.
    """

    obs: torch.Tensor
    rows: torch.Tensor
    actions: torch.Tensor
    old_log_prob: torch.Tensor
    advantages: torch.Tensor
    active: torch.Tensor
    resets: torch.Tensor
    hidden: torch.Tensor

    @classmethod
    def of(cls, rollout: Rollout, obs: torch.Tensor, advantages: torch.Tensor, length: int) -> Sequences:
        """The chunks of ``rollout`` (with a stored hidden state), its prepared observations
        ``obs`` [T, B, N, ...] and the actor advantages [T, B, N]."""
        agents = rollout.active.shape[-1]
        after_done = torch.cat(
            [torch.zeros_like(rollout.done[:1]), rollout.done[:-1]]
        )  # an episode ended with the step before
        resets = chunked(after_done, length)
        resets[0] = False  # a chunk's first step starts from the stored state, reset already
        return cls(
            obs=chunked(obs, length),
            rows=chunked(rollout.rows, length).unsqueeze(-1).expand(-1, -1, agents),
            actions=chunked(rollout.actions, length),
            old_log_prob=chunked(rollout.log_prob, length),
            advantages=chunked(advantages, length),
            active=chunked(rollout.active, length),
            resets=resets.unsqueeze(-1).expand(-1, -1, agents),
            hidden=rollout.hidden[::length].flatten(0, 1),
        )

    @property
    def count(self) -> int:
        """S."""
        return self.hidden.shape[0]

    @property
    def length(self) -> int:
        """L."""
        return self.rows.shape[0]

    def minibatches(self, size: int, generator: torch.Generator) -> tuple[torch.Tensor, ...]:
        """A fresh random split of the S sequences into as many index sets as :func:`minibatches`
        makes of the same steps (``size`` steps each)."""
        return torch.randperm(self.count, generator=generator).tensor_split(max(1, self.count * self.length // size))

    def take(self, idx: torch.Tensor) -> Sequences:
        """Sequences ``idx``."""
        return Sequences(*(x.index_select(1, idx) for x in self._timed()), hidden=self.hidden.index_select(0, idx))

    def agent(self, agent: int) -> Sequences:
        """Agent ``agent``'s samples: [L, S, ...]."""
        return Sequences(
            *(x[:, :, agent].contiguous() for x in self._timed()), hidden=self.hidden[:, agent].contiguous()
        )

    def merged(self) -> Sequences:
        """Every agent's samples as sequences of their own (a shared actor's): [L, S * N, ...]."""
        return Sequences(*(x.flatten(1, 2) for x in self._timed()), hidden=self.hidden.flatten(0, 1))

    def _timed(self) -> tuple[torch.Tensor, ...]:
        """The [L, S, ...] fields, in declaration order."""
        return self.obs, self.rows, self.actions, self.old_log_prob, self.advantages, self.active, self.resets


def take(idx: torch.Tensor, *tensors: torch.Tensor) -> tuple[torch.Tensor, ...]:
    """Rows ``idx`` of each tensor (``index_select`` on dimension 0: much faster than ``x[idx]``)."""
    return tuple(t.index_select(0, idx) for t in tensors)
