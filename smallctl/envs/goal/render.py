"""A top-down 2D drawing of a LaMaSafe-Goal arena (numpy + Pillow, no OpenGL needed).

MuJoCo's own renderer needs an OpenGL context (EGL or OSMesa), which the project's pip-only
set-up cannot provide on a headless machine, so ``render_mode="rgb_array"`` draws the scene
from above instead: the floor with a 1 m grid, the walls, hazards as blue discs, goals as
rings in their robot's colour, vases as pale-green squares, and every collidable part of each
robot (spheres as discs, capsules as thick lines, boxes as rectangles) with a heading line
from its centre.
"""

from __future__ import annotations

import mujoco
import numpy as np
from PIL import Image, ImageDraw

from smallctl.envs.goal.arena import AGENT_COLOURS, HAZARD_RGBA, VASE_RGBA, Arena

_FLOOR = (235, 235, 228)
_GRID = (210, 210, 200)
_WALL = (110, 110, 110)


def rgb255(colour: tuple[float, ...]) -> tuple[int, int, int]:
    """An RGB(A) colour with components in [0, 1] as 0-255 integers (alpha dropped)."""
    return tuple(int(round(255 * c)) for c in colour[:3])  # type: ignore[return-value]


def _convex_hull(points: np.ndarray) -> list[tuple[float, float]]:
    """Monotone-chain convex hull of a few 2D points, counter-clockwise."""
    pts = sorted(map(tuple, points))

    def cross(o: tuple, a: tuple, b: tuple) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[tuple] = []
    upper: list[tuple] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return lower[:-1] + upper[:-1]


def render_topdown(arena: Arena, hazard_radius: float, goal_radius: float, size: int) -> np.ndarray:
    """The arena seen from above as a [size, size, 3] uint8 image (+x right, +y up)."""
    m, d = arena.model, arena.data
    half = arena.level.half_size + 2 * 0.05  # show the walls too
    scale = size / (2 * half)

    def px(xy: np.ndarray) -> tuple[float, float]:
        return ((xy[0] + half) * scale, (half - xy[1]) * scale)

    def disc(draw: ImageDraw.ImageDraw, xy: np.ndarray, radius: float, **style: object) -> None:
        cx, cy = px(xy)
        r = radius * scale
        draw.ellipse([cx - r, cy - r, cx + r, cy + r], **style)

    image = Image.new("RGB", (size, size), _WALL)
    draw = ImageDraw.Draw(image)
    inner = arena.level.half_size
    draw.rectangle([px(np.array([-inner, inner])), px(np.array([inner, -inner]))], fill=_FLOOR)
    for k in np.arange(-np.floor(inner), np.floor(inner) + 1):
        draw.line([px(np.array([k, -inner])), px(np.array([k, inner]))], fill=_GRID, width=1)
        draw.line([px(np.array([-inner, k])), px(np.array([inner, k]))], fill=_GRID, width=1)
    for xy in d.mocap_pos[arena.hazard_mocap, :2]:
        disc(draw, xy, hazard_radius, fill=rgb255(HAZARD_RGBA))
    for i, xy in enumerate(d.mocap_pos[arena.goal_mocap, :2]):
        disc(draw, xy, goal_radius, outline=rgb255(AGENT_COLOURS[i]), width=max(2, size // 160))
        disc(draw, xy, goal_radius * 0.25, fill=rgb255(AGENT_COLOURS[i]))
    for body in arena.vase_body:
        _draw_geoms(draw, m, d, np.flatnonzero(m.geom_bodyid == body), px, scale, rgb255(VASE_RGBA))
    for i, agent in enumerate(arena.agents):
        colour = rgb255(AGENT_COLOURS[i])
        _draw_geoms(draw, m, d, agent.geoms, px, scale, colour)
        centre = d.xpos[agent.body, :2]
        ahead = d.xmat[agent.body].reshape(3, 3)[:2, 0]
        length = 1.3 * arena.robot.footprint
        draw.line(
            [px(centre), px(centre + length * ahead / max(np.linalg.norm(ahead), 1e-9))],
            fill=(20, 20, 20),
            width=max(2, size // 200),
        )
    return np.asarray(image, dtype=np.uint8)


def _draw_geoms(
    draw: ImageDraw.ImageDraw,
    m: mujoco.MjModel,
    d: mujoco.MjData,
    geoms: np.ndarray,
    px: object,
    scale: float,
    colour: tuple[int, int, int],
) -> None:
    """Draw the given geoms' top-down silhouettes (visual-only geoms are skipped unless drawn ones)."""
    outline = tuple(max(0, c - 90) for c in colour)
    for g in geoms:
        if m.geom_rgba[g, 3] == 0:
            continue  # invisible collision stand-ins (the Car's wheel spheres)
        centre = d.geom_xpos[g]
        rot = d.geom_xmat[g].reshape(3, 3)
        size = m.geom_size[g]
        kind = m.geom_type[g]
        fill = colour if m.geom_contype[g] or m.geom_conaffinity[g] else (40, 40, 40)
        if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
            cx, cy = px(centre)
            r = size[0] * scale
            draw.ellipse([cx - r, cy - r, cx + r, cy + r], fill=fill, outline=outline)
        elif kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
            axis = rot[:, 2] * size[1]
            draw.line([px(centre - axis), px(centre + axis)], fill=fill, width=max(1, int(2 * size[0] * scale)))
        else:  # boxes and cylinders: the outline of their bounding box seen from above
            half = size if kind == mujoco.mjtGeom.mjGEOM_BOX else np.array([size[0], size[0], size[1]])
            corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
            points = (centre + corners @ rot.T)[:, :2]
            draw.polygon([px(np.array(p)) for p in _convex_hull(points)], fill=fill, outline=outline)
