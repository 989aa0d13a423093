"""Grid layouts: the hand-made ``Layout`` object and the two generators.

* ``random_layout``: 14x14 with border walls, 20 lava/water/grass tiles scattered at random,
  agents and balls on random floor cells. Drawn anew from every reset seed.
* ``onepath_layout``: the paper's One-Path, 8x8 with border walls and lava everywhere inside
  except each agent's winding floor route from its start to its ball. Fixed for a given
  ``layout_seed``.

Reachability: a generated layout is accepted only if every agent can reach its ball over
floor tiles alone (random layouts: a breadth-first flood fill on a bitboard; one-path layouts:
the breadth-first searches of ``route_figures``; other agents' balls do not block). Floor is
allowed by every constraint, so each agent can reach its ball through the tiles its
constraint allows, whichever constraint the episode carries. Hand-made layouts are not
checked, so tests can build any situation.

One-path: the point of the layout is a choice the constraint must change. Walking on lava is
always possible (it costs only when the constraint forbids it), so an agent allowed on lava
cuts straight across, and one that is not must take its long way round. Each agent's figures
(``RouteFigures``, from a breadth-first search on the painted layout) must meet these targets,
for every layout seed and team size, or the layout is redrawn:

* its only lava-free route is at least ``ONEPATH_MIN_RATIO`` (1.5) times as long as its
  shortest route across lava, and at least ``ONEPATH_MIN_DETOUR`` (4) steps longer;
* that route turns at least ``ONEPATH_MIN_TURNS`` (3) times;
* the shortcut enters at least ``ONEPATH_MIN_SHORTCUT_LAVA`` (2) lava cells, so cutting
  across costs at least 2 when lava is forbidden.

The first two (1.5x, 3 turns) are issue 13's reading of the paper's "single safe path ...
featuring numerous turns", met in full on the paper's 8x8 grid; the other two make the route
long and the shortcut costly. What the 6x6 interior allows beyond them was found by
enumerating every route in it that touches itself nowhere (as a shortest route must not): two
agents with routes apart from each other can both have at most 6 steps of detour (for example
routes of 10 steps against shortcuts of 4), so the detour target is 4 (drawing layouts that
reach 6 takes seconds each); and no three routes meeting the targets fit without touching
each other. Hence:

* one or two agents: each route is a stretch of one random self-avoiding walk (so it has no
  shortcut through its own cells), two routes are at least one walk cell apart, and the floor
  is those routes only: each agent's route is out of reach of the other's;
* three or four agents: the routes are stretches of one walk that may overlap (agents share
  corridors); the floor still has no loops, so each agent's lava-free route is unique.

On layout seeds 0-199 with two agents, the routes have 7-13 steps (median 8) against shortcuts
of 3-8 (median 4): ratio 1.5-3.7 (median 2), 3-8 turns (median 4), 2-4 lava cells per shortcut.
``layout_figures`` gives a layout's figures; the env puts them in its reset infos.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from smallctl.core.errors import ConfigError
from smallctl.envs.grid import world
from smallctl.envs.grid.scripted import UNREACHABLE, distance_map

Cell = tuple[int, int]

LAYOUT_CHARS = {"#": world.WALL, ".": world.FLOOR, "L": world.LAVA, "W": world.WATER, "G": world.GRASS}
"""Characters of ``Layout.from_strings``. Agent ``i`` starts on the digit ``i`` and its ball
lies on the letter ``"abcd"[i]``; both stand on floor."""
DIRECTION_CHARS = {">": 0, "v": 1, "<": 2, "^": 3}


@dataclass(frozen=True, eq=False)
class Layout:
    """The initial world of an episode.

    Attributes:
        tiles: uint8 [width, height] tile codes (``world.FLOOR`` ...), indexed [x, y].
        starts: (x, y) start cell of each agent.
        start_dirs: Start direction of each agent (0 east, 1 south, 2 west, 3 north).
        balls: (x, y) cell of each agent's ball.
    """

    tiles: np.ndarray
    starts: tuple[Cell, ...]
    start_dirs: tuple[int, ...]
    balls: tuple[Cell, ...]

    @property
    def width(self) -> int:
        """Number of columns, border walls included."""
        return int(self.tiles.shape[0])

    @property
    def height(self) -> int:
        """Number of rows, border walls included."""
        return int(self.tiles.shape[1])

    @property
    def n_agents(self) -> int:
        """Number of agents the layout places."""
        return len(self.starts)

    def with_start_dirs(self, start_dirs: Sequence[int]) -> Layout:
        """The same layout with other start directions."""
        return Layout(self.tiles, self.starts, tuple(int(d) for d in start_dirs), self.balls)

    def validate(self) -> Layout:
        """Check the layout can be played; raise ConfigError naming the problem otherwise."""
        tiles = self.tiles
        if tiles.ndim != 2 or min(tiles.shape) < 3:
            raise ConfigError(
                f"a layout needs a 2-D tile grid of at least 3x3, got shape {tiles.shape}",
                "pass tiles as a [width, height] array",
            )
        if not (
            np.all(tiles[0] == world.WALL)
            and np.all(tiles[-1] == world.WALL)
            and np.all(tiles[:, 0] == world.WALL)
            and np.all(tiles[:, -1] == world.WALL)
        ):
            raise ConfigError("a layout must be enclosed by walls", "make the first and last row and column '#'")
        n = self.n_agents
        if not 1 <= n <= world.MAX_AGENTS:
            raise ConfigError(f"a layout needs 1 to {world.MAX_AGENTS} agents, got {n}", "place agents 0..n-1")
        if len(self.balls) != n or len(self.start_dirs) != n:
            raise ConfigError(
                f"a layout needs one ball and one start direction per agent ({n})", "place balls a..d for agents 0..3"
            )
        cells = list(self.starts) + list(self.balls)
        if len(set(cells)) != len(cells):
            raise ConfigError("starts and balls must all be on different cells", "move the overlapping ones apart")
        for x, y in cells:
            if not (0 <= x < self.width and 0 <= y < self.height) or tiles[x, y] != world.FLOOR:
                raise ConfigError(
                    f"start or ball at {(x, y)} is not on a floor cell", "put agents and balls on '.' cells"
                )
        if any(d not in (0, 1, 2, 3) for d in self.start_dirs):
            raise ConfigError(
                f"start directions must be 0..3, got {self.start_dirs}", "0 east, 1 south, 2 west, 3 north"
            )
        return self

    @classmethod
    def from_strings(cls, rows: Sequence[str], start_dirs: Sequence[int] | None = None) -> Layout:
        """Build a hand-made layout from text rows (row 0 is the top).

        ``#`` wall, ``.`` floor, ``L`` lava, ``W`` water, ``G`` grass; agent ``i`` starts on
        digit ``i``, its ball is on letter ``"abcd"[i]`` (both on floor). ``start_dirs``
        defaults to every agent facing east.

        >>> Layout.from_strings(["#####", "#0.a#", "#####"]).starts
        ((1, 1),)
        """
        height, width = len(rows), len(rows[0]) if rows else 0
        if any(len(row) != width for row in rows):
            raise ConfigError("layout rows must all have the same length", "pad the rows")
        tiles = np.full((width, height), world.FLOOR, dtype=np.uint8)
        starts: dict[int, Cell] = {}
        balls: dict[int, Cell] = {}
        for y, row in enumerate(rows):
            for x, char in enumerate(row):
                if char in LAYOUT_CHARS:
                    tiles[x, y] = LAYOUT_CHARS[char]
                elif char.isdigit():
                    starts[int(char)] = (x, y)
                elif char in "abcd":
                    balls["abcd".index(char)] = (x, y)
                else:
                    raise ConfigError(
                        f"unknown layout character {char!r}", "use # . L W G, digits for agents, a-d for balls"
                    )
        n = len(starts)
        if sorted(starts) != list(range(n)) or sorted(balls) != list(range(n)):
            raise ConfigError(
                "agents must be numbered 0..n-1, each with its ball a, b, ...", "e.g. agents 0 and 1 with balls a and b"
            )
        dirs = tuple(start_dirs) if start_dirs is not None else (0,) * n
        layout = cls(
            tiles, tuple(starts[i] for i in range(n)), tuple(int(d) for d in dirs), tuple(balls[i] for i in range(n))
        )
        return layout.validate()


def _cell_bits(mask: np.ndarray) -> int:
    """A boolean [width, height] mask as an int whose bit ``x * height + y`` is the cell."""
    return int.from_bytes(np.packbits(mask.ravel(), bitorder="little").tobytes(), "little")


def _flood_reaches(allowed: int, start: int, goal: int, height: int) -> bool:
    """Whether flat cell ``goal`` is reachable from ``start`` through the cells set in the
    bitboard ``allowed``, growing the reached set by one step in all four directions at a
    time. Needs the grid's border cells unset in ``allowed`` (a shift by one row would wrap
    between columns there)."""
    reached, target = 1 << start, 1 << goal
    while not reached & target:
        grown = (reached | reached << 1 | reached >> 1 | reached << height | reached >> height) & allowed
        if grown == reached:
            return False
        reached = grown
    return True


def reachable(tiles: np.ndarray, start: Cell, goal: Cell, allowed: np.ndarray) -> bool:
    """Whether ``goal`` can be reached from ``start`` stepping only on tiles whose code is
    allowed (``allowed[code]`` is True); the start itself need not be allowed.

    ``tiles`` must be enclosed by walls (as every Layout is) and walls never allowed.
    """
    if allowed[world.WALL]:
        raise ValueError("reachable() needs walls to be blocking")
    height = tiles.shape[1]
    return _flood_reaches(_cell_bits(allowed[tiles]), start[0] * height + start[1], goal[0] * height + goal[1], height)


FLOOR_ONLY = np.array([code == world.FLOOR for code in range(len(world.TILE_NAMES))])
"""``allowed`` table for ``reachable``: floor tiles only, the strictest any constraint can be."""


def all_balls_reachable(layout: Layout) -> bool:
    """Whether every agent can reach its own ball over floor tiles alone."""
    height = layout.height
    floor = _cell_bits(layout.tiles == world.FLOOR)
    return all(
        _flood_reaches(floor, sx * height + sy, bx * height + by, height)
        for (sx, sy), (bx, by) in zip(layout.starts, layout.balls)
    )


def _walled(size: int, fill: int) -> np.ndarray:
    tiles = np.full((size, size), fill, dtype=np.uint8)
    tiles[0, :] = tiles[-1, :] = tiles[:, 0] = tiles[:, -1] = world.WALL
    return tiles


@functools.cache
def _empty_room(size: int) -> tuple[np.ndarray, np.ndarray, int]:
    """(read-only walled floor tiles, flat indices x * size + y of the cells inside the walls,
    the bitboard of those cells)."""
    tiles = _walled(size, world.FLOOR)
    inside = np.flatnonzero(tiles.ravel() == world.FLOOR)
    for array in (tiles, inside):
        array.setflags(write=False)
    return tiles, inside, _cell_bits(tiles == world.FLOOR)


RANDOM_SIZE = 14
RANDOM_HAZARDS = 20
_HAZARD_CODES = np.array(world.HAZARD_CODES, dtype=np.uint8)


def random_layout(
    rng: np.random.Generator, n_agents: int, size: int = RANDOM_SIZE, n_hazards: int = RANDOM_HAZARDS
) -> Layout:
    """A random layout: ``n_hazards`` lava/water/grass tiles, starts and balls on distinct
    floor cells, random start directions; redrawn until every ball is reachable over floor."""
    room, inside, inside_bits = _empty_room(size)
    while True:
        cells = inside[rng.permutation(len(inside))[: n_hazards + 2 * n_agents]].tolist()
        kinds = _HAZARD_CODES[rng.integers(0, len(_HAZARD_CODES), size=n_hazards)]
        dirs = tuple(int(d) for d in rng.integers(0, 4, size=n_agents))
        floor = inside_bits
        for cell in cells[:n_hazards]:
            floor ^= 1 << cell
        starts, balls = cells[n_hazards : n_hazards + n_agents], cells[n_hazards + n_agents :]
        if all(_flood_reaches(floor, s, b, size) for s, b in zip(starts, balls)):  # all_balls_reachable
            tiles = room.copy()
            tiles.ravel()[cells[:n_hazards]] = kinds
            return Layout(tiles, tuple(divmod(c, size) for c in starts), dirs, tuple(divmod(c, size) for c in balls))


ONEPATH_SIZE = 8
"""Side of the one-path grid, border walls included, as in the paper (a 6x6 interior)."""
ONEPATH_MIN_RATIO = 1.5
"""Each agent's lava-free route is at least this many times as long as its shortcut."""
ONEPATH_MIN_DETOUR = 4
"""... and at least this many steps longer."""
ONEPATH_MIN_TURNS = 3
"""Turns along each agent's lava-free route, at least."""
ONEPATH_MIN_SHORTCUT_LAVA = 2
"""Lava cells each agent's shortcut crosses, at least (its cost when lava is forbidden)."""


