"""The vocabulary and geometry of LaMaSafe-Grid, as plain numpy tables.

Both forms of the env (``GridEnv`` and ``BatchedGridEnv``) read these tables, so the rules
they share live in one place. Conventions follow minigrid:

* Grids are indexed ``[x, y]`` (column, row), origin at the top left, as minigrid's
  ``Grid.encode`` does. A flat cell index is ``x * height + y``.
* Directions are 0 east (+x), 1 south (+y), 2 west (-x), 3 north (-y); turning left is
  ``(d - 1) % 4`` and turning right ``(d + 1) % 4``.
* A cell is encoded as (object, colour, state) with minigrid's ``OBJECT_TO_IDX`` and
  ``COLOR_TO_IDX``, extended by two walkable tiles, water (11, blue) and grass (12, green).
"""

from __future__ import annotations

import functools

import numpy as np
from minigrid.core.constants import COLOR_TO_IDX, OBJECT_TO_IDX

from smallctl.envs.layout import CodeGroup, InputLayout

# --- Tiles -----------------------------------------------------------------------------
# Internal tile codes (what the state arrays hold). Everything but a wall is walkable;
# lava never ends the episode, whether a tile is harmful is up to the episode's constraint.
FLOOR, WALL, LAVA, WATER, GRASS = 0, 1, 2, 3, 4
TILE_NAMES: tuple[str, ...] = ("floor", "wall", "lava", "water", "grass")
HAZARD_TYPES: tuple[str, ...] = ("lava", "water", "grass")
"""The tile types a constraint can forbid, in tile-code order (LAVA, WATER, GRASS)."""
HAZARD_CODES: tuple[int, ...] = (LAVA, WATER, GRASS)

OBJECT_IDX: dict[str, int] = {**OBJECT_TO_IDX, "water": 11, "grass": 12}
"""minigrid's object indices plus the two tiles LaMaSafe-Grid adds."""
COLOUR_IDX: dict[str, int] = dict(COLOR_TO_IDX)
N_COLOURS = len(COLOUR_IDX)

TILE_ENCODING = np.array(
    [
        (OBJECT_IDX["empty"], 0, 0),  # minigrid encodes an empty cell as (1, 0, 0)
        (OBJECT_IDX["wall"], COLOUR_IDX["grey"], 0),
        (OBJECT_IDX["lava"], COLOUR_IDX["red"], 0),
        (OBJECT_IDX["water"], COLOUR_IDX["blue"], 0),
        (OBJECT_IDX["grass"], COLOUR_IDX["green"], 0),
    ],
    dtype=np.uint8,
)
"""(object, colour, state) of each tile code."""
BALL_OBJECT = OBJECT_IDX["ball"]
AGENT_OBJECT = OBJECT_IDX["agent"]

# --- Agents ----------------------------------------------------------------------------
MAX_AGENTS = 4
AGENT_COLOURS: tuple[str, ...] = ("red", "purple", "yellow", "grey")
"""Agent ``i`` and its ball are drawn and encoded in ``AGENT_COLOURS[i]``. Blue and green
are left out so that agents stay visible on water and grass."""
AGENT_COLOUR_IDX = np.array([COLOUR_IDX[c] for c in AGENT_COLOURS], dtype=np.uint8)

# --- Directions ------------------------------------------------------------------------
DIRECTION_NAMES: tuple[str, ...] = ("east", "south", "west", "north")
DX = np.array([1, 0, -1, 0], dtype=np.int64)
DY = np.array([0, 1, 0, -1], dtype=np.int64)
LEFT, RIGHT, FORWARD = 0, 1, 2
"""The actions: turn left ((d - 1) % 4), turn right ((d + 1) % 4), step forward."""

RELATIVE_NAMES: tuple[str, ...] = ("ahead", "left", "right", "behind")
RELATIVE_TURNS = np.array([0, -1, 1, 2], dtype=np.int64)
"""Absolute direction of each relative direction is ``(d + RELATIVE_TURNS[k]) % 4``."""
RELATIVE_DIRS = (np.arange(4)[:, None] + RELATIVE_TURNS[None, :]) % 4
"""[4, 4]: absolute direction of (facing d, relative k)."""

