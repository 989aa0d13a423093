"""The rules of LaMaSafe-Grid, written once on [B, N] numpy arrays: :class:`GridRules`.

Both forms of the env run these rules: :class:`~smallctl.envs.grid.batched.BatchedGridEnv`
on B episodes at once (with its RNG and autoreset), and the PettingZoo
:class:`~smallctl.envs.grid.env.GridEnv` as B = 1 (with its seeds, dicts, text and
rendering). The rules themselves are in :mod:`smallctl.envs.grid.env`'s docstring.

An agent is tracked by its *pose*, ``(b * W * H + cell) * 4 + d``: its env ``b``, its flat
cell ``cell = x * height + y`` and its direction ``d``; ``pose * N + i`` (its *slot*) also names
the agent. Every table is indexed by the pose, the slot or the global cell ``b * W * H + cell``
over the whole batch, so a step is a few flat gathers and needs no per-env offsets:

* ``_moves[pose * 4 + a]``: the pose after action ``a`` (0 left, 1 right, 2 forward, 3 the
  no-op of agents that are not active); a forward step into a wall keeps the cell;
* ``_hazard_after[pose * 4 + a]``: the hazard cost of that move (1.0 where the constraint
  forbids the tile it lands on, 0.0 for the no-op);
* ``_description[slot]``: the description id of agent ``i`` at ``pose`` when it shares no
  cell (the situation of the tiles here, ahead, left, right and behind,
  ``descriptions.SITUATION_IDS``, + 1 if its ball is next to it);
* ``_own_ball[slot]``: where the agent's own ball shows in the flat observations (its state
  channel), or -1 (a spare entry, unused by the observations) when the ball is out of view or found;
* ``_goal[b, i]``: the global cell of agent i's ball while the agent is live, else -1, so that
  an agent finds its ball where its cell equals its goal.

They are rebuilt from the tiles, the balls and the constraint whenever an episode starts, and
the ball tables when a ball is found. The tables of the geometry alone (``_Tables``) are built
once. Views are read as 7x7 windows of four pre-rotated copies of each grid
(``world.rotated_views``, kept as float32 too): each run of 7 cells is one item of a void
array, and the direction and colour one-hots of each (direction, agent) one more item after
them, so an agent's observation is one 1-D gather of 8 items, copied into a standing
observation buffer that ``observe`` returns a copy of. Other agents are written into the
views by one scatter of 3-channel items over (viewer, other) pairs whose targets, where the
other is out of view, go past the viewer's observation in its row of the buffer, and where it
is the viewer or out of the world, to a spare row of the buffer; so a step has no masks, and
branches only where balls are found, agents share cells or episodes end. Each numpy call costs
about a microsecond at B = 1, so the step keeps their count low: the pose and the slot are
updated in place (so their [B, N, 1] and [B, 1, N] views stand), operands have matching dtypes
and shapes (constants are stored as arrays), reductions over an axis, which cost more than the
rest on small batches, are matrix products, and whether any flag of a small bool array is set
is read from its bytes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from smallctl.core.constraint import Constraint
from smallctl.core.errors import ConfigError
from smallctl.envs.grid import descriptions as desc
from smallctl.envs.grid import world
from smallctl.envs.grid.layouts import LayoutSource, layout_rng

DEFAULT_MAX_STEPS = 300
COSTS: tuple[str, ...] = ("cost_hazard", "cost_collision")
"""The parts of ``core.constraint.COST_PARTS`` the grid charges (it has no vases); :class:`Outcome`
has a field of each."""
N_TILES = len(world.TILE_NAMES)
NOOP = 3
"""The action of agents that are not active: keeps direction and cell."""
_FAR = -(1 << 40)
"""Added to a table entry to send it below -1 (then clipped to -1, a spare entry)."""
_CELL = np.dtype((np.void, 3 * 4))
"""One cell of a view: 3 float32 channels, as one item."""
_ROW = np.dtype((np.void, world.VIEW * _CELL.itemsize))
"""One row of a view: VIEW cells, as one item."""
_AGENT_ROWS = world.VIEW + 1
"""Rows of VIEW cells per agent in the observation buffer: the view, then the direction and
colour one-hots and entries that no one reads."""
_OUT_OF_VIEW = world.OBS_DIM
"""Where, in its viewer's row of the observation buffer, another agent out of view is written:
past the observation."""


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
        sharing: Whether ``shares`` holds any.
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
    sharing: bool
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
        self._views_f, self._view_rows = _view_buffer(self._views.shape, N)
        # Observations are built in a buffer of _AGENT_ROWS rows of VIEW cells per agent, and one
        # spare row; observe returns a copy of each agent's first OBS_DIM entries.
        row = _AGENT_ROWS * world.VIEW * 3
        self._obs_flat = np.zeros((B * N + 1) * row, dtype=np.float32)
        self._obs_view = self._obs_flat[: B * N * row].reshape(B, N, row)[:, :, : world.OBS_DIM]
        self._obs_rows = np.ndarray((B, N * _AGENT_ROWS), dtype=_ROW, buffer=self._obs_flat)
        self._obs_cells = np.ndarray((self._obs_flat.size - 2,), dtype=_CELL, buffer=self._obs_flat, strides=(4,))
        self._pose = np.zeros((B, N), dtype=np.int64)
        self._ball_cell = np.zeros((B, N), dtype=np.int64)
        self._live = np.zeros((B, N), dtype=bool)
        self._in_world = np.zeros((B, N), dtype=bool)
        self._t = np.zeros(B, dtype=np.int64)
        self._forbidden = np.zeros((B, N_TILES), dtype=bool)
        self._collisions = np.zeros(B, dtype=bool)
        poses = B * W * H * 4
        self._moves = np.zeros(poses * 4, dtype=np.int64)
        self._hazard_after = np.zeros(poses * 4, dtype=np.float32)
        self._situation = np.zeros((B, W * H * 4), dtype=np.int64)  # description id of each pose's tiles
        self._description = np.zeros(poses * N, dtype=np.int64)
        self._own_ball = np.full(poses * N, -1, dtype=np.int64)
        self._slot = np.zeros((B, N), dtype=np.int64)  # _pose * N + agent
        self._viewer_pose, self._other_slot = self._pose[:, :, None], self._slot[:, None, :]
        self._goal = np.zeros((B, N), dtype=np.int64)
        self._occupant = np.zeros(B * W * H, dtype=np.int64)  # by global cell, an agent on it (scratch of advance)
        self._laid_out = np.zeros(B, dtype=bool)  # tile tables built (a fixed layout needs them once)
        self._collision_cost = np.zeros((B, 1), dtype=np.float32)  # 1.0 where the constraint forbids collisions
        # [b, i, j]: where viewer i's observation starts, or the spare row where j is i or out of the world.
        self._pair_base = np.zeros((B, N, N), dtype=np.int64)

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
        self._live = self._live.copy()  # the last Outcome.acting may be this array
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
        k, N, cells = len(envs), self.n_agents, self.width * self.height
        poses = cells * 4
        self._views_f[envs] = self._views[envs]
        tiles = self._tiles[envs]  # [k, W H]
        rows = np.arange(k)[:, None]
        if layouts_changed:
            # A forward step lands on the cell ahead unless it is a wall; turns and the no-op keep the cell.
            blocked = tiles[rows[:, :, None], tb.ahead_of[None, :, :]] == world.WALL  # [k, W H, 4]
            moves = np.broadcast_to(tb.local_moves, (k, cells, 4, 4)).copy()
            moves[..., world.FORWARD] = np.where(blocked, tb.local_moves[..., NOOP], tb.local_moves[..., world.FORWARD])
            self._moves.reshape(-1, cells, 4, 4)[envs] = moves + (envs * poses)[:, None, None, None]
            around = tiles[rows[:, :, None], tb.around_pose[None, :, :]]  # [k, W H 4, 5]
            self._situation[envs] = desc.SITUATION_IDS[around @ tb.situation_weights]
        in_world = self._in_world[envs]
        # Turns land on the pose's own cell, a forward step on the cell of its landing pose.
        hazard = self._forbidden[envs[:, None], tiles[:, tb.pose_cell]].astype(np.float32)  # [k, W H 4]
        ahead = self._moves.reshape(-1, poses, 4)[envs, :, world.FORWARD] - (envs * poses)[:, None]
        hazard_after = self._hazard_after.reshape(-1, poses, 4)
        hazard_after[envs, :, world.LEFT] = hazard
        hazard_after[envs, :, world.RIGHT] = hazard
        hazard_after[envs, :, world.FORWARD] = hazard[rows, ahead]
        hazard_after[envs, :, NOOP] = 0.0
        ball = self._ball_cell[envs] - (envs * cells)[:, None]  # local cells [k, N]
        next_to = tb.ball_next_to[tb.pose_cell[None, :, None] + (tb.ball_offset - ball)[:, None, :]]  # [k, W H 4, N]
        next_to += self._situation[envs][:, :, None]
        self._description.reshape(-1, poses, N)[envs] = next_to
        # Where the ball's state channel shows; sent below -1 (then clipped to it) when out of view or found.
        own = tb.relative3[tb.origin_of[None, :poses, None] + tb.rel_key[ball][:, None, :]]
        own += np.where(in_world, tb.obs_base[envs] + 2, _FAR)[:, None, :]
        np.maximum(own, -1, out=own)
        self._own_ball.reshape(-1, poses, N)[envs] = own
        self._slot[envs] = self._pose[envs] * N + tb.agent_ids
        self._goal[envs] = np.where(self._live[envs], self._ball_cell[envs], -1)
        self._collision_cost[envs, 0] = self._collisions[envs]
        self._pair_base[envs] = np.where(in_world[:, None, :] & tb.others, tb.obs_base[envs][:, :, None], tb.spare_row)

    def load_primary(self, state: dict[str, Any]) -> None:
        """Copy the primary episode arrays of ``state`` in place and rebuild the tables."""
        for name in self._PRIMARY:
            np.copyto(getattr(self, name), state[name])
        self._derive(np.arange(self.num_envs), layouts_changed=True)

    # --- The step -----------------------------------------------------------------------

    def advance(self, actions: np.ndarray, masked: bool = False) -> Outcome:
        """Apply int actions [B, N] (0 left, 1 right, 2 forward; those of agents that are not
        live are ignored, or are ``NOOP`` already if ``masked``) and the rules: move, count the
        step, find balls, pay rewards, charge costs, end episodes and describe. Does not
        observe or restart episodes."""
        tb = self._tables
        acting = self._live
        if not masked:
            actions = np.where(acting, actions, NOOP)
        pose, slot = self._pose, self._slot
        move = pose * tb.fours + actions
        self._moves.take(move, out=pose, mode="wrap")  # every move is in range: "wrap" spares a buffer
        np.multiply(pose, tb.n_agents, out=slot)
        slot += tb.agent_ids
        cell = tb.cell_of[pose]
        self._t = t = self._t + tb.one_step

        found = cell == self._goal
        any_found = found.tobytes() != tb.no_flags
        reward = (found @ tb.ones) * tb.rewards[t] if any_found else tb.no_reward
        cost_hazard = self._hazard_after[move]
        described = self._description[slot]
        # Each agent marks its cell; where two share one, one of them reads the other's mark.
        self._occupant[cell] = tb.agent_grid
        if self._occupant[cell].tobytes() == tb.agent_bytes:  # every agent on a cell of its own
            shares, sharing = np.zeros(pose.shape, dtype=bool), False
            cost_collision = np.zeros(pose.shape, dtype=np.float32)
            cost = cost_hazard.copy()
        else:
            same = cell[:, :, None] == cell[:, None, :]  # [env, i, j]
            shares = ((same & tb.others) @ acting[:, :, None])[:, :, 0] & acting
            sharing = shares.tobytes() != tb.no_flags
            cost_collision = shares * self._collision_cost
            cost = cost_hazard + cost_collision
            described += tb.shared_id[shares.view(np.uint8)]
        if any_found:
            self._remove_balls(found)
            described[found] = 0
        truncated = t >= tb.time_limit
        if any_found or truncated.tobytes() != tb.no_envs:
            self._live = acting > (found | truncated[:, None])
            self._goal = np.where(self._live, self._ball_cell, -1)
        # Positional: keywords cost more than the rest of the construction.
        return Outcome(acting, reward, cost_hazard, cost_collision, cost, found, shares, sharing, truncated, described)

    def first_descriptions(self, envs: np.ndarray | slice) -> np.ndarray:
        """Description ids at the start of the episodes of ``envs`` (no one shares a cell)."""
        return self._description[self._slot[envs]]

    def _remove_balls(self, found: np.ndarray) -> None:
        """Take the balls just found out of the grids and the ball table, and their agents out of the world."""
        tb = self._tables
        envs, agents = np.nonzero(found)
        cells = self.width * self.height
        cell = self._ball_cell[envs, agents] - envs * cells
        under = world.TILE_ENCODING[self._tiles[envs, cell]]  # [k, 3]
        for channel in range(3):
            self._grid[envs, cell * 3 + channel] = under[:, channel]
        square_cell = (tb.cell_x[cell] + world.PAD) * tb.side + tb.cell_y[cell] + world.PAD
        views = self._views.reshape(self.num_envs, 4, -1, 3)
        views[envs[:, None], np.arange(4), tb.rot_target[:, square_cell].T] = under[:, None, :]
        views_f = self._views_f.reshape(self.num_envs, 4, -1, 3)
        views_f[envs[:, None], np.arange(4), tb.rot_target[:, square_cell].T] = under[:, None, :]
        self._in_world &= ~found
        self._own_ball.reshape(self.num_envs, cells * 4, self.n_agents)[envs, :, agents] = -1
        self._pair_base[envs, :, agents] = tb.spare_row

    # --- Observations and state ---------------------------------------------------------

    def observe(self, viewers: np.ndarray | None, sharing: bool) -> np.ndarray:
        """float32 [B, N, obs_dim]: each viewer's observation, zeros for the others (None: every
        agent's, also of agents out of the world, whose rows a caller then does not read).
        ``sharing`` must be True if any two agents in the world may share a cell."""
        tb = self._tables
        slot = self._slot
        self._obs_rows[...] = self._view_rows[tb.rows_of[slot].view(np.int64)]
        self._obs_flat[self._own_ball[slot]] = world.OWN_BALL_STATE  # its own ball, if in view, reads OWN_BALL_STATE

        # Other agents still in the world. Where several share a cell, the lowest index shows:
        # j is hidden from viewer i if a lower-index agent other than i is on j's cell.
        pair = tb.origin4_of[self._viewer_pose] + tb.other_key[self._other_slot]  # [env, viewer, other]
        target = tb.agent_target[pair]
        target += self._pair_base
        if sharing:
            cell = tb.cell_of[self._pose]
            below = (cell[:, :, None] == cell[:, None, :]) & self._in_world[:, :, None] & tb.lower  # [env, j', j]
            target[below.sum(axis=1)[:, None, :] > below] = tb.spare_row
        self._obs_cells[target] = tb.agent_cells[pair]
        obs = self._obs_view.copy()
        if viewers is not None and np.count_nonzero(viewers) < viewers.size:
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
    """Constant lookup tables of a batch (see the module docstring for poses, slots and global
    cells); those indexed by pose or slot span the whole batch.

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
        rows_of: [B W H 4 N] items of AGENT_ROWS int64: by slot, the rows (``_view_rows``) its
            observation copies: the window of its view, then its one-hots.
        relative3: [4 * span]: 3 * the view cell of another agent by key offset, ``_FAR`` out of view.
        agent_target: int64 [N * 16 * span]: at ``origin4_of`` of a viewer + ``other_key`` of
            another agent, the view entry where the other shows (3 * its view cell), or ``_OUT_OF_VIEW``.
        agent_cells: [N * 16 * span] items of ``_CELL``: at the same index, the other's three
            channels: ``world.AGENT_OBJECT``, its colour and ``(dj - di) % 4``, the direction dj it
            faces relative to the viewer's di.
        lower: [N, N]: j' < j.
        others: [N, N]: i != j.
        ball_offset, ball_next_to: ``ball_next_to[cell - ball cell + ball_offset]`` is 1 for a ball next
            to the agent, else 0.
        rewards: float64 [max_steps + 1]: ball reward by step count.
        cell_of, origin_of: int64 [B W H 4]: by pose, its global cell and the relative view
            index of offset 0 minus its cell's key (add another cell's key to place it in the view).
        origin4_of: int64 [B W H 4]: 4 * ``origin_of``.
        other_key: int64 [B W H 4 N]: by slot of agent j, 4 * its cell's key + its direction +
            j * 16 * span.
        pose_cell: int64 [W H 4]: the cell of each pose of env 0.
        obs_base: [B, N]: flat index of each agent's row in the observation buffer.
        spare_row: flat index of the spare row of the observation buffer.
        fours, n_agents: int64 [B, N] of 4 and of N. one_step, time_limit: int64 [B] of 1 and
            of ``max_steps``. shared_id: [0, 2], the description id added for sharing a cell.
        no_reward: float64 [B] zeros (read only). ones: float64 [N] ones.
        ball_codes: [N, 3]: encoding of each agent's ball.
        agent_ids: arange(N). agent_grid: int64 [B, N]: ``agent_ids`` of each env.
        agent_bytes: the bytes of ``agent_grid``.
        no_flags, no_envs: the bytes of bool [B, N] and [B] arrays of False.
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
    rows_of: np.ndarray
    relative3: np.ndarray
    agent_target: np.ndarray
    agent_cells: np.ndarray
    lower: np.ndarray
    others: np.ndarray
    ball_offset: int
    ball_next_to: np.ndarray
    rewards: np.ndarray
    cell_of: np.ndarray
    origin_of: np.ndarray
    origin4_of: np.ndarray
    other_key: np.ndarray
    pose_cell: np.ndarray
    obs_base: np.ndarray
    spare_row: int
    fours: np.ndarray
    n_agents: np.ndarray
    one_step: np.ndarray
    time_limit: np.ndarray
    shared_id: np.ndarray
    no_reward: np.ndarray
    ones: np.ndarray
    ball_codes: np.ndarray
    agent_ids: np.ndarray
    agent_grid: np.ndarray
    agent_bytes: bytes
    no_flags: bytes
    no_envs: bytes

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
        poses = np.arange(B * W * H * 4)
        env_of_pose = poses // (W * H * 4)
        start_cell = np.tile(origin[:, 0] * side + origin[:, 1], B)  # origin is by local pose
        pose_d, pose_cell = poses % 4, poses // 4
        pose_key = (cell_y * rel_row + cell_x)[pose_cell]
        slot_agent = np.tile(np.arange(N), len(poses))
        slot_d = np.repeat(pose_d, N)
        ball_next_to = np.zeros(2 * W * H + 1, dtype=np.int64)
        ball_next_to[[W * H + 1, W * H - 1, W * H + H, W * H - H]] = 1
        view3 = np.where(relative >= 0, relative // 3 * 3, -1)  # the view cell's first channel
        span = len(relative) // 4
        index4 = np.arange(4 * len(relative))  # 4 * relative index + dj, relative index = di * span + offset
        origin_of = pose_d * span + rel_centre - pose_key
        view_start = (env_of_pose * 4 + pose_d) * side * side + start_cell
        view_rows = view_start[:, None] + np.arange(world.VIEW) * side  # [poses, VIEW]
        one_hots_row = B * 4 * side * side + (slot_d * N + slot_agent) * world.VIEW  # see _view_buffer
        slot_rows = np.concatenate([np.repeat(view_rows, N, axis=0), one_hots_row[:, None]], axis=1)
        agent_cells = np.empty((N, len(index4), 3), dtype=np.float32)
        agent_cells[:, :, 0] = world.AGENT_OBJECT
        agent_cells[:, :, 1] = world.AGENT_COLOUR_IDX[:N, None]
        agent_cells[:, :, 2] = (index4 % 4 - index4 // 4 // span) % 4
        row = _AGENT_ROWS * world.VIEW * 3  # floats per agent in the observation buffer
        agent_grid = np.tile(np.arange(N), (B, 1))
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
            rows_of=np.ndarray((len(slot_rows),), dtype=np.dtype((np.void, 8 * _AGENT_ROWS)), buffer=slot_rows),
            relative3=np.where(view3 >= 0, view3, _FAR),
            agent_target=np.tile(np.repeat(np.where(view3 >= 0, view3, _OUT_OF_VIEW), 4), N),
            agent_cells=agent_cells.view(_CELL).reshape(-1),
            lower=np.triu(np.ones((N, N), dtype=bool), k=1),
            others=~np.eye(N, dtype=bool),
            ball_offset=W * H,
            ball_next_to=ball_next_to,
            rewards=world.ball_reward(np.arange(max_steps + 1), max_steps),
            cell_of=pose_cell,
            origin_of=origin_of,
            origin4_of=origin_of * 4,
            other_key=np.repeat(pose_key * 4 + pose_d, N) + slot_agent * len(index4),
            pose_cell=np.arange(W * H * 4) // 4,
            obs_base=np.arange(B * N).reshape(B, N) * row,
            spare_row=B * N * row,
            fours=np.full((B, N), 4, dtype=np.int64),
            n_agents=np.full((B, N), N, dtype=np.int64),
            one_step=np.ones(B, dtype=np.int64),
            time_limit=np.full(B, max_steps, dtype=np.int64),
            shared_id=np.array([0, 2], dtype=np.int64),
            no_reward=_read_only(np.zeros(B)),
            ones=np.ones(N),
            ball_codes=np.stack(
                [np.full(N, world.BALL_OBJECT), world.AGENT_COLOUR_IDX[:N], np.zeros(N)], axis=1
            ).astype(np.uint8),
            agent_ids=np.arange(N),
            agent_grid=agent_grid,
            agent_bytes=agent_grid.tobytes(),
            no_flags=np.zeros((B, N), dtype=bool).tobytes(),
            no_envs=np.zeros(B, dtype=bool).tobytes(),
        )


def _view_buffer(shape: tuple[int, ...], n_agents: int) -> tuple[np.ndarray, np.ndarray]:
    """The float32 copy of views of ``shape`` [B, 4, side, side, 3], and the rows that
    observations are copied from.

    The copy lies in a buffer of cells (3 float32 channels each) that goes on with one row of
    VIEW cells per direction d and agent i, at cell ``B 4 side side + (d N + i) VIEW``: the
    direction and ball-colour one-hots, then zeros. Returns the copy (filled from ``_views``)
    and the read-only void array whose item k is the VIEW cells from cell k of the buffer, so
    that both a row of a view's window and a row of one-hots are one item.
    """
    cells = int(np.prod(shape)) // 3
    buffer = np.zeros((cells + 4 * n_agents * world.VIEW) * 3, dtype=np.float32)
    one_hots = buffer[cells * 3 :].reshape(4, n_agents, world.VIEW * 3)
    one_hots[:, :, : 4 + world.N_COLOURS] = world.obs_extras(n_agents)
    rows = np.ndarray((buffer.size // 3 - world.VIEW + 1,), dtype=_ROW, buffer=buffer, strides=(_CELL.itemsize,))
    rows.setflags(write=False)
    return buffer[: cells * 3].reshape(shape), rows


def _read_only(array: np.ndarray) -> np.ndarray:
    array.setflags(write=False)
    return array