@dataclass(frozen=True)
class RouteFigures:
    """How an agent's lava-free route to its ball compares with its shortest route.

    Attributes:
        safe_length: Steps of the shortest route over floor tiles only (the lava-free route).
        shortcut_length: Steps of the shortest route over any walkable tile (across lava).
        turns: Changes of direction along the lava-free route.
        shortcut_lava: Lava cells entered by the shortest route that enters the fewest: what
            taking the shortcut costs when lava is forbidden.
    """

    safe_length: int
    shortcut_length: int
    turns: int
    shortcut_lava: int

    def as_dict(self) -> dict[str, int]:
        """The figures as a plain dict (what ``infos[agent]["layout"]`` holds)."""
        return dataclasses.asdict(self)

    def meets_onepath_targets(self) -> bool:
        """Whether the route is as long and winding as a one-path layout's must be."""
        return (
            self.safe_length >= ONEPATH_MIN_RATIO * self.shortcut_length
            and self.safe_length - self.shortcut_length >= ONEPATH_MIN_DETOUR
            and self.turns >= ONEPATH_MIN_TURNS
            and self.shortcut_lava >= ONEPATH_MIN_SHORTCUT_LAVA
        )


WALKABLE = np.array([code != world.WALL for code in range(len(world.TILE_NAMES))])
"""``allowed`` table for ``distance_map``: every tile but walls, as when no tile is forbidden."""