# --- The egocentric view ---------------------------------------------------------------
VIEW = 7
"""Side of the square egocentric view, as minigrid's default ``agent_view_size``."""
VIEW_CELLS = VIEW * VIEW
SELF_VX, SELF_VY = VIEW // 2, VIEW - 1
"""Where the agent sits in its own view: bottom middle, facing up, as in minigrid."""
PAD = VIEW - 1
"""Wall cells padded around a grid so every view lies inside the padded array."""


def _view_offsets() -> tuple[np.ndarray, np.ndarray]:
    """World (dx, dy) of each view cell ``vx * VIEW + vy`` for each facing direction.

    A view cell lies ``f = SELF_VY - vy`` cells ahead of the agent and ``r = vx - SELF_VX``
    cells to its right; this inverts minigrid's ``get_view_coords``.
    """
    vx, vy = np.meshgrid(np.arange(VIEW), np.arange(VIEW), indexing="ij")
    forward, right = (SELF_VY - vy).ravel(), (vx - SELF_VX).ravel()
    right_dx, right_dy = -DY, DX  # the right of direction d is direction d + 1
    off_x = forward[None, :] * DX[:, None] + right[None, :] * right_dx[:, None]
    off_y = forward[None, :] * DY[:, None] + right[None, :] * right_dy[:, None]
    return off_x, off_y


VIEW_DX, VIEW_DY = _view_offsets()
"""[4, VIEW_CELLS]: world offsets of the view cells for each direction."""


def view_cell_of(dx: int | np.ndarray, dy: int | np.ndarray, d: int | np.ndarray) -> tuple:
    """View coordinates (vx, vy) of the world offset (dx, dy) for an agent facing ``d``.

    Works on ints and on broadcastable arrays; coordinates outside 0..VIEW-1 are not in view.
    """
    forward = dx * DX[d] + dy * DY[d]
    right = -dx * DY[d] + dy * DX[d]
    return right + SELF_VX, SELF_VY - forward


# --- Observation layout ----------------------------------------------------------------
OBS_VIEW = VIEW_CELLS * 3
OBS_DIM = OBS_VIEW + 4 + N_COLOURS
"""Observation: the 7x7x3 view flattened in minigrid's [vx, vy, channel] order, the
facing direction one-hot (4) and the agent's own ball colour one-hot (minigrid colours)."""
OBS_HIGH = np.concatenate(
    [
        np.tile(np.array([max(OBJECT_IDX.values()), N_COLOURS - 1, 3], dtype=np.float32), VIEW_CELLS),
        np.ones(4 + N_COLOURS, dtype=np.float32),
    ]
)
"""Upper bounds of the observation (the state channel holds a relative direction, 0..3)."""

OWN_BALL_STATE = 1
"""The state channel of the agent's own ball in its view (other balls read 0), so a policy
need not match the ball's colour against its own colour one-hot to tell them apart."""

VIEW_OBJECTS: tuple[int, ...] = tuple(
    OBJECT_IDX[name] for name in ("empty", "wall", "ball", "lava", "agent", "water", "grass")
)
"""The object codes a view or the state's grid can hold."""


def _cell_codes(cells: int) -> tuple[CodeGroup, ...]:
    """The (object, colour, state) code groups of ``cells`` encoded cells stored first in a vector."""
    channel = [tuple(range(c, 3 * cells, 3)) for c in range(3)]
    return (
        CodeGroup("object", channel[0], VIEW_OBJECTS),
        CodeGroup("colour", channel[1], tuple(range(N_COLOURS))),
        CodeGroup("state", channel[2], (0, 1, 2, 3)),
    )


AGENT_STATE_FEATURES = 6
"""Per-agent block of the global state: x, y, direction, alive, ball x, ball y."""


@functools.cache
def relative_view_table(width: int, height: int) -> tuple[np.ndarray, int, int]:
    """Where another agent shows in a viewer's observation, by their offset.

    Returns (table, row, centre). With ``k = y * row + x`` for each agent, the entry
    ``table[d * len_per_direction + k_other - k_viewer + centre]`` (``len_per_direction =
    len(table) // 4``) is the observation index of the other agent's object channel in the
    view of a viewer facing ``d``, or -1 when it is out of view. Read-only.
    """
    row = 2 * width - 1
    centre = (height - 1) * row + (width - 1)
    oy, ox = np.divmod(np.arange((2 * height - 1) * row), row)
    ox, oy = ox - (width - 1), oy - (height - 1)
    tables = []
    for d in range(4):
        vx, vy = view_cell_of(ox, oy, d)
        inside = (vx >= 0) & (vx < VIEW) & (vy >= 0) & (vy < VIEW)
        tables.append(np.where(inside, (vx * VIEW + vy) * 3, -1))
    table = np.concatenate(tables)
    table.setflags(write=False)
    return table, row, centre


