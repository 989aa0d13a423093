"""The array interface the trainer steps: N copies of an env at once, arrays in, arrays out.

LaMaSafe-Grid implements it natively with numpy (``smallctl.envs.grid.batched``), LaMaSafe-Goal
with one MuJoCo step per copy and array perception (``smallctl.envs.goal.batched``); any other
PettingZoo ``ParallelEnv`` gets it from a loop over N copies (``smallctl.envs.vector``).
Both must give, for the same seeds, constraints and actions, exactly the trajectories of the
ParallelEnv.

Shapes: B = num_envs, N = n_agents (the env's ``possible_agents``, in that order).

Episodes reset automatically. When episode b ends, the step that ended it reports its final
rewards, costs and flags, and ``obs``/``state`` already hold the first observation of the
next episode of env b (as Gymnasium's vector envs do with "next-step" autoreset off); the
state the episode ended in is kept in ``final_state``, so a truncated episode can bootstrap
its value from it. The next episode's seed is drawn from the batch's own seed sequence, and
its constraint is ``constraints[k]`` with ``k`` drawn uniformly from the pool by the batch's RNG.

Ground-truth costs (for evaluation and the oracle baselines only) come per component, each
counted only when the episode's constraint forbids it, and as their total ``cost``, the same
as the ParallelEnv's ``infos[agent]["cost"]``. Components an env does not have are zeros
(LaMaSafe-Grid has no vases).

``state_dict()`` / ``load_state_dict()`` save and restore everything a batch needs to go on
exactly as it would have (episode arrays, RNG states, counters): the trainer's checkpoints
hold it, so a resumed run takes the same steps as one that never stopped.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from smallctl.core.constraint import COST_PARTS, Constraint

GROUND_TRUTH_COSTS = ("cost", *COST_PARTS)
"""The :class:`BatchStep` fields that hold ground-truth costs: the total, then its parts."""


@dataclass
class BatchStep:
    """What one batched step returns. Arrays are indexed [env] or [env, agent].

    Attributes:
        obs: float32 [B, N, obs_dim]; each agent's observation after the step (the next
            episode's first observation where that env reset).
        state: float32 [B, state_dim]; the global state for the centralised critic, likewise.
        final_state: float32 [B, state_dim]; the global state the step ended in, before any
            reset: where ``done``, the last state of the episode that ended (a truncated
            episode bootstraps its value from it); elsewhere equal to ``state``.
        reward: float32 [B]; the team reward of this step.
        cost: float32 [B, N]; the env's total ground-truth cost of this step, the sum of the
            components below (``infos[agent]["cost"]``). Evaluation and oracles only.
        cost_hazard: float32 [B, N]; its hazard part (a forbidden tile, a blue circle).
        cost_vase: float32 [B, N]; its vase part (touching a vase); zeros without vases.
        cost_collision: float32 [B, N]; its collision part.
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
    final_state: np.ndarray
    reward: np.ndarray
    cost: np.ndarray
    cost_hazard: np.ndarray
    cost_vase: np.ndarray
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

    An env may also have an ``obs_layout`` (:class:`~smallctl.envs.layout.InputLayout`):
    which observation entries are codes a learner should one-hot encode. Without one, every
    entry is read as a number.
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

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue exactly from here: numpy arrays, RNG states and
        counters, as a dict of numpy arrays and plain Python values (nested dicts and lists
        allowed). A copy: stepping the env afterwards does not change it."""
        ...

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict` into an env built with the same arguments; the next
        ``step`` then gives what it would have given in the env that was saved."""
        ...
