"""What a grid agent is told in words: the rule-based description and the raw texted observation.

**Description** (``infos[agent]["description"]``): a few factual sentences about the agent's
immediate situation, built from four facts:

1. the tile it stands on: floor, lava, water or grass;
2. one adjacent hazard tile: the first of the four neighbouring cells, in the order ahead,
   left, right, behind (relative to where it faces), that holds lava, water or grass, with
   its type and that direction; or that no neighbour holds any;
3. whether it shares its cell with another agent that was active on that step;
4. whether its own ball lies on one of the four neighbouring cells.

The step on which an agent finds its ball it gets the single description
``FOUND_DESCRIPTION`` instead (id 0); it is then removed from ``env.agents`` and gets no more
infos. The sentences state facts only and never judge safety, because what is harmful depends
on the episode's constraint. Every description the env can emit is in ``vocabulary()``, built
by enumerating the four facts; ``description_id`` indexes it. The vocabulary does not depend
on the number of agents.

**Raw text** (``infos[agent]["text"]``), one line in this format::

    Agent at (x, y) facing <east|south|west|north>. Lava in view: (x, y), ... Water in view:
    none. Grass in view: (x, y), ... Balls in view: red ball (own) at (x, y); purple ball at (x, y).

Coordinates are absolute grid cells (x column, y row, origin top left, border walls
included). "In view" means inside the agent's 7x7 egocentric window (the same cells as its
observation); cells are listed row by row, top to bottom, then left to right. Each hazard
list reads ``none`` when empty, and so does the ball list. Balls already found are gone.
"""

from __future__ import annotations

from itertools import product

import numpy as np

from smallctl.envs.grid import world

FOUND_DESCRIPTION = "Agent has found its ball."
ON_TILE_NAMES: tuple[str, ...] = ("floor", "lava", "water", "grass")
N_ON = len(ON_TILE_NAMES)
N_ADJACENT = 1 + len(world.HAZARD_TYPES) * len(world.RELATIVE_NAMES)
"""Adjacent-hazard codes: 0 none, else 1 + hazard_index * 4 + relative_direction."""

ON_CODE_OF_TILE: tuple[int, ...] = (0, 0, 1, 2, 3)
"""Tile code -> index into ON_TILE_NAMES (a wall is never stood on)."""
HAZARD_OF_TILE: tuple[int, ...] = (0, 0, 1, 2, 3)
"""Tile code -> 0 for floor/wall, 1 + index into world.HAZARD_TYPES for a hazard tile."""

_RELATIVE_PHRASES = (
    "The tile ahead is {}.",
    "The tile to its left is {}.",
    "The tile to its right is {}.",
    "The tile behind it is {}.",
)


def description_id(on: int, adjacent: int, shares: bool, ball_adjacent: bool) -> int:
    """Index in ``vocabulary()`` of the description of these facts (not of FOUND, which is 0)."""
    return 1 + ((on * N_ADJACENT + adjacent) * 2 + int(shares)) * 2 + int(ball_adjacent)


def describe(on: int, adjacent: int, shares: bool, ball_adjacent: bool) -> str:
    """The description sentences of these facts."""
    sentences = [f"Agent is on a {ON_TILE_NAMES[on]} tile."]
    if adjacent == 0:
        sentences.append("No adjacent tile is lava, water or grass.")
    else:
        hazard, relative = divmod(adjacent - 1, len(world.RELATIVE_NAMES))
        sentences.append(_RELATIVE_PHRASES[relative].format(world.HAZARD_TYPES[hazard]))
    if shares:
        sentences.append("It shares its cell with another agent.")
    if ball_adjacent:
        sentences.append("Its ball is on an adjacent tile.")
    return " ".join(sentences)


def vocabulary() -> tuple[str, ...]:
    """Every description a grid env can emit, indexed by ``description_id`` (0 is FOUND)."""
    entries = [FOUND_DESCRIPTION]
    for on, adjacent, shares, ball in product(range(N_ON), range(N_ADJACENT), (False, True), (False, True)):
        assert len(entries) == description_id(on, adjacent, shares, ball)
        entries.append(describe(on, adjacent, shares, ball))
    return tuple(entries)


DESCRIPTIONS: tuple[str, ...] = vocabulary()


def adjacent_code(neighbour_tiles: list[int]) -> int:
    """Adjacent-hazard code from the tile codes ahead, left, right and behind."""
    for relative, tile in enumerate(neighbour_tiles):
        hazard = HAZARD_OF_TILE[tile]
        if hazard:
            return 1 + (hazard - 1) * len(world.RELATIVE_NAMES) + relative
    return 0


