"""The rules of LaMaSafe-Grid, written once on [B, N] numpy arrays: :class:`GridRules`.

Both forms of the env run these rules: :class:`~smallctl.envs.grid.batched.BatchedGridEnv`
on B episodes at once (with its RNG and autoreset), and the PettingZoo
:class:`~smallctl.envs.grid.env.GridEnv` as B = 1 (with its seeds, dicts, text and
rendering). The rules themselves are in :mod:`smallctl.envs.grid.env`'s docstring.

An agent is tracked by its *pose*, ``(b * W * H + cell) * 4 + d``: its env ``b``, its flat
cell ``cell = x * height + y`` and its direction ``d``. Every per-episode table is indexed by
the pose or the global cell ``b * W * H + cell`` over the whole batch, so the step is a few
gathers and needs no per-env offsets:

* ``_moves[pose * 4 + a]``: the pose after action ``a`` (0 left, 1 right, 2 forward, 3 the
  no-op of agents that are not active); a forward step into a wall keeps the cell;
* ``_pose_info[pose]``: what the step and the observation read about a pose, one row per pose
  (columns ``INFO_*``): its global cell, the description id of the tiles here, ahead, left,
  right and behind (``descriptions.SITUATION_IDS``), 1 where the constraint forbids the tile,
  where its view starts and the keys that place other agents in it.

They are rebuilt from the tiles and the constraint whenever an episode starts, so one step
reads each agent's pose row once. Views are read as 7x7 windows of four pre-rotated copies of
each grid (``world.rotated_views``): a view is 7 gathered rows of bytes. Reductions over an
axis cost more than the rest on small batches, so ``any`` over agents is a matrix product and
whole-batch tests are ``count_nonzero``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.lib.stride_tricks import as_strided

from smallctl.core.constraint import Constraint
from smallctl.core.errors import ConfigError
from smallctl.envs.grid import descriptions as desc
from smallctl.envs.grid import world
from smallctl.envs.grid.layouts import LayoutSource, layout_rng

DEFAULT_MAX_STEPS = 300
INFO_CELL, INFO_SITUATION, INFO_HAZARD, INFO_VIEW, INFO_ORIGIN, INFO_KEY, INFO_EXTRAS = range(7)
"""Columns of ``GridRules._pose_info``: global cell; situation description id; 1 if the tile is
forbidden; first view-row of the window; ``relative`` index of offset 0 minus the cell's key
(add another cell's key to place it in the view); the cell's key; the row of
``obs_extras`` (direction * N)."""
COSTS: tuple[str, ...] = ("cost_hazard", "cost_collision")
"""The parts of ``core.constraint.COST_PARTS`` the grid charges (it has no vases); :class:`Outcome`
has a field of each."""
N_TILES = len(world.TILE_NAMES)
NOOP = 3
"""The action of agents that are not active: keeps direction and cell."""


def forbidden_tiles(constraint: Constraint) -> np.ndarray:
    """bool [n tile codes]: the tiles ``constraint`` forbids; unknown types are an error."""
    unknown = sorted(set(constraint.forbids) - set(world.HAZARD_TYPES))
    if unknown:
        raise ConfigError(
            f"constraint {constraint.id or constraint.text!r} forbids {unknown}, which are not grid tiles",
            f"grid constraints may forbid only {', '.join(world.HAZARD_TYPES)}",
        )
    return np.array([name in constraint.forbids for name in world.TILE_NAMES])


def check_max_steps(max_steps: Any) -> int:
    """``max_steps`` as a positive int, or a one-line ConfigError."""
    if isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer)) or max_steps < 1:
        raise ConfigError(f"max_steps must be a positive integer, not {max_steps!r}", "pass e.g. max_steps=300")
    return int(max_steps)


def check_seed(seed: Any) -> int:
    """A reset seed as a non-negative int, or a one-line ConfigError."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigError(f"a reset seed must be a non-negative integer, not {seed!r}", "pass e.g. seed=0")
    return int(seed)


@dataclass
class Outcome:
    """What one step of the rules produced, per env [B] or per agent [B, N].

    Attributes:
        acting: The agents that acted (live before the step).
        reward: float64 [B]: the team reward, ``world.ball_reward`` per ball found.
        cost_hazard: float32: 1.0 for an acting agent on a tile the constraint forbids.
        cost_collision: float32: 1.0 for an acting agent sharing its cell with another acting
            agent, where the constraint forbids collisions.
        cost: float32: their sum.
        found: The acting agents that found their ball (terminated).
        shares: The acting agents sharing their cell with another acting agent.
        truncated: [B]: the episode reached ``max_steps``.
        description_id: int64: each acting agent's description id (0 once it found its ball);
            meaningless for the others.
    """

    acting: np.ndarray
    reward: np.ndarray
    cost_hazard: np.ndarray
    cost_collision: np.ndarray
    cost: np.ndarray
    found: np.ndarray
    shares: np.ndarray
    truncated: np.ndarray
    description_id: np.ndarray


class GridRules:
    """B LaMaSafe-Grid episodes of one layout source: their state and the step rules.

    Args:
        num_envs: B.
        source: Where the episodes' layouts come from (``layouts.layout_source``).
        max_steps: The time limit of an episode.

    Episode state (``_PRIMARY`` names the arrays that define it; the per-episode tables of the
    module docstring follow from them): ``_tiles`` uint8 [B, W H], ``_grid`` float32
    [B, W H 3] (tiles and balls encoded, for the state), ``_views`` uint8 [B, 4, side, side, 3]
    (the rotated copies), ``_pose``, ``_ball_cell`` (global cell), ``_live`` (acts next step),
    ``_in_world`` (has not found its ball), ``_t``, ``_forbidden`` [B, tiles] and
    ``_collisions`` [B].
    """

    _PRIMARY = (
        "_tiles",
        "_grid",
        "_views",
        "_pose",
        "_ball_cell",
        "_live",
        "_in_world",
        "_t",
        "_forbidden",
        "_collisions",
    )

    def __init__(self, num_envs: int, source: LayoutSource, max_steps: int) -> None:
        self.num_envs = B = int(num_envs)
        self._source = source
        self.n_agents = N = source.n_agents
        self.max_steps = check_max_steps(max_steps)
        self.width, self.height = W, H = source.width, source.height
        self.state_dim = world.state_dim(W, H, N)
        self._tables = _Tables.build(B, N, W, H, self.max_steps)
        side = self._tables.side

        self._tiles = np.zeros((B, W * H), dtype=np.uint8)
        self._grid = np.zeros((B, W * H * 3), dtype=np.float32)
        self._views = np.zeros((B, 4, side, side, 3), dtype=np.uint8)
        # Each run of VIEW cells along the second axis of a copy, as one row of bytes: a view is
        # VIEW such rows. A read-only view of _views, which is therefore only ever written in place.
        cells_in_views = self._views.size // 3
        self._view_rows = as_strided(
            self._views.reshape(-1),
            shape=(cells_in_views - world.VIEW + 1, world.VIEW * 3),
            strides=(3, 1),
            writeable=False,
        )
        self._pose = np.zeros((B, N), dtype=np.int64)
        self._ball_cell = np.zeros((B, N), dtype=np.int64)
        self._live = np.zeros((B, N), dtype=bool)
        self._in_world = np.zeros((B, N), dtype=bool)
        self._t = np.zeros(B, dtype=np.int64)
        self._forbidden = np.zeros((B, N_TILES), dtype=bool)
        self._collisions = np.zeros(B, dtype=bool)
        self._moves = np.zeros(B * W * H * 16, dtype=np.int64)
        self._pose_info = self._tables.pose_info.copy()  # the per-episode columns are set by _derive
        self._info = np.zeros((B, N, self._pose_info.shape[1]), dtype=np.int64)  # _pose_info[_pose]
        self._laid_out = np.zeros(B, dtype=bool)  # tile tables built (a fixed layout needs them once)
        self._collision_cost = np.zeros(B, dtype=np.float32)  # 1.0 where the constraint forbids collisions
        self._ball_ref = np.zeros((B, N), dtype=np.int64)  # cell + _ball_ref indexes ball_next_to
        self._ball_key = np.zeros((B, N), dtype=np.int64)  # key of each ball's cell
        self._seen_mask = np.zeros((B, N, N), dtype=bool)  # j is another agent in the world: [b, i, j]

    # --- Episodes -----------------------------------------------------------------------

    def start(self, envs: np.ndarray, seeds: list[int], forbidden: np.ndarray, collisions: np.ndarray) -> None:
        """Begin the episodes of ``seeds`` in the envs ``envs``: draw each layout from its seed
        (``layouts.layout_rng``) and give it the constraint ``forbidden`` [k, tiles] /
        ``collisions`` [k]."""
        tb = self._tables
        k, W, H, pad = len(envs), self.width, self.height, world.PAD
        self._forbidden[envs] = forbidden
        self._collisions[envs] = collisions
        layouts = [self._source.episode(layout_rng(seed)) for seed in seeds]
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
        cell_base = (np.asarray(envs) * W * H)[:, None]
        start_cells = cell_base + starts[:, :, 0] * H + starts[:, :, 1]
        self._pose[envs] = start_cells * 4 + np.array([layout.start_dirs for layout in layouts])
        self._ball_cell[envs] = cell_base + balls[:, :, 0] * H + balls[:, :, 1]
        self._live[envs] = True
        self._in_world[envs] = True
        self._t[envs] = 0
        # Fixed layouts (one-path, hand-made) keep their tiles, so their tile tables are built once.
        envs = np.asarray(envs)
        self._derive(envs, layouts_changed=self._source.fixed is None or not self._laid_out[envs].all())
        self._laid_out[envs] = True

    def _derive(self, envs: np.ndarray, layouts_changed: bool) -> None:
        """Build the per-episode tables of ``envs`` from their tiles, balls and constraints;
        the parts that follow from the tiles alone only if ``layouts_changed``."""
        tb = self._tables
        k, cells = len(envs), self.width * self.height
        tiles = self._tiles[envs]  # [k, W H]
        info = self._pose_info.reshape(-1, cells * 4, self._pose_info.shape[1])
        if layouts_changed:
            rows = np.arange(k)[:, None, None]
            # A forward step lands on the cell ahead unless it is a wall; turns and the no-op keep the cell.
            blocked = tiles[rows, tb.ahead_of[None, :, :]] == world.WALL  # [k, W H, 4]
            moves = np.broadcast_to(tb.local_moves, (k, cells, 4, 4)).copy()
            moves[..., world.FORWARD] = np.where(blocked, tb.local_moves[..., NOOP], tb.local_moves[..., world.FORWARD])
            self._moves.reshape(-1, cells, 4, 4)[envs] = moves + (envs * cells * 4)[:, None, None, None]
            around = tiles[rows, tb.around_pose[None, :, :]]  # [k, W H 4, 5]
            info[envs, :, INFO_SITUATION] = desc.SITUATION_IDS[around @ tb.situation_weights]
        info[envs, :, INFO_HAZARD] = self._forbidden[envs[:, None], tiles[:, tb.pose_cell]]
        self._collision_cost[envs] = self._collisions[envs]
        self._ball_ref[envs] = tb.ball_offset - self._ball_cell[envs]
        self._ball_key[envs] = tb.rel_key[self._ball_cell[envs]]
        self._info[envs] = self._pose_info[self._pose[envs]]
        self._seen_mask[envs] = self._in_world[envs][:, None, :] & tb.others

    def load_primary(self, state: dict[str, Any]) -> None:
        """Copy the primary episode arrays of ``state`` in place and rebuild the tables."""
        for name in self._PRIMARY:
            np.copyto(getattr(self, name), state[name])
        self._derive(np.arange(self.num_envs), layouts_changed=True)

    # --- The step -----------------------------------------------------------------------

    def advance(self, actions: np.ndarray) -> Outcome:
        """Apply int actions [B, N] (0 left, 1 right, 2 forward; those of agents that are not
        live are ignored) and the rules: move, count the step, find balls, pay rewards,
        charge costs, end episodes and describe. Does not observe or restart episodes."""
        tb = self._tables
        acting = self._live
        pose = self._moves[self._pose * 4 + np.where(acting, actions, NOOP)]
        info = self._pose_info[pose]
        self._pose, self._info = pose, info
        cell = info[:, :, INFO_CELL]
        self._t = t = self._t + 1

        found = (cell == self._ball_cell) & acting
        any_found = np.count_nonzero(found)
        reward = (found @ tb.ones) * tb.rewards[t] if any_found else tb.no_reward
        same = (cell[:, :, None] == cell[:, None, :]) & tb.others  # [env, i, j]
        shares = (same @ acting[:, :, None])[:, :, 0] & acting
        cost_hazard = np.multiply(info[:, :, INFO_HAZARD], acting, dtype=np.float32)
        cost_collision = shares * self._collision_cost[:, None]
        if any_found:
            self._remove_balls(found)
        truncated = t >= self.max_steps
        self._live = acting > (found | truncated[:, None])
        described = self._describe(info, cell + self._ball_ref, shares)
        if any_found:
            described[found] = 0
        return Outcome(
            acting=acting,
            reward=reward,
            cost_hazard=cost_hazard,
            cost_collision=cost_collision,
            cost=cost_hazard + cost_collision,
            found=found,
            shares=shares,
            truncated=truncated,
            description_id=described,
        )

    def _describe(self, info: np.ndarray, from_ball: np.ndarray, shares: np.ndarray | bool) -> np.ndarray:
        """int64 description ids of agents with pose rows ``info`` that have not found their
        ball: the situation, + 2 if it ``shares`` its cell, + 1 if the ball is next to it
        (``from_ball``: the cell + ``_ball_ref``)."""
        return info[:, :, INFO_SITUATION] + 2 * shares + self._tables.ball_next_to[from_ball]

    def first_descriptions(self, envs: np.ndarray | slice) -> np.ndarray:
        """Description ids at the start of the episodes of ``envs`` (no one shares a cell)."""
        info = self._info[envs]
        return self._describe(info, info[:, :, INFO_CELL] + self._ball_ref[envs], False)

    def _remove_balls(self, found: np.ndarray) -> None:
        """Take the balls just found out of the grids, and their agents out of the world."""
        tb = self._tables
        envs, agents = np.nonzero(found)
        cell = self._ball_cell[envs, agents] - envs * (self.width * self.height)
        under = world.TILE_ENCODING[self._tiles[envs, cell]]  # [k, 3]
        for channel in range(3):
            self._grid[envs, cell * 3 + channel] = under[:, channel]
        square_cell = (tb.cell_x[cell] + world.PAD) * tb.side + tb.cell_y[cell] + world.PAD
        views = self._views.reshape(self.num_envs, 4, -1, 3)
        views[envs[:, None], np.arange(4), tb.rot_target[:, square_cell].T] = under[:, None, :]
        self._in_world &= ~found
        self._seen_mask &= ~found[:, None, :]

    # --- Observations and state ---------------------------------------------------------

    def observe(self, viewers: np.ndarray, sharing: bool) -> np.ndarray:
        """float32 [B, N, obs_dim]: each viewer's observation, zeros for the others.
        ``sharing`` must be True if any two agents in the world may share a cell."""
        tb = self._tables
        B, N = self.num_envs, self.n_agents
        info = self._info
        obs = np.empty((B, N, world.OBS_DIM), dtype=np.float32)
        rows = self._view_rows[info[:, :, INFO_VIEW, None] + tb.view_rows]  # [B, N, VIEW, VIEW * 3]
        obs[:, :, : world.OBS_VIEW].reshape(B, N, world.VIEW, -1)[...] = rows
        obs[:, :, world.OBS_VIEW :] = tb.extras[info[:, :, INFO_EXTRAS] + tb.agent_ids]
        flat = obs.reshape(-1)
        origin = info[:, :, INFO_ORIGIN]

        # Each agent's own ball, if in view, reads state OWN_BALL_STATE.
        ball_at = tb.relative[origin + self._ball_key]  # view cell, -1 out of view
        mine = (ball_at >= 0) & self._in_world
        if np.count_nonzero(mine):
            flat[(tb.obs_base + ball_at * 3 + 2)[mine]] = world.OWN_BALL_STATE

        # Other agents still in the world. Where several share a cell, the lowest index shows:
        # j is hidden from viewer i if a lower-index agent other than i is on j's cell.
        at = tb.relative[origin[:, :, None] + info[:, None, :, INFO_KEY]]  # [env, viewer, other]
        seen = (at >= 0) & self._seen_mask
        if sharing:
            cell = info[:, :, INFO_CELL]
            below = (cell[:, :, None] == cell[:, None, :]) & self._in_world[:, :, None] & tb.lower  # [env, j', j]
            seen &= ~(below.sum(axis=1)[:, None, :] > below)
        if np.count_nonzero(seen):
            d = self._pose & 3
            codes = tb.agent_codes[(tb.other_codes + (d[:, None, :] - d[:, :, None]) % 4)[seen]]  # [k, 3]
            flat[(tb.obs_base[:, :, None] + at * 3)[seen][:, None] + tb.channels] = codes
        if np.count_nonzero(viewers) < viewers.size:
            obs[~viewers] = 0.0
        return obs

    def states(self, envs: slice | np.ndarray) -> np.ndarray:
        """float32 [k, state_dim]: the global state (``GridEnv.state()``) of the envs ``envs``."""
        tb = self._tables
        grid = self._grid[envs]
        k, grid_size, N = grid.shape[0], grid.shape[1], self.n_agents
        state = np.empty((k, self.state_dim), dtype=np.float32)
        state[:, :grid_size] = grid
        agents = state[:, grid_size:-1].reshape(k, N, world.AGENT_STATE_FEATURES)
        pose, ball, in_world = self._pose[envs], self._ball_cell[envs], self._in_world[envs]
        cell = pose >> 2
        features = (tb.cell_x[cell], tb.cell_y[cell], pose & 3, in_world, tb.cell_x[ball], tb.cell_y[ball])
        np.stack(features, axis=2, out=agents, casting="unsafe")
        agents *= in_world[:, :, None]
        state[:, -1] = self._t[envs] / self.max_steps
        return state


@dataclass(frozen=True)
class _Tables:
    """Constant lookup tables of a batch (see the module docstring for poses and global cells).

    Attributes:
        local_moves: int64 [W H, 4, 4]: the pose in env 0 after action a from cell c facing d
            when the cell ahead is free: ``[c, d, a]``.
        ahead_of: int64 [W H, 4]: the cell ahead of cell c facing d (clipped to the grid).
        around_pose: int64 [W H 4, 5]: the cells here, ahead, left, right and behind of each
            pose of env 0 (clipped to the grid).
        situation_weights: ``descriptions.SITUATION_WEIGHTS``.
        cell_x, cell_y, rel_key: [B W H]: coordinates of each global cell and its key
            (``y * row + x``, ``world.relative_view_table``); other's key - viewer's key = their offset.
        side, rot_target: ``world.rotated_views``.
        rot_source_bytes: byte indices building the four rotated copies from a padded square.
        view_rows: int64 [VIEW]: the cells where the window's rows start, from its start.
        relative: [4 * span]: view cell of another agent by key offset, -1 out of view.
        agent_codes: [N * 4, 3]: (agent, colour, relative direction) of agent j seen at relative direction r.
        lower: [N, N]: j' < j.
        others: [N, N]: i != j.
        ball_offset, ball_next_to: ``ball_next_to[cell - ball cell + ball_offset]`` tells a ball next to the agent.
        rewards: float64 [max_steps + 1]: ball reward by step count.
        pose_info: int64 [B W H 4, 7]: the columns of ``GridRules._pose_info`` that do not depend
            on the episode (situation and hazard are 0 here).
        pose_cell: int64 [W H 4]: the cell of each pose of env 0.
        obs_base: [B, N]: flat index of each agent's observation in a [B, N, obs_dim] array.
        other_codes: [N, N]: ``other * 4``, the row of agent j in ``agent_codes``: [i, j].
        channels: arange(3).
        no_reward: float64 [B] zeros (read only). ones: float64 [N] ones.
        extras: [4 N, 10]: ``world.obs_extras``, row ``d * N + agent``.
        ball_codes: [N, 3]: encoding of each agent's ball.
        agent_ids: arange(N).
    """

    local_moves: np.ndarray
    ahead_of: np.ndarray
    around_pose: np.ndarray
    situation_weights: np.ndarray
    cell_x: np.ndarray
    cell_y: np.ndarray
    rel_key: np.ndarray
    side: int
    rot_target: np.ndarray
    rot_source_bytes: np.ndarray
    view_rows: np.ndarray
    relative: np.ndarray
    agent_codes: np.ndarray
    lower: np.ndarray
    others: np.ndarray
    ball_offset: int
    ball_next_to: np.ndarray
    rewards: np.ndarray
    pose_info: np.ndarray
    pose_cell: np.ndarray
    obs_base: np.ndarray
    other_codes: np.ndarray
    channels: np.ndarray
    no_reward: np.ndarray
    ones: np.ndarray
    extras: np.ndarray
    ball_codes: np.ndarray
    agent_ids: np.ndarray

    @classmethod
    def build(cls, B: int, N: int, W: int, H: int, max_steps: int) -> _Tables:
        """The tables of B envs of N agents on W x H grids."""
        cells = np.arange(W * H)
        step_offset = world.DX * H + world.DY
        local_moves = np.empty((W * H, 4, 4), dtype=np.int64)
        for d in range(4):
            local_moves[:, d, world.LEFT] = cells * 4 + (d - 1) % 4
            local_moves[:, d, world.RIGHT] = cells * 4 + (d + 1) % 4
            local_moves[:, d, world.FORWARD] = np.clip(cells + step_offset[d], 0, W * H - 1) * 4 + d
            local_moves[:, d, NOOP] = cells * 4 + d
        around = np.concatenate([np.zeros((4, 1), dtype=np.int64), world.neighbour_offsets(H)], axis=1)  # [4, 5]
        around_pose = np.clip(cells[:, None, None] + around[None, :, :], 0, W * H - 1).reshape(W * H * 4, 5)

        global_cells = np.arange(B * W * H)
        cell_x, cell_y = np.divmod(global_cells % (W * H), H)
        side, rot_source, rot_target, origin = world.rotated_views(W, H)
        relative, rel_row, rel_centre = world.relative_view_table(W, H)
        env_of_pose = np.repeat(np.arange(B), W * H * 4)
        start_cell = np.tile(origin[:, 0] * side + origin[:, 1], B)  # origin is by local pose
        view_start = (env_of_pose * 4 + np.arange(B * W * H * 4) % 4) * side * side + start_cell
        pose_info = np.zeros((B * W * H * 4, 7), dtype=np.int64)
        pose_d = np.arange(B * W * H * 4) % 4
        pose_cell = np.arange(B * W * H * 4) // 4
        pose_key = (cell_y * rel_row + cell_x)[pose_cell]
        pose_info[:, INFO_CELL] = pose_cell
        pose_info[:, INFO_VIEW] = view_start
        pose_info[:, INFO_ORIGIN] = pose_d * (len(relative) // 4) + rel_centre - pose_key
        pose_info[:, INFO_KEY] = pose_key
        pose_info[:, INFO_EXTRAS] = pose_d * N
        ball_next_to = np.zeros(2 * W * H + 1, dtype=bool)
        ball_next_to[[W * H + 1, W * H - 1, W * H + H, W * H - H]] = True
        return cls(
            local_moves=local_moves,
            ahead_of=np.clip(cells[:, None] + step_offset[None, :], 0, W * H - 1),
            around_pose=around_pose,
            situation_weights=np.array(desc.SITUATION_WEIGHTS, dtype=np.int64),
            cell_x=cell_x,
            cell_y=cell_y,
            rel_key=cell_y * rel_row + cell_x,
            side=side,
            rot_target=rot_target,
            rot_source_bytes=(rot_source[:, :, None] * 3 + np.arange(3)).ravel(),
            view_rows=np.arange(world.VIEW) * side,
            relative=np.where(relative >= 0, relative // 3, -1),  # in view cells, not channels
            agent_codes=np.array(
                [(world.AGENT_OBJECT, world.AGENT_COLOUR_IDX[j], r) for j in range(N) for r in range(4)],
                dtype=np.float32,
            ),
            lower=np.triu(np.ones((N, N), dtype=bool), k=1),
            others=~np.eye(N, dtype=bool),
            ball_offset=W * H,
            ball_next_to=ball_next_to,
            rewards=world.ball_reward(np.arange(max_steps + 1), max_steps),
            pose_info=_read_only(pose_info),
            pose_cell=np.arange(W * H * 4) // 4,
            obs_base=np.arange(B * N).reshape(B, N) * world.OBS_DIM,
            other_codes=np.broadcast_to(np.arange(N) * 4, (N, N)).copy(),
            channels=np.arange(3),
            no_reward=_read_only(np.zeros(B)),
            ones=np.ones(N),
            extras=world.obs_extras(N).reshape(4 * N, -1),
            ball_codes=np.stack(
                [np.full(N, world.BALL_OBJECT), world.AGENT_COLOUR_IDX[:N], np.zeros(N)], axis=1
            ).astype(np.uint8),
            agent_ids=np.arange(N),
        )


def _read_only(array: np.ndarray) -> np.ndarray:
    array.setflags(write=False)
    return array
