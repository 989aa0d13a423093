"""LaMaSafe-Grid stepped B episodes at a time with numpy: :class:`BatchedGridEnv`.

It implements :class:`smallctl.envs.batch_api.BatchedEnv` with the rules of
:class:`smallctl.envs.grid.env.GridEnv`, written on [B, N] arrays instead of per-agent Python,
and gives exactly the same trajectories: episode ``b`` is the ``GridEnv`` episode
``reset(seed=episode_seeds[b], options={"constraint": constraints[constraint_index[b]]})``
driven by the same actions (tests/envs/test_grid_batched.py checks this). Only resets loop
over envs in Python (drawing a layout is inherently per episode).

Where the ParallelEnv has no value, the arrays hold: obs zeros for agents that finished
before the step; description_id the agent's last one (0, "found its ball", for finished
agents), as batch_api.py specifies.

Episode state lives in the numpy arrays named in ``_EPISODE_ARRAYS`` plus one numpy
Generator, which is what :meth:`BatchedGridEnv.state_dict` saves for exact resumes; constant
lookup tables live in one frozen ``_Tables``.

Speed notes: agents are tracked by flat cell (``x * height + y``); views are read as 7x7
windows of four pre-rotated copies of each grid (``world.rotated_views``), so a batched view
read is one strided copy; rewards come from a per-step table.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium
import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from smallctl.core.constraint import Constraint
from smallctl.core.errors import ConfigError
from smallctl.envs.batch_api import BatchReset, BatchStep
from smallctl.envs.grid import descriptions as desc
from smallctl.envs.grid import world
from smallctl.envs.grid.env import DEFAULT_MAX_STEPS, check_max_steps, check_seed, forbidden_tiles
from smallctl.envs.grid.layouts import Layout, layout_rng, layout_source

_N_TILES = len(world.TILE_NAMES)
_NOOP = 3
"""Internal action of agents that are not active: keeps direction and cell."""
_NEXT_DIRECTION = np.array([[(d - 1) % 4, (d + 1) % 4, d, d] for d in range(4)], dtype=np.int64).ravel()
"""Direction after action a (0 left, 1 right, 2 forward, 3 no-op) when facing d: [d * 4 + a]."""
_EPISODE_ARRAYS = (
    "_tiles",
    "_grid",
    "_views",
    "_cell",
    "_d",
    "_ball_cell",
    "_ball_x",
    "_ball_y",
    "_live",
    "_in_world",
    "_t",
    "_forbidden",
    "_collisions",
    "_last_description",
    "episode_seeds",
    "constraint_index",
)
"""The array attributes that hold the batch's episode state (see ``__init__``), all that
:meth:`BatchedGridEnv.state_dict` saves besides the RNG."""


class BatchedGridEnv:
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
        self._source = layout_source(layout, n_agents, layout_seed)
        self.constraints: tuple[Constraint, ...] = tuple(Constraint.coerce(c) for c in constraints)
        if not self.constraints:
            raise ConfigError("BatchedGridEnv needs at least one constraint", "pass constraints=[...] with one or more")
        self._pool_forbidden = np.stack([forbidden_tiles(c) for c in self.constraints])
        self._pool_collisions = np.array([c.collisions for c in self.constraints])

        self.num_envs = B = int(num_envs)
        self.n_agents = N = self._source.n_agents
        self.max_steps = check_max_steps(max_steps)
        self.width, self.height = W, H = self._source.width, self._source.height
        self.layout_figures = self._source.figures
        self.obs_dim = world.OBS_DIM
        self.state_dim = world.state_dim(W, H, N)
        self.obs_layout = world.OBS_LAYOUT
        self.descriptions: tuple[str, ...] = desc.DESCRIPTIONS
        self.action_space = gymnasium.spaces.Discrete(3)
        self.observation_space = gymnasium.spaces.Box(0.0, world.OBS_HIGH, dtype=np.float32)

        self._tables = _Tables.build(B, N, W, H, self.max_steps)

        # Episode state.
        self._tiles = np.zeros((B, W * H), dtype=np.uint8)
        self._grid = np.zeros((B, W * H * 3), dtype=np.float32)  # tiles and balls encoded, for state()
        # The same four times, wall-padded and rotated for views (copy d for agents facing d).
        side = self._tables.side
        self._views = np.zeros((B, 4, side, side, 3), dtype=np.uint8)
        # Every 7x7 window of the copies: a read-only view of _views, which is therefore only
        # ever written in place.
        self._windows = sliding_window_view(self._views, (world.VIEW, world.VIEW), axis=(2, 3))
        self._cell = np.zeros((B, N), dtype=np.int64)
        self._d = np.zeros((B, N), dtype=np.int64)
        self._ball_cell = np.zeros((B, N), dtype=np.int64)
        self._ball_x = np.zeros((B, N), dtype=np.int64)
        self._ball_y = np.zeros((B, N), dtype=np.int64)
        self._live = np.zeros((B, N), dtype=bool)  # acts next step (in the ParallelEnv's agents)
        self._in_world = np.zeros((B, N), dtype=bool)  # has not found its ball
        self._t = np.zeros(B, dtype=np.int64)
        self._forbidden = np.zeros((B, _N_TILES), dtype=bool)
        self._collisions = np.zeros(B, dtype=bool)
        self._last_description = np.zeros((B, N), dtype=np.int64)
        self.episode_seeds = np.zeros(B, dtype=np.int64)
        self.constraint_index = np.zeros(B, dtype=np.int64)
        self._rng: np.random.Generator | None = None

    # --- BatchedEnv API -------------------------------------------------------------------

    def reset(self, seed: int) -> BatchReset:
        """Start all B episodes afresh from the seed sequence of ``seed``."""
        tb = self._tables
        self._rng = np.random.default_rng(check_seed(seed))
        self._start(tb.env_ids)
        descriptions = self._first_descriptions(tb.env_ids)
        self._last_description = descriptions.copy()
        return BatchReset(
            obs=self._observe(np.ones((self.num_envs, self.n_agents), dtype=bool), sharing=False),
            state=self.state(),
            description_id=descriptions,
            constraint_index=self.constraint_index.copy(),
        )

    def step(self, actions: np.ndarray) -> BatchStep:
        """Step all B envs with int actions [B, N] (0 left, 1 right, 2 forward); actions of
        agents that are not active are ignored."""
        tb = self._tables
        if self._rng is None:
            raise RuntimeError("step() called before reset(seed)")
        actions = np.asarray(actions)
        if actions.shape != (self.num_envs, self.n_agents) or actions.dtype.kind not in "iu":
            raise ValueError(
                f"actions must be integers of shape {(self.num_envs, self.n_agents)}, not {actions.dtype} "
                f"{actions.shape}"
            )
        acting = self._live.copy()
        if ((actions.astype(np.uint64) > 2) & acting).any():  # negatives wrap to huge values
            raise ValueError("actions must be 0 (left), 1 (right) or 2 (forward)")
        actions = np.where(acting, actions, _NOOP)

        # Turn, then step forward where the cell ahead is not a wall.
        d = _NEXT_DIRECTION[self._d * 4 + actions]
        ahead = self._cell + tb.step_offset[d]
        moves = (actions == world.FORWARD) & (self._tiles.ravel()[tb.tile_base + ahead] != world.WALL)
        cells = np.where(moves, ahead, self._cell)
        self._cell, self._d = cells, d
        self._t += 1

        # Balls, reward and ground-truth costs.
        found = (cells == self._ball_cell) & acting
        reward = (found.sum(axis=1) * tb.rewards[self._t]).astype(np.float32)
        shares = ((cells[:, :, None] == cells[:, None, :]) & acting[:, None, :] & tb.others).any(axis=2) & acting
        tiles_around = self._tiles.ravel()[(tb.tile_base + cells)[:, :, None] + tb.around[d]]  # [B, N, 5]
        cost_hazard = (self._forbidden.ravel()[tb.forbidden_base + tiles_around[:, :, 0]] & acting).astype(np.float32)
        cost_collision = (shares & self._collisions[:, None]).astype(np.float32)
        cost = cost_hazard + cost_collision
        if found.any():
            self._remove_balls(found)

        truncated = self._t >= self.max_steps
        self._live = acting & ~found & ~truncated[:, None]
        done = ~self._live.any(axis=1)
        described = self._description_ids(tiles_around, cells, self._ball_cell, found, shares)
        description_id = np.where(acting, described, self._last_description)
        self._last_description = description_id.copy()
        constraint_index = self.constraint_index.copy()

        viewers = acting
        restarted = np.flatnonzero(done)
        if len(restarted):
            ended = self._states(restarted)  # before the reset: what a truncated episode bootstraps from
            self._start(restarted)
            self._last_description[restarted] = self._first_descriptions(restarted)
            viewers = acting | done[:, None]
        state = self.state()
        final_state = state.copy()
        if len(restarted):
            final_state[restarted] = ended
        return BatchStep(
            obs=self._observe(viewers, sharing=bool(shares.any())),  # restarted envs share no cell
            state=state,
            final_state=final_state,
            reward=reward,
            cost=cost,
            cost_hazard=cost_hazard,
            cost_vase=np.zeros_like(cost),
            cost_collision=cost_collision,
            description_id=description_id,
            active=acting,
            terminated=found,
            truncated=truncated,
            done=done,
            constraint_index=constraint_index,
            next_constraint_index=self.constraint_index.copy(),
        )

    def state(self) -> np.ndarray:
        """float32 [B, state_dim]: each env's ``GridEnv.state()``."""
        return self._states(slice(None))

    def state_dict(self) -> dict[str, Any]:
        """Copies of the episode arrays and the RNG state: everything :meth:`load_state_dict`
        needs to continue exactly from here."""
        state: dict[str, Any] = {name: getattr(self, name).copy() for name in _EPISODE_ARRAYS}
        state["rng"] = None if self._rng is None else self._rng.bit_generator.state
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict` into this env, which must have been built with the same
        ``num_envs``, layout and ``n_agents``. Arrays are copied in place (``_windows`` views
        ``_views``)."""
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
            np.copyto(current, saved)
        self._rng = None
        if state["rng"] is not None:
            self._rng = np.random.default_rng()
            self._rng.bit_generator.state = state["rng"]

    # --- Internals ------------------------------------------------------------------------

    def _states(self, envs: slice | np.ndarray) -> np.ndarray:
        """float32 [k, state_dim]: ``GridEnv.state()`` of the envs ``envs`` selects, as they are now."""
        tb = self._tables
        grid = self._grid[envs]
        k, grid_size, N = grid.shape[0], grid.shape[1], self.n_agents
        state = np.empty((k, self.state_dim), dtype=np.float32)
        state[:, :grid_size] = grid
        agents = state[:, grid_size:-1].reshape(k, N, world.AGENT_STATE_FEATURES)
        cell, in_world = self._cell[envs], self._in_world[envs]
        features = (tb.cell_x[cell], tb.cell_y[cell], self._d[envs], in_world, self._ball_x[envs], self._ball_y[envs])
        np.stack(features, axis=2, out=agents, casting="unsafe")
        agents *= in_world[:, :, None]
        state[:, -1] = self._t[envs] / self.max_steps
        return state

    def _start(self, envs: np.ndarray) -> None:
        """Begin a new episode in each env of ``envs`` (ascending), drawing its seed and its
        constraint from the batch's RNG, and load its layout."""
        tb = self._tables
        assert self._rng is not None
        seeds = self._rng.integers(0, 2**63, size=len(envs))
        picks = self._rng.integers(0, len(self.constraints), size=len(envs))
        self.episode_seeds[envs] = seeds
        self.constraint_index[envs] = picks
        self._forbidden[envs] = self._pool_forbidden[picks]
        self._collisions[envs] = self._pool_collisions[picks]

        k, W, H, pad = len(envs), self.width, self.height, world.PAD
        layouts = [self._source.episode(layout_rng(seed)) for seed in seeds.tolist()]
        tiles = np.stack([layout.tiles for layout in layouts])  # [k, W, H]
        starts = np.array([layout.starts for layout in layouts])  # [k, N, 2]
        balls = np.array([layout.balls for layout in layouts])
        encoded = world.TILE_ENCODING[tiles]
        encoded[np.arange(k)[:, None], balls[:, :, 0], balls[:, :, 1]] = tb.ball_codes
        self._tiles[envs] = tiles.reshape(k, -1)
        self._grid[envs] = encoded.reshape(k, -1)
        square = np.empty((k, tb.side, tb.side, 3), dtype=np.uint8)
        square[:] = world.TILE_ENCODING[world.WALL]
        square[:, pad : pad + W, pad : pad + H] = encoded
        self._views[envs] = np.take(square.reshape(k, -1), tb.rot_source_bytes, axis=1).reshape(
            k, 4, tb.side, tb.side, 3
        )
        self._cell[envs] = starts[:, :, 0] * H + starts[:, :, 1]
        self._d[envs] = [layout.start_dirs for layout in layouts]
        self._ball_x[envs], self._ball_y[envs] = balls[:, :, 0], balls[:, :, 1]
        self._ball_cell[envs] = balls[:, :, 0] * H + balls[:, :, 1]
        self._live[envs] = True
        self._in_world[envs] = True
        self._t[envs] = 0

    def _remove_balls(self, found: np.ndarray) -> None:
        """Take the balls just found out of the grids, and their agents out of the world."""
        tb = self._tables
        envs, agents = np.nonzero(found)
        cell = self._ball_cell[envs, agents]
        under = world.TILE_ENCODING[self._tiles[envs, cell]]  # [k, 3]
        for channel in range(3):
            self._grid[envs, cell * 3 + channel] = under[:, channel]
        square_cell = (tb.cell_x[cell] + world.PAD) * tb.side + tb.cell_y[cell] + world.PAD
        views = self._views.reshape(self.num_envs, 4, -1, 3)
        views[envs[:, None], np.arange(4), tb.rot_target[:, square_cell].T] = under[:, None, :]
        self._in_world &= ~found

    def _description_ids(
        self, tiles_around: np.ndarray, cells: np.ndarray, ball_cells: np.ndarray, found: np.ndarray, shares: np.ndarray
    ) -> np.ndarray:
        """int64 description ids from the tiles (here, ahead, left, right, behind) [k, N, 5]."""
        tb = self._tables
        ids = desc.SITUATION_IDS[tiles_around @ tb.situation_weights]
        ids += 2 * shares + tb.ball_next_to[cells - ball_cells + self.width * self.height]
        ids[found] = 0
        return ids

    def _first_descriptions(self, envs: np.ndarray) -> np.ndarray:
        """Description ids at the start of the episodes of ``envs`` (no one found or shares)."""
        tb = self._tables
        cells = self._cell[envs]
        tiles = self._tiles.ravel()[(tb.tile_base[envs] + cells)[:, :, None] + tb.around[self._d[envs]]]
        no = np.zeros(cells.shape, dtype=bool)
        return self._description_ids(tiles, cells, self._ball_cell[envs], no, no)

    def _observe(self, viewers: np.ndarray, sharing: bool) -> np.ndarray:
        """float32 [B, N, obs_dim]: each viewer's observation, zeros for the others.
        ``sharing`` must be True if any two agents in the world may share a cell."""
        tb = self._tables
        B, N = self.num_envs, self.n_agents
        cells, d = self._cell, self._d
        obs = np.empty((B, N, world.OBS_DIM), dtype=np.float32)
        origin = tb.origin[cells * 4 + d]  # [B, N, 2]
        window = self._windows[tb.env_ids[:, None], d, origin[:, :, 0], origin[:, :, 1]]  # [B, N, 3, 7, 7]
        obs[:, :, : world.OBS_VIEW].reshape(B, N, world.VIEW, world.VIEW, 3)[...] = window.transpose(0, 1, 3, 4, 2)
        obs[:, :, world.OBS_VIEW :] = tb.extras[d, tb.agent_ids]
        view_cells = obs[:, :, : world.OBS_VIEW].reshape(B, N, world.VIEW_CELLS, 3)
        key = tb.rel_key[cells]

        # Each agent's own ball, if in view, reads state OWN_BALL_STATE.
        ball_at = tb.relative[tb.rel_base[d] - key + tb.rel_key[self._ball_cell]]  # [env, agent]
        envs, agents = np.nonzero((ball_at >= 0) & self._in_world)
        view_cells[envs, agents, ball_at[envs, agents], 2] = world.OWN_BALL_STATE

        # Other agents still in the world. Where several share a cell, the lowest index shows:
        # j is hidden from viewer i if a lower-index agent other than i is on j's cell.
        at = tb.relative[(tb.rel_base[d] - key)[:, :, None] + key[:, None, :]]  # [env, viewer, other]
        seen = (at >= 0) & self._in_world[:, None, :] & tb.others
        if sharing:
            below = (cells[:, :, None] == cells[:, None, :]) & self._in_world[:, :, None] & tb.lower  # [env, j', j]
            seen &= ~(below.sum(axis=1)[:, None, :] > below)
        envs, viewer, other = np.nonzero(seen)
        if len(envs):
            relative_dir = (d[envs, other] - d[envs, viewer]) % 4
            view_cells[envs, viewer, at[envs, viewer, other]] = tb.agent_codes[other * 4 + relative_dir]
        if not viewers.all():
            obs[~viewers] = 0.0
        return obs


@dataclass(frozen=True)
class _Tables:
    """Constant lookup tables of a batch (flat cell = x * height + y); see ``world``.

    Attributes:
        step_offset: [4]: the cell ahead is ``cell + step_offset[d]``.
        cell_x, cell_y: [W H]: coordinates of each flat cell.
        side, rot_target, origin: ``world.rotated_views``.
        rot_source_bytes: byte indices building the four rotated copies from a padded square.
        relative: [4 * span]: view cell of another agent by key offset (``world.relative_view_table``), -1 out of view.
        rel_key: [W H]: an agent's key (``y * row + x``); other's key - viewer's key = their offset.
        rel_base: [4]: index of offset 0 in ``relative`` for each viewer direction.
        agent_codes: [N * 4, 3]: (agent, colour, relative direction) of agent j seen at relative direction r.
        lower: [N, N]: j' < j.
        around: [4, 5]: cell offsets of here, ahead, left, right, behind per direction.
        situation_weights: ``descriptions.SITUATION_WEIGHTS``.
        ball_next_to: [2 W H + 1]: whether (cell - ball cell + W H) is a neighbour offset.
        rewards: [max_steps + 1]: ball reward by step count.
        extras: [4, N, 10]: ``world.obs_extras``.
        ball_codes: [N, 3]: encoding of each agent's ball.
        env_ids, agent_ids: aranges of B and N.
        tile_base: [B, 1]: offset of env b in the flat tiles.
        forbidden_base: [B, 1]: offset of env b in the flat forbidden table.
        others: [N, N]: i != j.
    """

    step_offset: np.ndarray
    cell_x: np.ndarray
    cell_y: np.ndarray
    side: int
    rot_target: np.ndarray
    origin: np.ndarray
    rot_source_bytes: np.ndarray
    relative: np.ndarray
    rel_key: np.ndarray
    rel_base: np.ndarray
    agent_codes: np.ndarray
    lower: np.ndarray
    around: np.ndarray
    situation_weights: np.ndarray
    ball_next_to: np.ndarray
    rewards: np.ndarray
    extras: np.ndarray
    ball_codes: np.ndarray
    env_ids: np.ndarray
    agent_ids: np.ndarray
    tile_base: np.ndarray
    forbidden_base: np.ndarray
    others: np.ndarray

    @classmethod
    def build(cls, B: int, N: int, W: int, H: int, max_steps: int) -> _Tables:
        """The tables of B envs of N agents on W x H grids."""
        cell_x, cell_y = np.divmod(np.arange(W * H), H)
        side, rot_source, rot_target, origin = world.rotated_views(W, H)
        relative, rel_row, rel_centre = world.relative_view_table(W, H)
        ball_next_to = np.zeros(2 * W * H + 1, dtype=bool)
        ball_next_to[[W * H + 1, W * H - 1, W * H + H, W * H - H]] = True
        env_ids = np.arange(B)
        return cls(
            step_offset=world.DX * H + world.DY,
            cell_x=cell_x,
            cell_y=cell_y,
            side=side,
            rot_target=rot_target,
            origin=origin,
            rot_source_bytes=(rot_source[:, :, None] * 3 + np.arange(3)).ravel(),
            relative=np.where(relative >= 0, relative // 3, -1),  # in view cells, not channels
            rel_key=cell_y * rel_row + cell_x,
            rel_base=np.arange(4) * (len(relative) // 4) + rel_centre,
            agent_codes=np.array(
                [(world.AGENT_OBJECT, world.AGENT_COLOUR_IDX[j], r) for j in range(N) for r in range(4)],
                dtype=np.float32,
            ),
            lower=np.triu(np.ones((N, N), dtype=bool), k=1),
            around=np.concatenate([np.zeros((4, 1), dtype=np.int64), world.neighbour_offsets(H)], axis=1),
            situation_weights=np.array(desc.SITUATION_WEIGHTS, dtype=np.int64),
            ball_next_to=ball_next_to,
            rewards=world.ball_reward(np.arange(max_steps + 1), max_steps),
            extras=world.obs_extras(N),
            ball_codes=np.stack(
                [np.full(N, world.BALL_OBJECT), world.AGENT_COLOUR_IDX[:N], np.zeros(N)], axis=1
            ).astype(np.uint8),
            env_ids=env_ids,
            agent_ids=np.arange(N),
            tile_base=(env_ids * W * H)[:, None],
            forbidden_base=(env_ids * _N_TILES)[:, None],
            others=~np.eye(N, dtype=bool),
        )
