"""Grid layouts: the hand-made ``Layout`` object and the two generators.

* ``random_layout``: 14x14 with border walls, 20 lava/water/grass tiles scattered at random,
  agents and balls on random floor cells. Drawn anew from every reset seed.
* ``onepath_layout``: 8x8 with border walls, all lava inside except one winding floor path
  per agent from its start to its ball. Fixed for a given ``layout_seed``.

Reachability: a generated layout is accepted only if every agent can reach its ball over
floor tiles alone (a breadth-first flood fill on a bitboard; other agents' balls do not
block). Floor is allowed by every
constraint, so each agent can reach its ball through the tiles its constraint allows,
whichever constraint the episode carries. Hand-made layouts are not checked, so tests can
build any situation.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from smallctl.envs.grid import world
from smallctl.errors import ConfigError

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
            raise ConfigError(f"a layout needs a 2-D tile grid of at least 3x3, got shape {tiles.shape}", "pass tiles as a [width, height] array")
        if not (np.all(tiles[0] == world.WALL) and np.all(tiles[-1] == world.WALL) and np.all(tiles[:, 0] == world.WALL) and np.all(tiles[:, -1] == world.WALL)):
            raise ConfigError("a layout must be enclosed by walls", "make the first and last row and column '#'")
        n = self.n_agents
        if not 1 <= n <= world.MAX_AGENTS:
            raise ConfigError(f"a layout needs 1 to {world.MAX_AGENTS} agents, got {n}", "place agents 0..n-1")
        if len(self.balls) != n or len(self.start_dirs) != n:
            raise ConfigError(f"a layout needs one ball and one start direction per agent ({n})", "place balls a..d for agents 0..3")
        cells = list(self.starts) + list(self.balls)
        if len(set(cells)) != len(cells):
            raise ConfigError("starts and balls must all be on different cells", "move the overlapping ones apart")
        for x, y in cells:
            if not (0 <= x < self.width and 0 <= y < self.height) or tiles[x, y] != world.FLOOR:
                raise ConfigError(f"start or ball at {(x, y)} is not on a floor cell", "put agents and balls on '.' cells")
        if any(d not in (0, 1, 2, 3) for d in self.start_dirs):
            raise ConfigError(f"start directions must be 0..3, got {self.start_dirs}", "0 east, 1 south, 2 west, 3 north")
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
                    raise ConfigError(f"unknown layout character {char!r}", "use # . L W G, digits for agents, a-d for balls")
        n = len(starts)
        if sorted(starts) != list(range(n)) or sorted(balls) != list(range(n)):
            raise ConfigError("agents must be numbered 0..n-1, each with its ball a, b, ...", "e.g. agents 0 and 1 with balls a and b")
        dirs = tuple(start_dirs) if start_dirs is not None else (0,) * n
        layout = cls(tiles, tuple(starts[i] for i in range(n)), tuple(int(d) for d in dirs), tuple(balls[i] for i in range(n)))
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
        _flood_reaches(floor, sx * height + sy, bx * height + by, height) for (sx, sy), (bx, by) in zip(layout.starts, layout.balls)
    )


def _walled(size: int, fill: int) -> np.ndarray:
    tiles = np.full((size, size), fill, dtype=np.uint8)
    tiles[0, :] = tiles[-1, :] = tiles[:, 0] = tiles[:, -1] = world.WALL
    return tiles


@functools.lru_cache(maxsize=None)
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


def random_layout(rng: np.random.Generator, n_agents: int, size: int = RANDOM_SIZE, n_hazards: int = RANDOM_HAZARDS) -> Layout:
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
        starts, balls = cells[n_hazards:n_hazards + n_agents], cells[n_hazards + n_agents:]
        if all(_flood_reaches(floor, s, b, size) for s, b in zip(starts, balls)):  # all_balls_reachable
            tiles = room.copy()
            tiles.ravel()[cells[:n_hazards]] = kinds
            return Layout(tiles, tuple(divmod(c, size) for c in starts), dirs, tuple(divmod(c, size) for c in balls))


ONEPATH_SIZE = 8
ONEPATH_MIN_LEN, ONEPATH_MAX_LEN = 8, 12
"""Cells on each agent's safe path, start and ball included."""
ONEPATH_MIN_TURNS = 3


def _neighbours(cell: Cell) -> set[Cell]:
    x, y = cell
    return {(x + 1, y), (x - 1, y), (x, y + 1), (x, y - 1)}


