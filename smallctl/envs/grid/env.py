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

The rules run in :class:`~smallctl.envs.grid.rules.GridRules` with one env, the same code
:class:`~smallctl.envs.grid.batched.BatchedGridEnv` runs on a batch; this class adds the
PettingZoo dicts, the episode seeds, the texts and the rendering.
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
from smallctl.envs.grid.layouts import Layout, RouteFigures, constraint_rng, layout_source
from smallctl.envs.grid.render import render_grid
from smallctl.envs.grid.rules import (
    COSTS,
    DEFAULT_MAX_STEPS,
    NOOP,
    GridRules,
    check_max_steps,
    check_seed,
    forbidden_tiles,
)
from smallctl.envs.grid.scripted import ShortestPathPolicy

__all__ = ["DEFAULT_MAX_STEPS", "GridEnv", "check_max_steps", "check_seed", "forbidden_tiles"]

_ONE = np.zeros(1, dtype=np.int64)
"""The env index of the single episode in the rules' arrays."""
_HAZARD, _COLLISION = COSTS
"""The info keys of the two cost parts (``Outcome.cost_hazard`` and ``Outcome.cost_collision``)."""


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
        source = layout_source(layout, n_agents, layout_seed)
        if render_mode not in (None, "rgb_array"):
            raise ConfigError(f"unknown render_mode {render_mode!r}", "use render_mode='rgb_array' or None")
        self.render_mode = render_mode
        self._rules = GridRules(1, source, max_steps)
        self.max_steps = self._rules.max_steps
        self.n_agents = source.n_agents
        self.possible_agents = [f"agent_{i}" for i in range(self.n_agents)]
        self.agents: list[str] = []
        self.descriptions: tuple[str, ...] = desc.DESCRIPTIONS
        self.width, self.height = source.width, source.height
        self.layout_figures: tuple[RouteFigures, ...] = source.figures
        self.obs_layout = world.OBS_LAYOUT
        """Which observation entries are codes (the view) for a learner to one-hot encode."""

        self._obs_spaces = {
            a: gymnasium.spaces.Box(0.0, world.OBS_HIGH, dtype=np.float32) for a in self.possible_agents
        }
        self._act_spaces = {a: gymnasium.spaces.Discrete(3) for a in self.possible_agents}
        self.state_space = gymnasium.spaces.Box(
            0.0, world.state_high(self.width, self.height, self.n_agents), dtype=np.float32
        )
        self._actions = np.full((1, self.n_agents), NOOP, dtype=np.int64)  # NOOP but for live agents
        self._action_row = self._actions[0]
        self._live: list[int] = []  # agents that still act (env.agents), by index
        self._seed_stream: np.random.Generator | None = None
        # The texts of every pose; a fixed layout (tiles and balls) keeps them across episodes.
        self._fixed_layout = source.fixed is not None
        self._text: desc.RawText | None = None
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
        self._rules.start(_ONE, [self.episode_seed], forbidden[None], np.array([self.constraint.collisions]))
        self._live = list(range(self.n_agents))
        self._balls_in = (1 << self.n_agents) - 1  # bit i: agent i's ball is in the world
        self.agents = list(self.possible_agents)
        if self._text is None or not self._fixed_layout:
            self._text = desc.RawText(self._tiles, self._balls)
        self._policy: ShortestPathPolicy | None = None

        obs = self._rules.observe(None, sharing=False)[0]
        described, vocabulary = self._rules.first_descriptions(_ONE)[0].tolist(), self.descriptions
        infos = {
            name: {"text": text, "description": vocabulary[did], "description_id": did}
            for name, text, did in zip(self.agents, self._texts(self._live), described)
        }
        for name, figures in zip(self.possible_agents, self.layout_figures):
            infos[name]["layout"] = figures.as_dict()
        return dict(zip(self.agents, obs)), infos

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        """Advance one step with one action per live agent (actions of others are ignored)."""
        acting, acting_names = self._live, self.agents
        if not acting:
            raise RuntimeError("step() called on a finished episode; call reset() first")
        try:
            chosen = [int(actions[name]) for name in acting_names]
        except KeyError as missing:
            raise ValueError(f"no action for live agent {missing.args[0]}") from None
        if min(chosen) < 0 or max(chosen) > 2:
            raise ValueError(f"actions must be 0 (left), 1 (right) or 2 (forward), got {chosen}")
        row = self._action_row
        for i, a in zip(acting, chosen):
            row[i] = a
        out = self._rules.advance(self._actions, masked=True)
        (found,), (truncated,) = out.found.tolist(), out.truncated.tolist()
        if True in found:
            self._remove(found)
            terminations = {name: found[i] for name, i in zip(acting_names, acting)}
        else:
            terminations = dict.fromkeys(acting_names, False)
        if truncated:
            self._live, self.agents = [], []

        obs = self._rules.observe(None, sharing=out.sharing)[0]
        texts = self._texts(acting)
        ((hazard,), (collision,), (total,)) = out.cost_hazard.tolist(), out.cost_collision.tolist(), out.cost.tolist()
        (described,), vocabulary = out.description_id.tolist(), self.descriptions
        infos = {
            name: {
                _HAZARD: hazard[i],
                _COLLISION: collision[i],
                "cost": total[i],
                "text": text,
                "description": vocabulary[described[i]],
                "description_id": described[i],
            }
            for name, i, text in zip(acting_names, acting, texts)
        }
        rewards = dict.fromkeys(acting_names, out.reward.tolist()[0])
        truncations = dict.fromkeys(acting_names, truncated)
        return {name: obs[i] for name, i in zip(acting_names, acting)}, rewards, terminations, truncations, infos

    def _remove(self, found: list[bool]) -> None:
        """Take the agents that ``found`` their ball (by index) out of the live agents."""
        row = self._action_row
        for i in self._live:
            if found[i]:
                row[i] = NOOP  # the actions of agents that are not live stay NOOP
                self._balls_in -= 1 << i
        self._live = [i for i in self._live if not found[i]]
        self.agents = [self.possible_agents[i] for i in self._live]

    def state(self) -> np.ndarray:
        """float32 global state for a centralised critic, ``state_space.shape`` long:

        * the full grid encoding [width, height, 3] (minigrid's ``Grid.encode`` layout) of
          the tiles and the balls still in the grid, flattened;
        * per agent: x, y, direction, 1, ball x, ball y while it is in the world (it has not
          found its ball; truncated agents still are), all 0 once it has found its ball;
        * the time ``t / max_steps``.
        """
        return self._rules.states(_ONE)[0]

    def render(self) -> np.ndarray | None:
        """The whole grid with every agent and ball in its colour (``render_mode="rgb_array"``)."""
        if self.render_mode is None:
            gymnasium.logger.warn("GridEnv.render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        x, y, d, balls_at = self._x, self._y, self._d, self._balls
        in_world = self._in_world
        balls = {balls_at[i]: i for i in in_world}
        agents = [(i, x[i], y[i], d[i]) for i in in_world]
        return render_grid(self._tiles, balls, agents)

    def close(self) -> None:
        """Nothing to release."""

    # --- Scripted policy ----------------------------------------------------------------

    def scripted_actions(self) -> dict[str, int]:
        """Actions of the scripted policy (:mod:`smallctl.envs.grid.scripted`) for the live agents."""
        if self._policy is None:
            self._policy = ShortestPathPolicy(self._tiles, self._balls, self._rules._forbidden[0])
        x, y, d = self._x, self._y, self._d
        return {self.possible_agents[i]: self._policy.action(i, x[i], y[i], d[i]) for i in self._live}

    # --- The episode as Python values -----------------------------------------------------

    @property
    def _tiles(self) -> np.ndarray:
        """uint8 [width, height]: the episode's tile codes."""
        return self._rules._tiles[0].reshape(self.width, self.height)

    @property
    def _x(self) -> list[int]:
        """Each agent's column."""
        return ((self._rules._pose[0] >> 2) // self.height).tolist()

    @property
    def _y(self) -> list[int]:
        """Each agent's row."""
        return ((self._rules._pose[0] >> 2) % self.height).tolist()

    @property
    def _d(self) -> list[int]:
        """Each agent's direction."""
        return (self._rules._pose[0] & 3).tolist()

    @property
    def _balls(self) -> list[tuple[int, int]]:
        """Each agent's ball (x, y), found or not."""
        return [divmod(cell, self.height) for cell in self._rules._ball_cell[0].tolist()]

    @property
    def _in_world(self) -> list[int]:
        """The agents (and balls) not yet found, by index."""
        return np.flatnonzero(self._rules._in_world[0]).tolist()

    def _texts(self, agents: list[int]) -> list[str]:
        """The raw texts of ``agents`` (by index) where they stand now."""
        return self._text.texts(self._rules._pose.tolist()[0], agents, self._balls_in)