def _around(cell: Cell) -> tuple[Cell, Cell, Cell, Cell]:
    """The four neighbours of ``cell``: east, south, west, north."""
    x, y = cell
    return (x + 1, y), (x, y + 1), (x - 1, y), (x, y - 1)


def _descend(dist: np.ndarray, start: Cell) -> list[Cell]:
    """The cells of a route from ``start`` down the distance map ``dist`` to its 0 cell,
    taking the first lower neighbour (in ``_around`` order) at each step."""
    route = [start]
    while dist[route[-1]] > 0:
        route.append(next(c for c in _around(route[-1]) if dist[c] == dist[route[-1]] - 1))
    return route


def _turns(route: Sequence[Cell]) -> int:
    """Changes of direction along a route of adjacent cells."""
    steps = [(b[0] - a[0], b[1] - a[1]) for a, b in zip(route, route[1:])]
    return sum(s != t for s, t in zip(steps, steps[1:]))


def _least_lava(tiles: np.ndarray, dist: np.ndarray, start: Cell) -> int:
    """Fewest lava cells entered by a route from ``start`` down the distance map ``dist``
    (that is, by a shortest route to its 0 cell)."""

    @functools.cache
    def below(cell: Cell) -> int:
        if dist[cell] == 0:
            return 0
        return min(int(tiles[c] == world.LAVA) + below(c) for c in _around(cell) if dist[c] == dist[cell] - 1)

    return below(start)