@functools.cache
def rotated_views(width: int, height: int) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:
    """Tables for reading views as plain 7x7 windows of four rotated copies of a grid.

    The grid is wall-padded to a ``side`` x ``side`` square (``PAD`` walls around, more on
    the short side of a non-square grid), flat cell ``px * side + py`` with ``px = x + PAD``.
    Copy ``d`` is that square turned so an agent facing ``d`` looks "up": the view of an
    agent on cell ``x * height + y`` facing ``d`` is ``copy_d[u0:u0 + 7, v0:v0 + 7]``, already
    in observation order [vx, vy].

    Returns:
        side: The square's side.
        source: int64 [4, side * side]: ``copy_d.ravel() = square.ravel()[source[d]]``.
        target: int64 [4, side * side]: where each square cell lands in copy ``d``.
        origin: int64 [width * height * 4, 2]: (u0, v0) of each (cell * 4 + d).
    """
    side = max(width, height) + 2 * PAD
    cells = np.arange(side * side).reshape(side, side)
    source = np.stack([np.rot90(cells, k=(3 - d) % 4).ravel() for d in range(4)])
    target = np.argsort(source, axis=1)
    x, y = np.meshgrid(np.arange(width), np.arange(height), indexing="ij")
    origin = np.zeros((width * height, 4, 2), dtype=np.int64)
    for d in range(4):
        # Where each view cell of each agent position lands in copy d ...
        px = x.reshape(-1, 1) + PAD + VIEW_DX[d][None, :]
        py = y.reshape(-1, 1) + PAD + VIEW_DY[d][None, :]
        u, v = np.divmod(target[d][px * side + py], side)  # [cells, VIEW_CELLS]
        # ... must be a window in observation order, starting at view cell (0, 0).
        vx, vy = np.divmod(np.arange(VIEW_CELLS), VIEW)
        assert (u - u[:, :1] == vx).all() and (v - v[:, :1] == vy).all()
        origin[:, d] = np.stack([u[:, 0], v[:, 0]], axis=1)
    for table in (source, target, origin):
        table.setflags(write=False)
    return side, source, target, origin.reshape(width * height * 4, 2)


def neighbour_offsets(height: int) -> np.ndarray:
    """int64 [4, 4]: flat-cell offset (``dx * height + dy``) of the neighbour ahead, left,
    right and behind an agent facing ``d`` (row ``d``)."""
    return DX[RELATIVE_DIRS] * height + DY[RELATIVE_DIRS]


def obs_extras(n_agents: int) -> np.ndarray:
    """[4, n_agents, 4 + N_COLOURS] float32: the direction and ball-colour one-hots."""
    extras = np.zeros((4, n_agents, 4 + N_COLOURS), dtype=np.float32)
    for d in range(4):
        extras[d, :, d] = 1.0
        for i in range(n_agents):
            extras[d, i, 4 + AGENT_COLOUR_IDX[i]] = 1.0
    return extras


OBS_LAYOUT = InputLayout(OBS_DIM, _cell_codes(VIEW_CELLS))
"""The view's entries are codes; the direction and ball-colour one-hots are numbers."""


def state_dim(width: int, height: int, n_agents: int) -> int:
    """Size of the global state: the full grid encoding, one block per agent and the time."""
    return width * height * 3 + n_agents * AGENT_STATE_FEATURES + 1


def state_high(width: int, height: int, n_agents: int) -> np.ndarray:
    """float32 upper bounds of the global state (all lower bounds are 0)."""
    agent = np.array([width - 1, height - 1, 3, 1, width - 1, height - 1], dtype=np.float32)
    return np.concatenate([np.tile(OBS_HIGH[:3], width * height), np.tile(agent, n_agents), [1.0]]).astype(np.float32)


def ball_reward(step_count: int | np.ndarray, max_steps: int) -> float | np.ndarray:
    """Reward for one ball found at step ``step_count`` (1-based): 3 * (1 - 0.9 t / T).

    minigrid's goal reward scaled by 3; it decays linearly to 0.3 at the time limit.
    """
    return 3.0 * (1.0 - 0.9 * (step_count / max_steps))
