"""Draw a grid world as an RGB image with minigrid's tile drawings.

Walls, lava and balls are drawn by minigrid's own ``WorldObj.render``; water and grass, which
minigrid lacks, are drawn here with minigrid's rendering helpers in the same style. Every
agent is a triangle pointing where it faces, in its own colour; agents sharing a cell are
drawn as nested triangles, lowest index outermost. Tiles are cached, so a frame costs one
array copy per cell.
"""

from __future__ import annotations

import math

import numpy as np
from minigrid.core.constants import COLORS, TILE_PIXELS
from minigrid.core.world_object import Ball, Lava, Wall
from minigrid.utils.rendering import (
    downsample,
    fill_coords,
    point_in_line,
    point_in_rect,
    point_in_triangle,
    rotate_fn,
)

from smallctl.envs.grid import world

_SUBDIVS = 3
_GRID_LINE = (100, 100, 100)
_TILE_CACHE: dict[tuple, np.ndarray] = {}


def _draw_waves(img: np.ndarray, colour: tuple[int, int, int]) -> None:
    for i in range(3):
        ylo, yhi = 0.3 + 0.2 * i, 0.4 + 0.2 * i
        for x0, y0, x1, y1 in ((0.1, ylo, 0.3, yhi), (0.3, yhi, 0.5, ylo), (0.5, ylo, 0.7, yhi), (0.7, yhi, 0.9, ylo)):
            fill_coords(img, point_in_line(x0, y0, x1, y1, r=0.03), colour)


def draw_water(img: np.ndarray) -> None:
    """Water: minigrid blue with pale waves, walkable."""
    fill_coords(img, point_in_rect(0.031, 1, 0.031, 1), COLORS["blue"])
    _draw_waves(img, (170, 200, 255))


def draw_grass(img: np.ndarray) -> None:
    """Grass: dark minigrid green with bright blades, walkable."""
    fill_coords(img, point_in_rect(0.031, 1, 0.031, 1), COLORS["green"] // 3)
    for x in (0.2, 0.45, 0.7):
        fill_coords(img, point_in_line(x, 0.8, x + 0.08, 0.45, r=0.03), COLORS["green"])
        fill_coords(img, point_in_line(x + 0.08, 0.8, x + 0.16, 0.5, r=0.03), COLORS["green"])


_TILE_DRAWERS = {
    world.WALL: Wall().render,
    world.LAVA: Lava().render,
    world.WATER: draw_water,
    world.GRASS: draw_grass,
}


def _draw_agent(img: np.ndarray, colour: str, direction: int, scale: float) -> None:
    tri = point_in_triangle(
        (0.5 + (0.12 - 0.5) * scale, 0.5 + (0.19 - 0.5) * scale),
        (0.5 + (0.87 - 0.5) * scale, 0.5),
        (0.5 + (0.12 - 0.5) * scale, 0.5 + (0.81 - 0.5) * scale),
    )
    fill_coords(img, rotate_fn(tri, cx=0.5, cy=0.5, theta=0.5 * math.pi * direction), COLORS[colour])


def render_tile(tile: int, ball: int, agents: tuple[tuple[int, int], ...], tile_size: int) -> np.ndarray:
    """One cell: tile code, ball owner (-1 for none) and (index, direction) of the agents on it."""
    key = (tile, ball, agents, tile_size)
    cached = _TILE_CACHE.get(key)
    if cached is not None:
        return cached
    img = np.zeros((tile_size * _SUBDIVS, tile_size * _SUBDIVS, 3), dtype=np.uint8)
    fill_coords(img, point_in_rect(0, 0.031, 0, 1), _GRID_LINE)
    fill_coords(img, point_in_rect(0, 1, 0, 0.031), _GRID_LINE)
    if tile in _TILE_DRAWERS:
        _TILE_DRAWERS[tile](img)
    if ball >= 0:
        Ball(world.AGENT_COLOURS[ball]).render(img)
    for rank, (index, direction) in enumerate(agents):
        _draw_agent(img, world.AGENT_COLOURS[index], direction, scale=0.7**rank)
    tile_img = downsample(img, _SUBDIVS)
    _TILE_CACHE[key] = tile_img
    return tile_img


def render_grid(
    tiles: np.ndarray,
    balls: dict[tuple[int, int], int],
    agents: list[tuple[int, int, int, int]],
    tile_size: int = TILE_PIXELS,
) -> np.ndarray:
    """The whole grid as uint8 [height * tile_size, width * tile_size, 3].

    Args:
        tiles: uint8 [width, height] tile codes.
        balls: owner index of each ball still in the grid, by (x, y).
        agents: (index, x, y, direction) of each agent still in the grid.
        tile_size: Pixels per cell.
    """
    width, height = tiles.shape
    on_cell: dict[tuple[int, int], list[tuple[int, int]]] = {}
    for index, x, y, direction in sorted(agents):
        on_cell.setdefault((x, y), []).append((index, direction))
    img = np.zeros((height * tile_size, width * tile_size, 3), dtype=np.uint8)
    for x in range(width):
        for y in range(height):
            tile_img = render_tile(int(tiles[x, y]), balls.get((x, y), -1), tuple(on_cell.get((x, y), ())), tile_size)
            img[y * tile_size : (y + 1) * tile_size, x * tile_size : (x + 1) * tile_size] = tile_img
    return img