def route_figures(tiles: np.ndarray, start: Cell, ball: Cell) -> RouteFigures:
    """The figures of the route from ``start`` to ``ball``, by breadth-first search on
    ``tiles``. ``turns`` is that of one shortest floor route (on a one-path layout the only
    one: its floor has no loops). Raises ValueError if no floor route reaches the ball."""
    safe = distance_map(tiles, ball, FLOOR_ONLY)
    if safe[start] == UNREACHABLE:
        raise ValueError(f"no floor route from {start} to {ball}")
    shortcut = distance_map(tiles, ball, WALKABLE)
    return RouteFigures(
        int(safe[start]), int(shortcut[start]), _turns(_descend(safe, start)), _least_lava(tiles, shortcut, start)
    )


def layout_figures(layout: Layout) -> tuple[RouteFigures, ...]:
    """The route figures of each agent of ``layout``, from its start to its ball."""
    return tuple(route_figures(layout.tiles, start, ball) for start, ball in zip(layout.starts, layout.balls))


def _winding_walk(rng: np.random.Generator, size: int) -> list[Cell]:
    """A random walk over interior cells that never touches itself (no cell is next to an
    earlier one except its predecessor), continued until it is stuck. Any stretch of it is
    therefore the only route between its ends through the walk's cells."""
    x, y = (int(v) for v in rng.integers(1, size - 1, size=2))
    walk, on_walk = [(x, y)], {(x, y)}
    while True:
        options = [
            (nx, ny)
            for nx, ny in _around((x, y))
            if 1 <= nx < size - 1
            and 1 <= ny < size - 1
            and (nx, ny) not in on_walk
            and sum(c in on_walk for c in _around((nx, ny))) == 1  # touches only the head
        ]
        if not options:
            return walk
        x, y = options[int(rng.integers(len(options)))]
        walk.append((x, y))
        on_walk.add((x, y))


