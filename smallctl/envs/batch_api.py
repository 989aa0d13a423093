"""The array interface the trainer steps: N copies of an env at once, arrays in, arrays out.

LaMaSafe-Grid implements it natively with numpy (``smallctl.envs.grid.batched``); any other
PettingZoo ``ParallelEnv`` gets it from a loop over N copies (``smallctl.envs.vector``).
Both must give, for the same seeds, constraints and actions, exactly the trajectories of the
ParallelEnv.

Shapes: B = num_envs, N = n_agents (the env's ``possible_agents``, in that order).

Episodes reset automatically. When episode b ends, the step that ended it reports its final
rewards, costs and flags, and ``obs``/``state`` already hold the first observation of the
next episode of env b (as Gymnasium's vector envs do with "next-step" autoreset off). The next
episode's seed is drawn from the batch's own seed sequence, and its constraint is
``constraints[k]`` with ``k`` drawn uniformly from the pool by the batch's RNG.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from smallctl.constraint import Constraint


@dataclass
class BatchStep:
    """What one batched step returns. Arrays are indexed [env] or [env, agent].

    Attributes:
        obs: float32 [B, N, obs_dim]; each agent's observation after the step (the next
            episode's first observation where that env reset).
        state: float32 [B, state_dim]; the global state for the centralised critic, likewise.
        reward: float32 [B]; the team reward of this step.
        cost_hazard: float32 [B, N]; ground-truth hazard cost of this step (evaluation only).
        cost_collision: float32 [B, N]; ground-truth collision cost of this step.
        description_id: int64 [B, N]; index into ``descriptions`` of each agent's description
            after its action (agents inactive before the step report their last one).
        active: bool [B, N]; the agent was alive (in ``env.agents``) when it took this step's
            action. Inactive agents' actions are ignored and must be masked out of losses.
        terminated: bool [B, N]; the agent terminated with this step (e.g. found its ball).
        truncated: bool [B]; the episode hit its time limit with this step.
        done: bool [B]; the episode of env b ended with this step (all agents terminated or
            truncated); ``obs``/``state`` of env b then belong to a new episode.
        constraint_index: int64 [B]; index into the constraint pool of the episode that the
            step's rewards and costs belong to.
        next_constraint_index: int64 [B]; index of the constraint of the episode ``obs`` now
            belongs to (differs from ``constraint_index`` only where ``done``).
    """

    obs: np.ndarray
    state: np.ndarray
    reward: np.ndarray
    cost_hazard: np.ndarray
    cost_collision: np.ndarray
    description_id: np.ndarray
    active: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    done: np.ndarray
    constraint_index: np.ndarray
    next_constraint_index: np.ndarray


@dataclass
class BatchReset:
    """What a batched reset returns: obs [B, N, obs_dim], state [B, state_dim],
    description_id [B, N] and constraint_index [B], as in :class:`BatchStep`."""

    obs: np.ndarray
    state: np.ndarray
    description_id: np.ndarray
    constraint_index: np.ndarray


class BatchedEnv(Protocol):
    """N copies of one env stepped together. Built as ``cls(num_envs=B, constraints=pool, **env_kwargs)``.

    Attributes:
        num_envs: B.
        n_agents: N.
        obs_dim, state_dim: sizes of one agent's observation and of the global state.
        action_space: the Gymnasium space of one agent's action (Discrete or Box), the same
            object as the ParallelEnv's ``action_space(agent)``.
        descriptions: the env's finite description vocabulary (``description_id`` indexes it).
        constraints: the constraint pool episodes draw from.
        max_steps: episode time limit.
        episode_seeds: int64 [B]; the seed of the current episode of each env, so episode b
            can be replayed in the ParallelEnv with ``reset(seed=episode_seeds[b],
            options={"constraint": constraints[k]})`` (k its constraint index).
    """

    num_envs: int
    n_agents: int
    obs_dim: int
    state_dim: int
    descriptions: Sequence[str]
    constraints: Sequence[Constraint]
    max_steps: int

    def reset(self, seed: int) -> BatchReset:
        """Start all B episodes afresh from the seed sequence of ``seed``."""
        ...

    def step(self, actions: np.ndarray) -> BatchStep:
        """Step all B envs with actions [B, N] (int64 for Discrete, float32 [B, N, act_dim] for Box)."""
        ...
