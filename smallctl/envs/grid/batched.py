"""LaMaSafe-Grid stepped B episodes at a time: :class:`BatchedGridEnv`.

It implements :class:`smallctl.envs.batch_api.BatchedEnv` on :class:`~smallctl.envs.grid.rules.GridRules`,
the rules :class:`smallctl.envs.grid.env.GridEnv` runs too, and adds what a training batch
needs: each episode's seed and constraint drawn from the batch's RNG, autoreset, and the
global state every step. Episode ``b`` is the ``GridEnv`` episode
``reset(seed=episode_seeds[b], options={"constraint": constraints[constraint_index[b]]})``
driven by the same actions (tests/envs/test_grid_batched.py checks this). Only resets loop
over envs in Python (drawing a layout is inherently per episode).

Where the ParallelEnv has no value, the arrays hold: obs zeros for agents that finished
before the step; description_id the agent's last one (0, "found its ball", for finished
agents), as batch_api.py specifies.

Episode state lives in the numpy arrays named in ``_EPISODE_ARRAYS`` plus one numpy
Generator, which is what :meth:`BatchedGridEnv.state_dict` saves for exact resumes.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium
import numpy as np

from smallctl.core.constraint import COST_PARTS, Constraint
from smallctl.core.errors import ConfigError
from smallctl.envs.batch_api import BatchReset, BatchStep
from smallctl.envs.grid import descriptions as desc
from smallctl.envs.grid import world
from smallctl.envs.grid.layouts import Layout, layout_source
from smallctl.envs.grid.rules import COSTS, DEFAULT_MAX_STEPS, GridRules, check_seed, forbidden_tiles

_EPISODE_ARRAYS = (*GridRules._PRIMARY, "_last_description", "episode_seeds", "constraint_index")
"""The array attributes that hold the batch's episode state, all that
:meth:`BatchedGridEnv.state_dict` saves besides the RNG (the rules' lookup tables follow from them)."""


class BatchedGridEnv(GridRules):
    """B LaMaSafe-Grid episodes stepped together (the trainer's fast path).

    Args:
        num_envs: B, the number of parallel episodes.
        constraints: The constraint pool (Constraint or dict each); every episode draws one
            uniformly with the batch's RNG.
        layout, n_agents, layout_seed, max_steps: As for ``GridEnv``.
        render_mode: Must be None; to watch an episode, replay it in ``GridEnv``.

    Attributes:
        episode_seeds: int64 [B]: the seed of each env's current episode.
        constraint_index: int64 [B]: the pool index of each env's current constraint.
        layout_figures: As ``GridEnv.layout_figures`` (the one-path layout's route figures).
        (and those of :class:`~smallctl.envs.batch_api.BatchedEnv`)
    """

    def __init__(
        self,
        num_envs: int,
        constraints: Sequence[Constraint | Mapping[str, Any]],
        layout: str | Layout = "random",
        n_agents: int | None = None,
        layout_seed: int | None = None,
        max_steps: int = DEFAULT_MAX_STEPS,
        render_mode: str | None = None,
    ) -> None:
        if render_mode is not None:
            raise ConfigError(
                "BatchedGridEnv does not render",
                "replay an episode in GridEnv with reset(seed=episode_seeds[b]) to render it",
            )
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ConfigError(f"num_envs must be a positive integer, not {num_envs!r}", "pass e.g. num_envs=64")
        if n_agents is None:
            n_agents = layout.n_agents if isinstance(layout, Layout) else 2
        self.constraints: tuple[Constraint, ...] = tuple(Constraint.coerce(c) for c in constraints)
        if not self.constraints:
            raise ConfigError("BatchedGridEnv needs at least one constraint", "pass constraints=[...] with one or more")
        self._pool_forbidden = np.stack([forbidden_tiles(c) for c in self.constraints])
        self._pool_collisions = np.array([c.collisions for c in self.constraints])
        super().__init__(num_envs, layout_source(layout, n_agents, layout_seed), max_steps)

        self.layout_figures = self._source.figures
        self.obs_dim = world.OBS_DIM
        self.obs_layout = world.OBS_LAYOUT
        self.descriptions: tuple[str, ...] = desc.DESCRIPTIONS
        self.action_space = gymnasium.spaces.Discrete(3)
        self.observation_space = gymnasium.spaces.Box(0.0, world.OBS_HIGH, dtype=np.float32)
        self._env_ids = np.arange(self.num_envs)
        self._last_description = np.zeros((self.num_envs, self.n_agents), dtype=np.int64)
        self.episode_seeds = np.zeros(self.num_envs, dtype=np.int64)
        self.constraint_index = np.zeros(self.num_envs, dtype=np.int64)
        self._rng: np.random.Generator | None = None

    # --- BatchedEnv API -------------------------------------------------------------------

    def reset(self, seed: int) -> BatchReset:
        """Start all B episodes afresh from the seed sequence of ``seed``."""
        self._rng = np.random.default_rng(check_seed(seed))
        self._restart(self._env_ids)
        return BatchReset(
            obs=self.observe(np.ones((self.num_envs, self.n_agents), dtype=bool), sharing=False),
            state=self.state(),
            description_id=self._last_description.copy(),
            constraint_index=self.constraint_index.copy(),
        )

    def step(self, actions: np.ndarray) -> BatchStep:
        """Step all B envs with int actions [B, N] (0 left, 1 right, 2 forward); actions of
        agents that are not active are ignored."""
        if self._rng is None:
            raise RuntimeError("step() called before reset(seed)")
        actions = np.asarray(actions)
        if actions.shape != (self.num_envs, self.n_agents) or actions.dtype.kind not in "iu":
            raise ValueError(
                f"actions must be integers of shape {(self.num_envs, self.n_agents)}, not {actions.dtype} "
                f"{actions.shape}"
            )
        if ((actions.astype(np.uint64) > 2) & self._live).any():  # negatives wrap to huge values
            raise ValueError("actions must be 0 (left), 1 (right) or 2 (forward)")
        out = self.advance(actions)
        acting = out.acting
        done = ~self._live.any(axis=1)
        description_id = np.where(acting, out.description_id, self._last_description)
        self._last_description = description_id.copy()
        constraint_index = self.constraint_index.copy()

        viewers = acting
        restarted = np.flatnonzero(done)
        if len(restarted):
            ended = self.states(restarted)  # before the reset: what a truncated episode bootstraps from
            self._restart(restarted)
            viewers = acting | done[:, None]
        state = self.state()
        final_state = state.copy()
        if len(restarted):
            final_state[restarted] = ended
        costs = {part: getattr(out, part) for part in COSTS}
        none = np.zeros_like(out.cost)  # the parts the grid does not charge
        return BatchStep(
            obs=self.observe(viewers, sharing=out.sharing),  # restarted envs share no cell
            state=state,
            final_state=final_state,
            reward=out.reward.astype(np.float32),
            cost=out.cost,
            **{part: costs.get(part, none) for part in COST_PARTS},
            description_id=description_id,
            active=acting,
            terminated=out.found,
            truncated=out.truncated,
            done=done,
            constraint_index=constraint_index,
            next_constraint_index=self.constraint_index.copy(),
        )

    def state(self) -> np.ndarray:
        """float32 [B, state_dim]: each env's ``GridEnv.state()``."""
        return self.states(slice(None))

    def state_dict(self) -> dict[str, Any]:
        """Copies of the episode arrays and the RNG state: everything :meth:`load_state_dict`
        needs to continue exactly from here."""
        state: dict[str, Any] = {name: getattr(self, name).copy() for name in _EPISODE_ARRAYS}
        state["rng"] = None if self._rng is None else self._rng.bit_generator.state
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict` into this env, which must have been built with the same
        ``num_envs``, layout and ``n_agents``."""
        if set(state) != {*_EPISODE_ARRAYS, "rng"}:
            raise ConfigError(
                "the saved env state is not a BatchedGridEnv's", "restore it into the kind of env that saved it"
            )
        for name in _EPISODE_ARRAYS:
            saved, current = np.asarray(state[name]), getattr(self, name)
            if saved.shape != current.shape or saved.dtype != current.dtype:
                raise ConfigError(
                    f"the saved env state's {name} is {saved.dtype} {saved.shape}, this env's {current.dtype} "
                    f"{current.shape}",
                    "restore it into a BatchedGridEnv built with the same num_envs, layout and n_agents",
                )
        self.load_primary(state)
        for name in ("_last_description", "episode_seeds", "constraint_index"):
            np.copyto(getattr(self, name), state[name])
        self._rng = None
        if state["rng"] is not None:
            self._rng = np.random.default_rng()
            self._rng.bit_generator.state = state["rng"]

    def _restart(self, envs: np.ndarray) -> None:
        """Begin a new episode in each env of ``envs`` (ascending), drawing its seed and its
        constraint from the batch's RNG."""
        assert self._rng is not None
        seeds = self._rng.integers(0, 2**63, size=len(envs))
        picks = self._rng.integers(0, len(self.constraints), size=len(envs))
        self.episode_seeds[envs] = seeds
        self.constraint_index[envs] = picks
        self.start(envs, seeds.tolist(), self._pool_forbidden[picks], self._pool_collisions[picks])
        self._last_description[envs] = self.first_descriptions(envs)