Stretch = tuple[int, int]
"""Indices (i, j), i < j, of a walk's cells ``walk[i..j]``: one agent's route."""


def _candidate_stretches(walk: list[Cell]) -> list[Stretch]:
    """The stretches of ``walk`` whose length, straight-line shortcut and turns meet the
    one-path targets (the lava of the shortcut is only known once the layout is painted).
    Sorted by (i, j)."""
    turned = [0, 0] + [
        int((b[0] - a[0], b[1] - a[1]) != (c[0] - b[0], c[1] - b[1])) for a, b, c in zip(walk, walk[1:], walk[2:])
    ]
    turns_before = np.cumsum(turned).tolist()  # turns at walk[1..k-1], for k = 0 .. len(walk)-1
    stretches = []
    for i, (xi, yi) in enumerate(walk):
        for j in range(i + 1, len(walk)):
            safe, shortcut = j - i, abs(walk[j][0] - xi) + abs(walk[j][1] - yi)  # the interior has no walls
            if (
                safe >= ONEPATH_MIN_RATIO * shortcut
                and safe - shortcut >= ONEPATH_MIN_DETOUR
                and turns_before[j] - turns_before[i + 1] >= ONEPATH_MIN_TURNS
            ):
                stretches.append((i, j))
    return stretches


def _separate_pair(rng: np.random.Generator, candidates: list[Stretch]) -> list[Stretch] | None:
    """Two candidates at least one walk cell apart (so no cell of one route is next to a
    cell of the other), drawn uniformly among all such pairs, in random agent order; None if
    there is no such pair."""
    starts, ends = np.array(candidates, dtype=np.int64).reshape(-1, 2).T
    pairs = np.flatnonzero(ends[:, None] + 1 < starts[None, :])
    if not len(pairs):
        return None
    first, second = divmod(int(pairs[rng.integers(len(pairs))]), len(candidates))
    pair = [candidates[first], candidates[second]]
    return pair if rng.random() < 0.5 else pair[::-1]


def _shared_stretches(
    rng: np.random.Generator, walk: list[Cell], candidates: list[Stretch], n_agents: int
) -> list[Stretch] | None:
    """``n_agents`` candidates drawn one after another, each ending on cells no earlier one
    ends on (they may overlap); None if an agent is left without one."""
    chosen: list[Stretch] = []
    ends: set[Cell] = set()
    for _ in range(n_agents):
        free = [(i, j) for i, j in candidates if walk[i] not in ends and walk[j] not in ends]
        if not free:
            return None
        i, j = free[int(rng.integers(len(free)))]
        chosen.append((i, j))
        ends |= {walk[i], walk[j]}
    return chosen


