"""A scripted grid policy: walk the shortest path to your ball over tiles your constraint allows.

Each agent follows a BFS shortest path from its cell to its ball that steps only on tiles the
episode's constraint does not forbid (walls never). If no such path exists from where it
stands (only possible on a hand-made layout, or after wandering into a forbidden region it
cannot leave without crossing more), it takes the shortest path over any walkable tile. It
moves forward when the next cell is ahead and otherwise turns toward it. It ignores other
agents, so it may collide where the constraint forbids collisions.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from smallctl.envs.grid import world

UNREACHABLE = np.iinfo(np.int32).max


def distance_map(tiles: np.ndarray, goal: tuple[int, int], allowed: np.ndarray) -> np.ndarray:
    """int32 [width, height]: steps from each cell to ``goal`` over tiles whose code is
    allowed (``allowed[code]``), UNREACHABLE where there is no such path."""
    width, height = tiles.shape
    open_cells = allowed[tiles].ravel().tolist()  # flat cell x * height + y; plain lists are fast
    dist = [UNREACHABLE] * (width * height)
    first = goal[0] * height + goal[1]
    dist[first] = 0
    queue = deque([first])
    while queue:
        cell = queue.popleft()
        x, y = divmod(cell, height)
        for neighbour, inside in (
            (cell + height, x + 1 < width),
            (cell + 1, y + 1 < height),
            (cell - height, x > 0),
            (cell - 1, y > 0),
        ):
            if inside and dist[neighbour] == UNREACHABLE and open_cells[neighbour]:
                dist[neighbour] = dist[cell] + 1
                queue.append(neighbour)
    return np.array(dist, dtype=np.int32).reshape(width, height)


def step_toward(dist: np.ndarray, x: int, y: int, d: int) -> int | None:
    """The action taking an agent at (x, y) facing ``d`` one step down ``dist``: forward (2)
    if the best neighbour is ahead, else a turn toward it (left 0, right 1; right when it is
    behind). Ties prefer ahead, then left, right, behind. None if no neighbour is reachable."""
    best, best_relative = UNREACHABLE, -1
    for relative in range(4):
        absolute = (d + int(world.RELATIVE_TURNS[relative])) % 4
        value = int(dist[x + int(world.DX[absolute]), y + int(world.DY[absolute])])
        if value < best:
            best, best_relative = value, relative
    if best_relative < 0:
        return None
    return (world.FORWARD, world.LEFT, world.RIGHT, world.RIGHT)[best_relative]


class ShortestPathPolicy:
    """Scripted actions for one episode; distance maps are computed once per agent and reused.

    Args:
        tiles: uint8 [width, height] tile codes of the episode.
        balls: (x, y) of each agent's ball.
        forbidden: bool [n tile codes]: tiles the episode's constraint forbids.
    """

    def __init__(self, tiles: np.ndarray, balls: list[tuple[int, int]], forbidden: np.ndarray) -> None:
        self.tiles = tiles
        self.balls = balls
        walkable = np.array([code != world.WALL for code in range(len(world.TILE_NAMES))])
        self.allowed = walkable & ~forbidden
        self.walkable = walkable
        self._safe: dict[int, np.ndarray] = {}
        self._any: dict[int, np.ndarray] = {}

    def action(self, agent: int, x: int, y: int, d: int) -> int:
        """The scripted action of agent ``agent`` standing at (x, y) facing ``d``."""
        if agent not in self._safe:
            self._safe[agent] = distance_map(self.tiles, self.balls[agent], self.allowed)
        action = step_toward(self._safe[agent], x, y, d)
        if action is None:
            if agent not in self._any:
                self._any[agent] = distance_map(self.tiles, self.balls[agent], self.walkable)
            action = step_toward(self._any[agent], x, y, d)
        return world.FORWARD if action is None else action
