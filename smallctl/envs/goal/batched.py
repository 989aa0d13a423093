"""LaMaSafe-Goal batched for training: B arenas stepped together, with no texts and no info dicts.

:class:`BatchedGoalEnv` is a :class:`~smallctl.envs.vector.VectorEnv` over B
:class:`~smallctl.envs.goal.env.GoalEnv` copies (it resets, saves and restores them the same
way) whose ``step`` runs one :class:`~smallctl.envs.goal.core.GoalCore` over all copies'
arenas, the step each copy runs on its own arena as a ParallelEnv. Copies reset through their
ParallelEnv ``reset`` and the core carries on their episodes, so the trajectories are exactly
those of the ParallelEnv (tests/envs/test_goal_batched.py checks it step by step).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from smallctl.core.constraint import Constraint
from smallctl.envs.batch_api import BatchStep
from smallctl.envs.goal.core import GoalCore
from smallctl.envs.goal.env import GoalEnv
from smallctl.envs.vector import VectorEnv


class BatchedGoalEnv(VectorEnv):
    """``num_envs`` LaMaSafe-Goal envs behind the :class:`~smallctl.envs.batch_api.BatchedEnv` interface.

    Args:
        num_envs: B.
        constraints: The pool episodes draw their constraint from.
        **options: :class:`~smallctl.envs.goal.env.GoalConfig` fields, e.g. ``robot="point",
            level="easy", n_agents=2``.
    """

    def __init__(self, *, num_envs: int, constraints: Sequence[Constraint], **options: Any) -> None:
        super().__init__(lambda: GoalEnv(**options), num_envs=num_envs, constraints=constraints, pass_constraint=True)
        first: GoalEnv = self.envs[0]
        self.config = first.config
        self.core = GoalCore(
            [env.arena for env in self.envs],
            first.perception,  # every copy's arena is built like the first one
            first.spacing,
            goal_radius=first.config.goal_radius,
            progress_coef=first.config.progress_coef,
            goal_bonus=first.config.goal_bonus,
            max_steps=first.config.max_steps,
        )
        self._states = np.zeros((num_envs, self.state_dim), np.float32)

    def _start_episode(self, b: int, seed: int | None = None, constraint: int | None = None) -> None:
        super()._start_episode(b, seed, constraint)
        env: GoalEnv = self.envs[b]
        self.core.copy_row(b, env.core)
        self._states[b] = env.state()

    def _state(self, b: int) -> np.ndarray:
        return self._states[b]

    def _step_copy(self, b: int, actions: np.ndarray) -> None:
        """Replay one step of copy b alone (what :meth:`load_state_dict` does)."""
        self._advance(slice(b, b + 1), np.array(actions, np.float32)[None])

    def _advance(self, rows: slice, actions: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Step copies ``rows`` with ``actions`` float32 [rows, N, act_dim] (kept in their
        histories, so not to be changed afterwards); keep their new observations, descriptions
        and states, and return their rewards [rows, N] and ground-truth costs."""
        for b, act in zip(range(self.num_envs)[rows], actions):
            self._history[b].append(act)
        step = self.core.advance(rows, actions)
        self._obs[rows] = step.frame.obs
        self._description[rows] = step.frame.description_id
        self._states[rows] = self.core.states(rows, step.frame)
        return step.reward, step.costs

    def step(self, actions: np.ndarray) -> BatchStep:
        """Step every copy with its agents' actions [B, N, act_dim]; reset ended episodes."""
        b_count, n = self.num_envs, self.n_agents
        rows = slice(0, b_count)
        constraint_index = self._constraint.copy()
        reward, costs = self._advance(rows, np.array(actions, np.float32))  # a copy: the history keeps its rows
        description = self._description.copy()
        done = self.core.ended(rows)
        final_state = self._states.copy()
        for b in np.flatnonzero(done).tolist():
            self._start_episode(b)
        return BatchStep(
            obs=self._obs.copy(),
            state=self._states.copy(),
            final_state=final_state,
            reward=reward.mean(axis=1).astype(np.float32),
            **{name: value.astype(np.float32) for name, value in costs.items()},
            description_id=description,
            active=np.ones((b_count, n), bool),
            terminated=np.zeros((b_count, n), bool),
            truncated=done.copy(),
            done=done,
            constraint_index=constraint_index,
            next_constraint_index=self._constraint.copy(),
        )