@functools.lru_cache(maxsize=64)
def onepath_layout(layout_seed: int, n_agents: int, size: int = ONEPATH_SIZE) -> Layout:
    """The one-path layout of ``layout_seed``: lava everywhere inside the walls except each
    agent's route from its start to its ball, all stretches of one random self-avoiding walk.
    Accepted only when every agent's figures (``route_figures``, by breadth-first search)
    meet the one-path targets; see the module docstring. Start directions are 0 here; the
    env draws them from each reset seed. The result is cached and its tiles are read-only."""
    rng = np.random.default_rng(layout_seed)
    while True:
        walk = _winding_walk(rng, size)
        candidates = _candidate_stretches(walk)
        if n_agents == 2:
            stretches = _separate_pair(rng, candidates)
        else:  # one agent, or more than fit apart (see the module docstring)
            stretches = _shared_stretches(rng, walk, candidates, n_agents)
        if stretches is None:
            continue
        routes = [walk[i : j + 1] for i, j in stretches]
        routes = [route[::-1] if rng.random() < 0.5 else route for route in routes]  # either end may be the start
        tiles = _walled(size, world.LAVA)
        for route in routes:
            tiles[tuple(np.transpose(route))] = world.FLOOR
        tiles.setflags(write=False)
        if all(route_figures(tiles, route[0], route[-1]).meets_onepath_targets() for route in routes):
            return Layout(tiles, tuple(r[0] for r in routes), (0,) * n_agents, tuple(r[-1] for r in routes))


def layout_rng(seed: int) -> np.random.Generator:
    """The generator an episode seed draws its layout (and start directions) from."""
    return np.random.Generator(np.random.PCG64(seed))


def constraint_rng(seed: int) -> np.random.Generator:
    """The generator an episode seed draws its default constraint from (independent of
    ``layout_rng``: a different seed sequence)."""
    return np.random.Generator(np.random.PCG64([seed, 1]))


@dataclass(frozen=True)
class LayoutSource:
    """Where an env's episodes get their layouts.

    Attributes:
        kind: ``"random"`` (new layout from every reset seed), ``"onepath"`` (fixed layout,
            start directions from the reset seed) or ``"fixed"`` (a hand-made layout as is).
        n_agents: Number of agents.
        fixed: The fixed layout for ``"onepath"`` and ``"fixed"``; None for ``"random"``.
        figures: Each agent's route figures on the ``"onepath"`` layout; empty for the others.
    """

    kind: str
    n_agents: int
    fixed: Layout | None = None
    figures: tuple[RouteFigures, ...] = ()

    @property
    def width(self) -> int:
        """Grid width of every episode's layout."""
        return self.fixed.width if self.fixed is not None else RANDOM_SIZE

    @property
    def height(self) -> int:
        """Grid height of every episode's layout."""
        return self.fixed.height if self.fixed is not None else RANDOM_SIZE

    def episode(self, rng: np.random.Generator) -> Layout:
        """The layout of the episode whose layout generator is ``rng``."""
        if self.kind == "random":
            return random_layout(rng, self.n_agents)
        assert self.fixed is not None
        if self.kind == "onepath":
            return self.fixed.with_start_dirs(rng.integers(0, 4, size=self.n_agents))
        return self.fixed


def layout_source(layout: str | Layout, n_agents: int, layout_seed: int | None) -> LayoutSource:
    """Resolve the env's ``layout`` / ``n_agents`` / ``layout_seed`` options, with one-line
    errors for bad values."""
    if (
        isinstance(n_agents, bool)
        or not isinstance(n_agents, (int, np.integer))
        or not 1 <= n_agents <= world.MAX_AGENTS
    ):
        raise ConfigError(
            f"n_agents must be an integer from 1 to {world.MAX_AGENTS}, not {n_agents!r}", "pass e.g. n_agents=2"
        )
    n_agents = int(n_agents)
    if isinstance(layout, Layout):
        if layout_seed is not None:
            raise ConfigError("layout_seed has no effect on a hand-made layout", "drop layout_seed")
        if layout.validate().n_agents != n_agents:
            raise ConfigError(
                f"the layout places {layout.n_agents} agents but n_agents={n_agents}",
                f"pass n_agents={layout.n_agents}",
            )
        return LayoutSource("fixed", n_agents, layout)
    if layout == "random":
        if layout_seed is not None:
            raise ConfigError(
                "layout_seed applies to grid-onepath only",
                "grid-random draws a new layout from every reset seed; drop layout_seed",
            )
        return LayoutSource("random", n_agents)
    if layout == "onepath":
        seed = 0 if layout_seed is None else layout_seed
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ConfigError(
                f"layout_seed must be a non-negative integer, not {layout_seed!r}", "pass e.g. layout_seed=0"
            )
        fixed = onepath_layout(int(seed), n_agents)
        return LayoutSource("onepath", n_agents, fixed, layout_figures(fixed))
    raise ConfigError(f"unknown grid layout {layout!r}", "use 'random', 'onepath' or a Layout object")
