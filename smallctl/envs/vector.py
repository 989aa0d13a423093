"""The batched-env interface (:mod:`smallctl.envs.batch_api`) over N copies of any ParallelEnv.

For envs without a native array-batched form: any PettingZoo ``ParallelEnv`` named as
``module:factory`` (e.g. ``mpe2.simple_spread_v4:parallel_env``), and LaMaSafe-Goal when
``native_batch`` is off (:class:`~smallctl.envs.goal.batched.BatchedGoalEnv` builds on it).
It loops over the copies in Python, so it is as fast as the env itself, no faster.

Agents must be homogeneous: the same observation shape and the same action space. What a
generic env lacks is filled in: the global state is ``env.state()`` if the env implements
it, else every agent's observation concatenated; ``descriptions`` is ``env.descriptions`` or
a single empty description; the cost components are ``infos[agent][part]`` for each
part of :data:`~smallctl.core.constraint.COST_PARTS` when present, else 0, and the total is
``infos[agent]["cost"]`` (else the components' sum). The team reward of a step is the mean
reward of the agents that acted in it.

Exact resume: :meth:`VectorEnv.state_dict` holds, per copy, the current episode's seed,
constraint index and the actions taken since its reset, and the batch RNG's state;
:meth:`VectorEnv.load_state_dict` replays them, which rebuilds the copies exactly because a
ParallelEnv is deterministic given its reset seed and actions.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from smallctl.core.constraint import COST_PARTS, Constraint
from smallctl.core.errors import ConfigError
from smallctl.envs.batch_api import BatchReset, BatchStep


def _flat_dim(space: Any) -> int:
    shape = getattr(space, "shape", None)
    if not shape:
        raise ConfigError(f"observation space {space} is not a Box", "VectorEnv needs array observations")
    return int(np.prod(shape))


class VectorEnv:
    """N copies of a ParallelEnv behind the :class:`~smallctl.envs.batch_api.BatchedEnv` interface.

    Args:
        factory: Makes one copy of the env.
        num_envs: B.
        constraints: The pool episodes draw their constraint from.
        pass_constraint: Give each episode its constraint through
            ``reset(options={"constraint": ...})`` (smallctl's envs); False for envs that know
            no constraints (their episodes still carry a pool index, for bookkeeping).
    """

    def __init__(
        self, factory: Callable[[], Any], *, num_envs: int, constraints: Sequence[Constraint], pass_constraint: bool
    ) -> None:
        if num_envs < 1 or not constraints:
            raise ConfigError(
                "a batched env needs at least one env and one constraint",
                "pass num_envs >= 1 and a non-empty constraint pool",
            )
        self.envs = [factory() for _ in range(num_envs)]
        first = self.envs[0]
        self.agent_names: list[str] = list(first.possible_agents)
        self.num_envs = num_envs
        self.n_agents = len(self.agent_names)
        self.obs_dim = _flat_dim(first.observation_space(self.agent_names[0]))
        self.obs_layout = getattr(first, "obs_layout", None)  # the ParallelEnv's, if it declares one
        self.action_space = first.action_space(self.agent_names[0])
        for agent in self.agent_names[1:]:
            if (
                _flat_dim(first.observation_space(agent)) != self.obs_dim
                or first.action_space(agent) != self.action_space
            ):
                raise ConfigError(
                    f"agent {agent} has another observation or action space than {self.agent_names[0]}",
                    "the trainer needs homogeneous agents",
                )
        self.descriptions: tuple[str, ...] = tuple(getattr(first, "descriptions", ("",)))
        self.constraints = tuple(constraints)
        self.pass_constraint = pass_constraint
        unwrapped = getattr(first, "unwrapped", first)
        self.max_steps = int(getattr(unwrapped, "max_steps", getattr(unwrapped, "max_cycles", 0)))
        self._discrete = not getattr(self.action_space, "shape", ())
        b, n = num_envs, self.n_agents
        self._action_shape = (n,) if self._discrete else (n, *self.action_space.shape)
        self._action_dtype = np.int64 if self._discrete else np.float32
        self._obs = np.zeros((b, n, self.obs_dim), np.float32)
        self._description = np.zeros((b, n), np.int64)
        self._constraint = np.zeros(b, np.int64)
        self._seeds = np.zeros(b, np.int64)
        self._history: list[list[np.ndarray]] = [[] for _ in range(b)]
        self._rng = np.random.default_rng(0)
        self._has_state = True
        self.state_dim = self._probe_state_dim()

    def _probe_state_dim(self) -> int:
        env = self.envs[0]
        env.reset(seed=0, options={"constraint": self.constraints[0]} if self.pass_constraint else None)
        try:
            return int(np.asarray(env.state()).size)
        except NotImplementedError:
            self._has_state = False
            return self.n_agents * self.obs_dim

    def _state(self, b: int) -> np.ndarray:
        if self._has_state:
            return np.asarray(self.envs[b].state(), dtype=np.float32).ravel()
        return self._obs[b].ravel()

    def _absorb(self, b: int, obs: dict, infos: dict) -> None:
        """Copy the observations and description ids of the agents in ``obs`` into env b's slots."""
        for i, agent in enumerate(self.agent_names):
            if agent in obs:
                self._obs[b, i] = np.asarray(obs[agent], dtype=np.float32).ravel()
            if "description_id" in infos.get(agent, {}):
                self._description[b, i] = infos[agent]["description_id"]

    def _start_episode(self, b: int, seed: int | None = None, constraint: int | None = None) -> None:
        """Reset copy b with a fresh seed and constraint drawn from the batch RNG (or the given ones)."""
        if seed is None:
            seed = int(self._rng.integers(2**31 - 1))
            constraint = int(self._rng.integers(len(self.constraints)))
        self._seeds[b], self._constraint[b] = seed, constraint
        self._history[b] = []
        self._obs[b] = 0.0
        self._description[b] = 0
        options = {"constraint": self.constraints[constraint]} if self.pass_constraint else None
        obs, infos = self.envs[b].reset(seed=seed, options=options)
        self._absorb(b, obs, infos)

    def reset(self, seed: int) -> BatchReset:
        """Start all B episodes afresh; episode seeds and constraints come from ``seed``'s RNG."""
        self._rng = np.random.default_rng(seed)
        for b in range(self.num_envs):
            self._start_episode(b)
        state = np.stack([self._state(b) for b in range(self.num_envs)])
        return BatchReset(
            obs=self._obs.copy(),
            state=state,
            description_id=self._description.copy(),
            constraint_index=self._constraint.copy(),
        )

    def _env_action(self, action: np.ndarray) -> Any:
        return int(action) if self._discrete else np.asarray(action, dtype=np.float32)

    def _step_copy(self, b: int, actions: np.ndarray) -> tuple[list[str], dict, dict, dict, dict]:
        env = self.envs[b]
        live = list(env.agents)
        joint = {agent: self._env_action(actions[i]) for i, agent in enumerate(self.agent_names) if agent in live}
        self._history[b].append(np.array(actions, dtype=self._action_dtype))
        obs, rewards, terminations, truncations, infos = env.step(joint)
        self._absorb(b, obs, infos)
        return live, rewards, terminations, truncations, infos

    def step(self, actions: np.ndarray) -> BatchStep:
        """Step every copy with its agents' actions [B, N] (or [B, N, act_dim]); reset ended episodes."""
        b_count, n = self.num_envs, self.n_agents
        reward = np.zeros(b_count, np.float32)
        cost = np.zeros((b_count, n), np.float32)
        parts = {part: np.zeros((b_count, n), np.float32) for part in COST_PARTS}
        active = np.zeros((b_count, n), bool)
        terminated = np.zeros((b_count, n), bool)
        truncated = np.zeros(b_count, bool)
        done = np.zeros(b_count, bool)
        constraint_index = self._constraint.copy()
        description = np.zeros((b_count, n), np.int64)
        final_state = np.zeros((b_count, self.state_dim), np.float32)
        for b in range(b_count):
            live, rewards, terminations, truncations, infos = self._step_copy(b, actions[b])
            reward[b] = np.mean([rewards[a] for a in live if a in rewards]) if live else 0.0
            for i, agent in enumerate(self.agent_names):
                active[b, i] = agent in live
                info = infos.get(agent, {})
                for part, values in parts.items():
                    values[b, i] = info.get(part, 0.0)
                cost[b, i] = info.get("cost", sum(values[b, i] for values in parts.values()))
                terminated[b, i] = bool(terminations.get(agent, False))
            truncated[b] = any(bool(truncations.get(a, False)) for a in live)
            env = self.envs[b]
            done[b] = not env.agents or all(terminations.get(a, False) or truncations.get(a, False) for a in live)
            description[b] = self._description[b]
            if done[b]:
                final_state[b] = self._state(b)  # before the reset
                self._start_episode(b)
        state = np.stack([self._state(b) for b in range(b_count)])
        final_state[~done] = state[~done]
        return BatchStep(
            obs=self._obs.copy(),
            state=state,
            final_state=final_state,
            reward=reward,
            cost=cost,
            **parts,
            description_id=description,
            active=active,
            terminated=terminated,
            truncated=truncated,
            done=done,
            constraint_index=constraint_index,
            next_constraint_index=self._constraint.copy(),
        )

    def state_dict(self) -> dict[str, Any]:
        """What :meth:`load_state_dict` needs to rebuild every copy mid-episode: each copy's
        episode seed, constraint index and actions so far ([t, N] or [t, N, act_dim]), and
        the batch RNG's state."""
        empty = np.zeros((0, *self._action_shape), self._action_dtype)
        return {
            "rng": self._rng.bit_generator.state,
            "seeds": self._seeds.copy(),
            "constraints": self._constraint.copy(),
            "history": [np.stack(h) if h else empty.copy() for h in self._history],
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Reset every copy to its saved episode seed and constraint and replay its actions."""
        if len(state["history"]) != self.num_envs:
            raise ConfigError(
                f"the saved env state has {len(state['history'])} copies, this env {self.num_envs}",
                "restore it into a VectorEnv built with the same num_envs",
            )
        for b in range(self.num_envs):
            self._start_episode(b, seed=int(state["seeds"][b]), constraint=int(state["constraints"][b]))
            for actions in np.asarray(state["history"][b], dtype=self._action_dtype):
                self._step_copy(b, actions)
        self._rng = np.random.default_rng()
        self._rng.bit_generator.state = state["rng"]