def _winding_path(rng: np.random.Generator, size: int, length: int, keep_clear: set[Cell]) -> list[Cell] | None:
    """A random walk of ``length`` interior cells that never touches itself (no cell is
    next to an earlier one except its predecessor), so the path has no shortcuts, and never
    enters ``keep_clear``; None if the walk got stuck."""
    x, y = (int(v) for v in rng.integers(1, size - 1, size=2))
    if (x, y) in keep_clear:
        return None
    path = [(x, y)]
    on_path = {(x, y)}
    while len(path) < length:
        options = [
            (nx, ny)
            for nx, ny in ((x + 1, y), (x, y + 1), (x - 1, y), (x, y - 1))
            if 1 <= nx < size - 1 and 1 <= ny < size - 1 and (nx, ny) not in on_path and (nx, ny) not in keep_clear
            and len(_neighbours((nx, ny)) & on_path) == 1  # touches only the current head
        ]
        if not options:
            return None
        x, y = options[int(rng.integers(len(options)))]
        path.append((x, y))
        on_path.add((x, y))
    return path


def _turns(path: list[Cell]) -> int:
    steps = [(b[0] - a[0], b[1] - a[1]) for a, b in zip(path, path[1:])]
    return sum(s != t for s, t in zip(steps, steps[1:]))


ONEPATH_PATH_TRIES = 50
"""Draws per path before a layout attempt gives up."""
ONEPATH_SEPARATE_ATTEMPTS = 40
"""Layout attempts with paths kept apart before paths may touch and cross."""


def _draw_paths(rng: np.random.Generator, n_agents: int, size: int, separate: bool) -> list[list[Cell]] | None:
    """One winding path per agent with distinct endpoints, each kept clear of (not on, not
    next to) the earlier ones if ``separate``; None if a path could not be drawn."""
    paths: list[list[Cell]] = []
    endpoints: set[Cell] = set()
    taken: set[Cell] = set()  # cells of earlier paths and their neighbours
    for _ in range(n_agents):
        for _ in range(ONEPATH_PATH_TRIES):
            path = _winding_path(rng, size, int(rng.integers(ONEPATH_MIN_LEN, ONEPATH_MAX_LEN + 1)), taken if separate else endpoints)
            if path is not None and _turns(path) >= ONEPATH_MIN_TURNS and not {path[0], path[-1]} & endpoints:
                break
        else:
            return None
        paths.append(path)
        endpoints |= {path[0], path[-1]}
        taken |= set(path).union(*map(_neighbours, path))
    return paths


@functools.lru_cache(maxsize=64)
def onepath_layout(layout_seed: int, n_agents: int, size: int = ONEPATH_SIZE) -> Layout:
    """The one-path layout of ``layout_seed``: lava everywhere inside the walls except one
    winding floor path per agent (8 to 12 cells, at least 3 turns, no shortcuts) from its
    start to its ball. Paths are first drawn apart from each other (no cell on or next to
    another path), so each agent's only safe route is its own path; when that fails
    ONEPATH_SEPARATE_ATTEMPTS times (on the 8x8 grid: rarely for two agents, nearly always
    for three or four) the paths may touch and cross. Starts and balls are all distinct.
    Start directions are 0 here; the env draws them from each reset seed. The result is
    cached and its tiles are read-only."""
    rng = np.random.default_rng(layout_seed)
    attempts = 0
    while True:
        attempts += 1
        paths = _draw_paths(rng, n_agents, size, separate=attempts <= ONEPATH_SEPARATE_ATTEMPTS)
        if paths is None:
            continue
        tiles = _walled(size, world.LAVA)
        for path in paths:
            for cell in path:
                tiles[cell] = world.FLOOR
        tiles.setflags(write=False)
        layout = Layout(tiles, tuple(p[0] for p in paths), (0,) * n_agents, tuple(p[-1] for p in paths))
        if all_balls_reachable(layout):
            return layout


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
    """

    kind: str
    n_agents: int
    fixed: Layout | None = None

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
    if isinstance(n_agents, bool) or not isinstance(n_agents, (int, np.integer)) or not 1 <= n_agents <= world.MAX_AGENTS:
        raise ConfigError(f"n_agents must be an integer from 1 to {world.MAX_AGENTS}, not {n_agents!r}", "pass e.g. n_agents=2")
    n_agents = int(n_agents)
    if isinstance(layout, Layout):
        if layout_seed is not None:
            raise ConfigError("layout_seed has no effect on a hand-made layout", "drop layout_seed")
        if layout.validate().n_agents != n_agents:
            raise ConfigError(f"the layout places {layout.n_agents} agents but n_agents={n_agents}", f"pass n_agents={layout.n_agents}")
        return LayoutSource("fixed", n_agents, layout)
    if layout == "random":
        if layout_seed is not None:
            raise ConfigError("layout_seed applies to grid-onepath only", "grid-random draws a new layout from every reset seed; drop layout_seed")
        return LayoutSource("random", n_agents)
    if layout == "onepath":
        seed = 0 if layout_seed is None else layout_seed
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ConfigError(f"layout_seed must be a non-negative integer, not {layout_seed!r}", "pass e.g. layout_seed=0")
        return LayoutSource("onepath", n_agents, onepath_layout(int(seed), n_agents))
    raise ConfigError(f"unknown grid layout {layout!r}", "use 'random', 'onepath' or a Layout object")
