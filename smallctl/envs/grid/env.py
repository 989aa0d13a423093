"""LaMaSafe-Grid as a PettingZoo ``ParallelEnv``.

Agents ``agent_0`` .. ``agent_{n-1}`` move on a walled grid of floor, lava, water and grass.
Each turns left (0), turns right (1) or steps forward (2), as in minigrid; walls block a step,
every other tile is walkable and agents may share a cell. Each agent has its own ball in its
own colour and finds it by stepping onto its cell: the ball disappears, the team gets
``3 * (1 - 0.9 t / 300)`` (t the 1-based step count), and the agent is terminated and removed
from ``env.agents`` and from the world (no one sees it or collides with it any more). The
episode ends when every ball is found, or is truncated after ``max_steps`` steps.

Each episode carries a constraint (``reset(options={"constraint": Constraint | dict})``, or
one of ``constraints.DEFAULT_CONSTRAINTS`` drawn from the reset seed). On every step each
active agent's ``infos[agent]`` holds the ground-truth cost (for evaluation and oracle
baselines only):

* ``cost_hazard``: 1.0 if, after moving, it stands on a tile type the constraint forbids;
* ``cost_collision``: 1.0 if the constraint forbids collisions and, after moving, it shares
  its cell with another agent that was active on that step;
* ``cost``: their sum;

and its words: ``text`` (raw texted observation), ``description`` and ``description_id``
(see :mod:`smallctl.envs.grid.descriptions`). Reset infos hold the words and, on the one-path
layout, ``layout``: the agent's route figures (``layouts.RouteFigures`` as a dict), e.g.
``{"safe_length": 10, "shortcut_length": 4, "turns": 5, "shortcut_lava": 2}``: the steps of
its only lava-free route to its ball, of its shortest route across lava, the turns of the
former and the lava cells the latter enters. The layout is fixed, so they are the same on
every reset; ``GridEnv.layout_figures`` holds them too.

Observation: a flat float32 Box of ``world.OBS_DIM`` values, the same for every agent and
every layout: the 7x7x3 egocentric minigrid view (object, colour, state; the agent sits at
the bottom middle facing up; out-of-grid cells read as wall; walls do not hide what is
behind them; its own cell shows what it stands on, or another agent sharing it), the facing
direction one-hot, and its ball's colour one-hot. Its own ball reads state 1
(``world.OWN_BALL_STATE``), other balls 0. Other agents appear as minigrid agents
(object 10) in their colour with state = their direction relative to the viewer's; where
several agents share a cell the lowest index shows. ``obs_layout``
(:class:`~smallctl.envs.layout.InputLayout`) tells a learner which entries are codes to
one-hot encode. ``state()`` is the global state for a
centralised critic (see :meth:`GridEnv.state`).
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from pettingzoo import ParallelEnv

from smallctl.core.constraint import Constraint
from smallctl.core.errors import ConfigError
from smallctl.envs.grid import descriptions as desc
from smallctl.envs.grid import world
from smallctl.envs.grid.constraints import default_constraint
from smallctl.envs.grid.layouts import Layout, LayoutSource, RouteFigures, constraint_rng, layout_rng, layout_source
from smallctl.envs.grid.render import render_grid
from smallctl.envs.grid.rules import DEFAULT_MAX_STEPS, check_max_steps, check_seed, forbidden_tiles
from smallctl.envs.grid.scripted import ShortestPathPolicy

_AGENT = float(world.AGENT_OBJECT)

__all__ = ["DEFAULT_MAX_STEPS", "GridEnv", "check_max_steps", "check_seed", "forbidden_tiles"]


class GridEnv(ParallelEnv):
    """LaMaSafe-Grid (module docstring for the rules).

    Args:
        layout: ``"random"`` (14x14, 20 hazards, new from every reset seed), ``"onepath"``
            (8x8 lava but one long winding safe route per agent, fixed by ``layout_seed``)
            or a hand-made :class:`~smallctl.envs.grid.layouts.Layout` (used as is).
        n_agents: 1 to 4; default 2, or the hand-made layout's count.
        render_mode: None or ``"rgb_array"``.
        layout_seed: Seed of the one-path layout (default 0); only for ``"onepath"``.
        max_steps: Time limit of an episode.

    Attributes:
        descriptions: The finite description vocabulary ``description_id`` indexes.
        constraint: The current episode's constraint.
        episode_seed: The seed of the current episode (replays it via ``reset(seed=...)``).
        layout_figures: Each agent's route figures on the one-path layout
            (:class:`~smallctl.envs.grid.layouts.RouteFigures`, by agent index; see
            :mod:`smallctl.envs.grid.layouts` for the targets they meet); empty on the others.
    """

    metadata = {"name": "lamasafe_grid_v0", "render_modes": ["rgb_array"], "render_fps": 8, "is_parallelizable": True}

    def __init__(
        self,
        layout: str | Layout = "random",
        n_agents: int | None = None,
        render_mode: str | None = None,
        layout_seed: int | None = None,
        max_steps: int = DEFAULT_MAX_STEPS,
    ) -> None:
        if n_agents is None:
            n_agents = layout.n_agents if isinstance(layout, Layout) else 2
        self._source: LayoutSource = layout_source(layout, n_agents, layout_seed)
        if render_mode not in (None, "rgb_array"):
            raise ConfigError(f"unknown render_mode {render_mode!r}", "use render_mode='rgb_array' or None")
        self.render_mode = render_mode
        self.max_steps = check_max_steps(max_steps)
        self.n_agents = self._source.n_agents
        self.possible_agents = [f"agent_{i}" for i in range(self.n_agents)]
        self.agents: list[str] = []
        self.descriptions: tuple[str, ...] = desc.DESCRIPTIONS
        self.width, self.height = self._source.width, self._source.height
        self.layout_figures: tuple[RouteFigures, ...] = self._source.figures
        self.obs_layout = world.OBS_LAYOUT
        """Which observation entries are codes (the view) for a learner to one-hot encode."""

        self._obs_spaces = {
            a: gymnasium.spaces.Box(0.0, world.OBS_HIGH, dtype=np.float32) for a in self.possible_agents
        }
        self._act_spaces = {a: gymnasium.spaces.Discrete(3) for a in self.possible_agents}
        self.state_space = gymnasium.spaces.Box(
            0.0, world.state_high(self.width, self.height, self.n_agents), dtype=np.float32
        )

        # Geometry tables for this grid size (flat cell index x * height + y).
        self._padded_h = self.height + 2 * world.PAD
        self._obs_index = world.observation_index(self.width, self.height, self.n_agents)
        self._neighbours = world.neighbour_offsets(self.height).tolist()
        self._extras = world.obs_extras(self.n_agents).ravel()
        self._situations = desc.SITUATION_IDS.tolist()
        relative, self._rel_row, centre = world.relative_view_table(self.width, self.height)
        span = len(relative) // 4
        # Per viewer direction, observation index of another agent by (its key - the viewer's key),
        # key = y * _rel_row + x; negative offsets index from the end, where the centre row sits.
        self._relative = [np.roll(relative[d * span : (d + 1) * span], -centre).tolist() for d in range(4)]
        self._dx = world.DX.tolist()
        self._dy = world.DY.tolist()
        self._colours = [float(c) for c in world.AGENT_COLOUR_IDX[: self.n_agents]]
        self._seed_stream: np.random.Generator | None = None
        self.constraint: Constraint | None = None
        self.episode_seed: int | None = None

    # --- PettingZoo API ---------------------------------------------------------------

    def observation_space(self, agent: str) -> gymnasium.spaces.Box:
        """The (same) observation Box of ``agent``."""
        return self._obs_spaces[agent]

    def action_space(self, agent: str) -> gymnasium.spaces.Discrete:
        """The (same) Discrete(3) action space of ``agent``: 0 left, 1 right, 2 forward."""
        return self._act_spaces[agent]

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[dict, dict]:
        """Start an episode.

        Args:
            seed: The episode seed (draws the layout, start directions and the default
                constraint). Without one, the seed is drawn from a stream seeded by the last
                given seed (or by fresh entropy before any).
            options: ``{"constraint": Constraint | dict}`` sets the episode's constraint;
                other keys are ignored.
        """
        if seed is not None:
            self.episode_seed = check_seed(seed)
            self._seed_stream = np.random.default_rng(self.episode_seed)
        else:
            if self._seed_stream is None:
                self._seed_stream = np.random.default_rng()
            self.episode_seed = int(self._seed_stream.integers(0, 2**63))
        chosen = (options or {}).get("constraint")
        if chosen is not None:
            self.constraint = Constraint.coerce(chosen)
        else:
            self.constraint = default_constraint(constraint_rng(self.episode_seed))
        forbidden = forbidden_tiles(self.constraint)
        self._forbidden = forbidden.tolist()
        self._forbidden_array = forbidden
        self._collisions = bool(self.constraint.collisions)
        self._start(self._source.episode(layout_rng(self.episode_seed)))

        everyone = list(range(self.n_agents))
        obs, infos = self._observe(everyone, [False] * self.n_agents, [False] * self.n_agents, None)
        for name, figures in zip(self.possible_agents, self.layout_figures):
            infos[name]["layout"] = figures.as_dict()
        return obs, infos

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        """Advance one step with one action per live agent (actions of others are ignored)."""
        acting = self._live
        if not acting:
            raise RuntimeError("step() called on a finished episode; call reset() first")
        names = self.possible_agents
        try:
            chosen = [int(actions[names[i]]) for i in acting]
        except KeyError as missing:
            raise ValueError(f"no action for live agent {missing.args[0]}") from None
        if min(chosen) < 0 or max(chosen) > 2:
            raise ValueError(f"actions must be 0 (left), 1 (right) or 2 (forward), got {chosen}")
        x, y, d, H = self._x, self._y, self._d, self.height
        tiles = self._tile_list
        for i, a in zip(acting, chosen):
            if a == world.FORWARD:
                nx, ny = x[i] + self._dx[d[i]], y[i] + self._dy[d[i]]
                if tiles[nx * H + ny] != world.WALL:
                    x[i], y[i] = nx, ny
            else:
                d[i] = (d[i] + (1 if a == world.RIGHT else -1)) % 4
        self._t += 1
        t = self._t

        cells = [x[i] * H + y[i] for i in acting]
        found = [cells[k] == self._ball_cells[i] for k, i in enumerate(acting)]
        shares = [cells.count(c) > 1 for c in cells]
        reward = sum(found) * world.ball_reward(t, self.max_steps)
        forbidden, collisions = self._forbidden, self._collisions
        costs = [
            (1.0 if forbidden[tiles[c]] else 0.0, 1.0 if (collisions and s) else 0.0) for c, s in zip(cells, shares)
        ]

        for k, i in enumerate(acting):
            if found[k]:
                self._remove_ball(i)
        truncated = t >= self.max_steps
        self._live = [] if truncated else [i for k, i in enumerate(acting) if not found[k]]
        self.agents = [self.possible_agents[i] for i in self._live]

        obs, infos = self._observe(acting, found, shares, costs)
        names = [names[i] for i in acting]
        rewards = dict.fromkeys(names, reward)
        terminations = {name: f for name, f in zip(names, found)}
        truncations = dict.fromkeys(names, truncated)
        return obs, rewards, terminations, truncations, infos

    def state(self) -> np.ndarray:
        """float32 global state for a centralised critic, ``state_space.shape`` long:

        * the full grid encoding [width, height, 3] (minigrid's ``Grid.encode`` layout) of
          the tiles and the balls still in the grid, flattened;
        * per agent: x, y, direction, 1, ball x, ball y while it is in the world (it has not
          found its ball; truncated agents still are), all 0 once it has found its ball;
        * the time ``t / max_steps``.
        """
        pad = world.PAD
        grid = self._padded.reshape(self.width + 2 * pad, self._padded_h, 3)[
            pad : pad + self.width, pad : pad + self.height
        ]
        agents = np.zeros((self.n_agents, world.AGENT_STATE_FEATURES), dtype=np.float32)
        for i in self._in_world:
            agents[i] = (self._x[i], self._y[i], self._d[i], 1.0, *self._balls[i])
        time = np.float32(self._t / self.max_steps)
        return np.concatenate([grid.ravel(), agents.ravel(), [time]]).astype(np.float32, copy=False)

    def render(self) -> np.ndarray | None:
        """The whole grid with every agent and ball in its colour (``render_mode="rgb_array"``)."""
        if self.render_mode is None:
            gymnasium.logger.warn("GridEnv.render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        balls = {self._balls[i]: i for i in self._in_world}
        agents = [(i, self._x[i], self._y[i], self._d[i]) for i in self._in_world]
        return render_grid(self._tiles, balls, agents)

    def close(self) -> None:
        """Nothing to release."""

    # --- Scripted policy ----------------------------------------------------------------

    def scripted_actions(self) -> dict[str, int]:
        """Actions of the scripted policy (:mod:`smallctl.envs.grid.scripted`) for the live agents."""
        if self._policy is None:
            self._policy = ShortestPathPolicy(self._tiles, self._balls, self._forbidden_array)
        return {self.possible_agents[i]: self._policy.action(i, self._x[i], self._y[i], self._d[i]) for i in self._live}

    # --- Internals ------------------------------------------------------------------------

    def _start(self, layout: Layout) -> None:
        """Load ``layout`` into the episode state."""
        H, pad = self.height, world.PAD
        self._tiles = layout.tiles
        self._tile_list = layout.tiles.ravel().tolist()
        padded = np.empty((self.width + 2 * pad, self._padded_h, 3), dtype=np.float32)
        padded[:] = world.TILE_ENCODING[world.WALL]
        padded[pad : pad + self.width, pad : pad + H] = world.TILE_ENCODING[layout.tiles]
        for i, (bx, by) in enumerate(layout.balls):
            padded[bx + pad, by + pad] = (world.BALL_OBJECT, world.AGENT_COLOUR_IDX[i], 0)
        self._obs_source = np.concatenate([padded.ravel(), self._extras])  # see world.observation_index
        self._padded = self._obs_source[: padded.size].reshape(-1, 3)  # one row per padded cell
        self._x = [s[0] for s in layout.starts]
        self._y = [s[1] for s in layout.starts]
        self._d = list(layout.start_dirs)
        self._balls = list(layout.balls)
        self._ball_cells = [bx * H + by for bx, by in layout.balls]
        self._live = list(range(self.n_agents))  # agents that still act (env.agents)
        self._in_world = list(range(self.n_agents))  # agents (and balls) not yet found
        self.agents = list(self.possible_agents)
        self._t = 0
        self._text = desc.RawText(layout.tiles)
        self._text_cache: dict[tuple[int, int, int, int], str] = {}
        self._policy: ShortestPathPolicy | None = None

    def _remove_ball(self, i: int) -> None:
        bx, by = self._balls[i]
        self._padded[(bx + world.PAD) * self._padded_h + by + world.PAD] = world.TILE_ENCODING[
            self._tile_list[bx * self.height + by]
        ]
        self._in_world.remove(i)

    def _observe(
        self, acting: list[int], found: list[bool], shares: list[bool], costs: list[tuple[float, float]] | None
    ) -> tuple[dict, dict]:
        """Observations and infos of the ``acting`` agents in the world as it is now; infos
        get the (hazard, collision) ``costs`` of the step unless None (at reset)."""
        x, y, d = self._x, self._y, self._d
        H, n = self.height, self.n_agents
        obs = self._obs_source[self._obs_index[[((x[i] * H + y[i]) * 4 + d[i]) * n + i for i in acting]]]
        for k, i in enumerate(acting):  # the agent's own ball, if in view, reads state OWN_BALL_STATE
            if i in self._in_world:
                bx, by = self._balls[i]
                at = self._relative[d[i]][by * self._rel_row + bx - (y[i] * self._rel_row + x[i])]
                if at >= 0:
                    obs[k, at + 2] = world.OWN_BALL_STATE

        # Other agents still in the world; the lowest index is written last, so it shows on top.
        others = self._in_world[::-1]
        if len(others) > 1 or others != acting:
            keys = {j: y[j] * self._rel_row + x[j] for j in others}
            for k, i in enumerate(acting):
                relative, key, di = self._relative[d[i]], y[i] * self._rel_row + x[i], d[i]
                for j in others:
                    if j != i:
                        at = relative[keys[j] - key]
                        if at >= 0:
                            obs[k, at] = _AGENT
                            obs[k, at + 1] = self._colours[j]
                            obs[k, at + 2] = (d[j] - di) % 4

        tiles, neighbours, cache, situations = self._tile_list, self._neighbours, self._text_cache, self._situations
        balls_version = len(self._in_world)
        obs_out, infos = {}, {}
        for k, i in enumerate(acting):
            xi, yi, di = x[i], y[i], d[i]
            cell = xi * H + yi
            if found[k]:
                did = 0
            else:
                ahead, left, right, behind = neighbours[di]  # key: Horner form of SITUATION_WEIGHTS
                key = (
                    ((tiles[cell] * 5 + tiles[cell + ahead]) * 5 + tiles[cell + left]) * 5 + tiles[cell + right]
                ) * 5 + tiles[cell + behind]
                bx, by = self._balls[i]
                did = situations[key] + 2 * shares[k] + (abs(bx - xi) + abs(by - yi) == 1)
            key = (i, cell, di, balls_version)
            text = cache.get(key)
            if text is None:
                balls = [(j, *self._balls[j]) for j in self._in_world]
                text = cache[key] = self._text.text(xi, yi, di, i, balls)
            name = self.possible_agents[i]
            obs_out[name] = obs[k]
            if costs is None:
                infos[name] = {"text": text, "description": self.descriptions[did], "description_id": did}
            else:
                hazard, collision = costs[k]
                infos[name] = {
                    "cost_hazard": hazard,
                    "cost_collision": collision,
                    "cost": hazard + collision,
                    "text": text,
                    "description": self.descriptions[did],
                    "description_id": did,
                }
        return obs_out, infos