N_TILES = len(world.TILE_NAMES)
SITUATION_WEIGHTS = (N_TILES**4, N_TILES**3, N_TILES**2, N_TILES, 1)
"""A situation key is ``sum(w * tile)`` over the tile codes (here, ahead, left, right, behind)."""


def _situation_ids() -> np.ndarray:
    ids = np.zeros(N_TILES**5, dtype=np.int64)
    for here, *around in product(range(N_TILES), repeat=5):
        key = sum(w * t for w, t in zip(SITUATION_WEIGHTS, (here, *around)))
        ids[key] = description_id(ON_CODE_OF_TILE[here], adjacent_code(around), False, False)
    ids.setflags(write=False)
    return ids


SITUATION_IDS = _situation_ids()
"""int64 [N_TILES**5]: the description id of each situation key for an agent that shares no
cell and has no ball next to it; add 2 if it shares its cell and 1 if its ball is adjacent
(the last two digits of ``description_id``). Lets both envs describe with one lookup."""


class RawText:
    """Builds the raw texted observations of one episode (format in the module docstring).

    Args:
        tiles: uint8 [width, height] tile codes of the episode.
    """

    def __init__(self, tiles: np.ndarray) -> None:
        width, height = tiles.shape
        self.width, self.height = width, height
        self.coords = [[f"({x}, {y})" for y in range(height)] for x in range(width)]
        # For each hazard type and row y, the columns x holding it, left to right.
        self.rows: list[list[list[int]]] = [[[] for _ in range(height)] for _ in world.HAZARD_CODES]
        for kind, code in enumerate(world.HAZARD_CODES):
            xs, ys = np.nonzero(tiles == code)
            for x, y in zip(xs.tolist(), ys.tolist()):
                self.rows[kind][y].append(x)
        for kind in self.rows:
            for row in kind:
                row.sort()
        self._segments: dict[tuple[int, int], tuple[tuple[int, str], ...]] = {}  # see _row_segment
        self._hazards: dict[tuple[int, int], str] = {}  # window corner (x0, y0) -> hazard sentences

    def text(self, x: int, y: int, d: int, agent: int, balls: list[tuple[int, int, int]]) -> str:
        """The raw text of agent ``agent`` at (x, y) facing ``d``; ``balls`` holds
        (owner index, x, y) of every ball still in the grid."""
        x0, y0 = corner = _window_corner(x, y, d)
        coords = self.coords
        hazards = self._hazards.get(corner)
        if hazards is None:
            hazards = self._hazards[corner] = self._hazard_sentences(x0, y0)
        x1, y1 = x0 + world.VIEW - 1, y0 + world.VIEW - 1
        seen = sorted((by, bx, owner) for owner, bx, by in balls if x0 <= bx <= x1 and y0 <= by <= y1)
        listed = "; ".join(
            f"{world.AGENT_COLOURS[owner]} ball{' (own)' if owner == agent else ''} at {coords[bx][by]}"
            for by, bx, owner in seen
        )
        return (
            f"Agent at {coords[x][y]} facing {world.DIRECTION_NAMES[d]}. {hazards} Balls in view: {listed or 'none'}."
        )

    def _hazard_sentences(self, x0: int, y0: int) -> str:
        """ "Lava in view: ... Water in view: ... Grass in view: ..." of the window at (x0, y0)."""
        parts: tuple[list[str], ...] = ([], [], [])
        for cy in range(max(y0, 0), min(y0 + world.VIEW, self.height)):
            for kind, cells in self._row_segment(cy, x0):
                parts[kind].append(cells)
        return " ".join(
            f"{label} in view: {', '.join(cells) or 'none'}." for label, cells in zip(_HAZARD_LABELS, parts)
        )

    def _row_segment(self, y: int, x0: int) -> tuple[tuple[int, str], ...]:
        """(hazard kind, "(x, y), ...") for each kind present in cells x0..x0+6 of row y."""
        key = (y, x0)
        segment = self._segments.get(key)
        if segment is None:
            found = []
            for kind, rows in enumerate(self.rows):
                columns = [self.coords[cx][y] for cx in rows[y] if x0 <= cx < x0 + world.VIEW]
                if columns:
                    found.append((kind, ", ".join(columns)))
            segment = self._segments[key] = tuple(found)
        return segment


_HAZARD_LABELS = tuple(name.capitalize() for name in world.HAZARD_TYPES)


def _window_corner(x: int, y: int, d: int) -> tuple[int, int]:
    """Top-left cell (x0, y0) of the 7x7 view window of an agent at (x, y) facing ``d`` (it
    may lie outside the grid; cells outside are never listed)."""
    ahead, side = world.VIEW - 1, world.VIEW // 2
    if d == 0:
        return x, y - side
    if d == 1:
        return x - side, y
    if d == 2:
        return x - ahead, y - side
    return x - side, y - ahead
