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

import functools
from dataclasses import dataclass
from itertools import compress, product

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
    """The raw texted observations of one episode (format in the module docstring), built for
    every pose at once when the episode starts.

    Args:
        tiles: uint8 [width, height] tile codes of the episode.
        balls: (x, y) of each agent's ball.
    """

    def __init__(self, tiles: np.ndarray, balls: list[tuple[int, int]]) -> None:
        width, height = tiles.shape
        windows = _windows(width, height)
        hazards = _hazard_sentences(tiles, windows)
        self._heads = [prefix + hazards[w] for prefix, w in zip(windows.prefixes, windows.of_pose.tolist())]
        n = len(balls)
        ball_x, ball_y = np.array(balls, dtype=np.int64).reshape(n, 2).T
        inside = _in_window(ball_x, ball_y, windows.x0[windows.of_pose], windows.y0[windows.of_pose])
        self._balls_seen: list[int] = (inside @ (1 << np.arange(n))).tolist()
        order = sorted(range(n), key=lambda owner: (balls[owner][1], balls[owner][0], owner))
        at = [(owner, windows.coords[balls[owner][0] * height + balls[owner][1]]) for owner in order]
        self._ball_lists = [_BallLists(agent, at) for agent in range(n)]

    def texts(self, poses: list[int], agents: list[int], balls_in: int) -> list[str]:
        """The raw texts of ``agents`` (indices into ``poses``, each agent's local pose
        ``cell * 4 + d``) while the balls of the bits of ``balls_in`` are in the grid."""
        heads, seen, lists = self._heads, self._balls_seen, self._ball_lists
        return [heads[poses[i]] + lists[i][seen[poses[i]] & balls_in] for i in agents]


class _BallLists(dict):
    """By the bits of the balls in an agent's view, the end of its raw text: "red ball (own) at
    (x, y); purple ball at (x, y)." or "none.", each written when first asked for.

    Args:
        agent: The agent's index.
        at: (owner, "(x, y)") of every ball, in the order the text lists them.
    """

    def __init__(self, agent: int, at: list[tuple[int, str]]) -> None:
        super().__init__()
        self._agent, self._at = agent, at

    def __missing__(self, seen: int) -> str:
        listed = "; ".join(
            f"{world.AGENT_COLOURS[owner]} ball{' (own)' if owner == self._agent else ''} at {cell}"
            for owner, cell in self._at
            if seen >> owner & 1
        )
        text = self[seen] = f"{listed or 'none'}."
        return text


@dataclass(frozen=True)
class _Windows:
    """The 7x7 view windows of the poses of a grid.

    Attributes:
        coords: "(x, y)" of each flat cell ``x * height + y``.
        prefixes: By local pose ``cell * 4 + d``: "Agent at (x, y) facing <d>. ".
        x0, y0: int64 [windows]: the top-left cell of each distinct window (it may lie outside
            the grid; cells outside are never listed).
        of_pose: int64 [poses]: the window of each pose.
    """

    coords: tuple[str, ...]
    prefixes: tuple[str, ...]
    x0: np.ndarray
    y0: np.ndarray
    of_pose: np.ndarray


@functools.lru_cache(maxsize=4)
def _windows(width: int, height: int) -> _Windows:
    """The view windows of the poses of a ``width`` x ``height`` grid."""
    coords = tuple(f"({x}, {y})" for x in range(width) for y in range(height))
    cell, d = np.divmod(np.arange(width * height * 4), 4)
    x0 = cell // height + _CORNER_DX[d]
    y0 = cell % height + _CORNER_DY[d]
    _, first, of_pose = np.unique(
        (x0 + world.VIEW) * (height + world.VIEW) + y0 + world.VIEW, return_index=True, return_inverse=True
    )
    prefixes = tuple(
        f"Agent at {coords[c]} facing {world.DIRECTION_NAMES[facing]}. " for c, facing in zip(cell.tolist(), d.tolist())
    )
    return _Windows(coords, prefixes, _read_only(x0[first]), _read_only(y0[first]), _read_only(of_pose))


_CORNER_DX = np.array([0, -(world.VIEW // 2), -(world.VIEW - 1), -(world.VIEW // 2)])
_CORNER_DY = np.array([-(world.VIEW // 2), 0, -(world.VIEW // 2), -(world.VIEW - 1)])
"""By direction, the offset of the top-left cell of an agent's view window from its cell."""
_HAZARD_SENTENCES = " ".join(f"{name.capitalize()} in view: {{}}." for name in world.HAZARD_TYPES) + " Balls in view: "


def _in_window(x: np.ndarray, y: np.ndarray, x0: np.ndarray, y0: np.ndarray) -> np.ndarray:
    """bool [windows, cells]: whether cell (x, y) lies in the view window with corner (x0, y0)."""
    dx, dy = x[None, :] - x0[:, None], y[None, :] - y0[:, None]
    return (dx >= 0) & (dx < world.VIEW) & (dy >= 0) & (dy < world.VIEW)


def _hazard_sentences(tiles: np.ndarray, windows: _Windows) -> list[str]:
    """ "Lava in view: ... Water in view: ... Grass in view: ... Balls in view: " of each
    window, each distinct list of cells written once."""
    height = tiles.shape[1]
    listed = []
    for code in world.HAZARD_CODES:
        y, x = np.nonzero(tiles.T == code)  # row by row, then left to right
        if len(x) == 0:
            listed.append(["none"] * len(windows.x0))
            continue
        cells = [windows.coords[c] for c in (x * height + y).tolist()]
        inside = _in_window(x, y, windows.x0, windows.y0)
        bits = np.packbits(inside, axis=1)
        _, first, subset = np.unique(
            bits.view(np.dtype((np.void, bits.shape[1]))).ravel(), return_index=True, return_inverse=True
        )
        texts = [", ".join(compress(cells, row)) or "none" for row in inside[first].tolist()]
        listed.append([texts[k] for k in subset.tolist()])
    return [_HAZARD_SENTENCES.format(*parts) for parts in zip(*listed)]


def _read_only(array: np.ndarray) -> np.ndarray:
    """``array``, made read-only."""
    array.setflags(write=False)
    return array
