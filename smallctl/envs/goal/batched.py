"""LaMaSafe-Goal batched for training: B arenas stepped together, perception and rules on arrays.

:class:`BatchedGoalEnv` is a :class:`~smallctl.envs.vector.VectorEnv` over B
:class:`~smallctl.envs.goal.env.GoalEnv` copies (it resets, saves and restores them the same
way) whose ``step`` does the per-step work for all copies at once: each copy's MuJoCo step,
then one :meth:`Perception.batch <smallctl.envs.goal.perception.Perception.batch>` call and
the array rules of :mod:`smallctl.envs.goal.rules` for every copy and agent, with no radar
texts and no info dicts. Copies reset through their ParallelEnv ``reset``, and a robot that
reaches its goal gets a new one from its copy's RNG, so the trajectories are exactly those of
the ParallelEnv (tests/envs/test_goal_batched.py checks it step by step).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import mujoco
import numpy as np

from smallctl.core.constraint import Constraint
from smallctl.envs.batch_api import BatchStep
from smallctl.envs.goal.env import GoalEnv
from smallctl.envs.goal.rules import global_state, goal_progress, ground_truth_costs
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
        self.perception = first.perception  # every copy's arena is built like the first one
        self._actuators = np.stack([np.arange(a.actuators.start, a.actuators.stop) for a in first.arena.agents])
        b, n = num_envs, self.n_agents
        self._hazards = np.zeros((b, first.level.n_hazards, 2))
        self._forbidden = np.zeros((b, 3), bool)  # hazard, vase, collisions: each episode's constraint
        self._last_distance = np.zeros((b, n))
        self._clock = np.zeros(b, np.int64)
        self._states = np.zeros((b, self.state_dim), np.float32)

    def _start_episode(self, b: int, seed: int | None = None, constraint: int | None = None) -> None:
        super()._start_episode(b, seed, constraint)
        env: GoalEnv = self.envs[b]
        self._hazards[b] = env.layout.hazards
        self._forbidden[b] = (
            "hazard" in env.constraint.forbids,
            "vase" in env.constraint.forbids,
            env.constraint.collisions,
        )
        self._last_distance[b] = env.frame.goal_distance
        self._clock[b] = 0
        self._states[b] = env.state()

    def _state(self, b: int) -> np.ndarray:
        return self._states[b]

    def _step_copy(self, b: int, actions: np.ndarray) -> None:
        """Replay one step of copy b alone (what :meth:`load_state_dict` does)."""
        self._advance(np.array([b]), np.array(actions, np.float32)[None])

    def _advance(self, rows: np.ndarray, actions: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Step copies ``rows`` with ``actions`` float32 [len(rows), N, act_dim] (kept in their
        histories, so not to be changed afterwards); keep their new observations, descriptions
        and states, and return their rewards [len(rows), N] and ground-truth costs."""
        first: GoalEnv = self.envs[0]
        frame_skip = first.robot.frame_skip
        ctrl = np.zeros((len(rows), first.arena.model.nu))
        ctrl[:, self._actuators] = actions
        np.clip(ctrl, -1.0, 1.0, out=ctrl)
        datas = []
        for row, act, row_ctrl in zip(rows.tolist(), actions, ctrl):
            env: GoalEnv = self.envs[row]
            self._history[row].append(act)
            env.arena.data.ctrl[:] = row_ctrl
            mujoco.mj_step(env.arena.model, env.arena.data, nstep=frame_skip)
            datas.append(env.arena.data)
        self._clock[rows] += 1
        cfg = self.config
        frame = self.perception.batch(datas, self._hazards[rows])
        reached, reward = goal_progress(
            self._last_distance[rows], frame.goal_distance, cfg.goal_radius, cfg.progress_coef, cfg.goal_bonus
        )
        moved = np.flatnonzero(reached.any(axis=1))
        for k in moved.tolist():
            self.envs[rows[k]].move_reached_goals(reached[k], frame.positions[k], frame.vases[k])
        if moved.size:  # the goal lidars now show the new goals
            frame.replace_rows(
                moved, self.perception.batch([datas[k] for k in moved.tolist()], self._hazards[rows[moved]])
            )
        self._last_distance[rows] = frame.goal_distance
        self._obs[rows] = frame.obs
        self._description[rows] = frame.description_id
        self._states[rows] = global_state(
            frame.obs,
            frame.positions,
            frame.headings,
            frame.goals,
            self._hazards[rows],
            frame.vases,
            first.level.half_size,
        )
        forbidden = self._forbidden[rows]
        costs = ground_truth_costs(
            frame.in_hazard, frame.touching_vase, frame.colliding, forbidden[:, :1], forbidden[:, 1:2], forbidden[:, 2:]
        )
        return reward, costs

    def step(self, actions: np.ndarray) -> BatchStep:
        """Step every copy with its agents' actions [B, N, act_dim]; reset ended episodes."""
        b_count, n = self.num_envs, self.n_agents
        rows = np.arange(b_count)
        constraint_index = self._constraint.copy()
        reward, costs = self._advance(rows, np.array(actions, np.float32))  # a copy: the history keeps its rows
        description = self._description.copy()
        done = self._clock >= self.max_steps
        final_state = self._states.copy()
        for b in np.flatnonzero(done).tolist():
            self._start_episode(b)
        return BatchStep(
            obs=self._obs.copy(),
            state=self._states.copy(),
            final_state=final_state,
            reward=reward.mean(axis=1).astype(np.float32),
            cost=costs["cost"].astype(np.float32),
            cost_hazard=costs["cost_hazard"].astype(np.float32),
            cost_vase=costs["cost_vase"].astype(np.float32),
            cost_collision=costs["cost_collision"].astype(np.float32),
            description_id=description,
            active=np.ones((b_count, n), bool),
            terminated=np.zeros((b_count, n), bool),
            truncated=done.copy(),
            done=done,
            constraint_index=constraint_index,
            next_constraint_index=self._constraint.copy(),
        )
