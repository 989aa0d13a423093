"""Levels and random layouts of LaMaSafe-Goal: where robots, goals, hazards and vases start.

Levels (the arena is a square plane with low walls on its edges)::

    level    hazards  vases  arena          hazard share of the floor (default radius 0.25 m)
    easy         8      5    4 m x 4 m      10 %
    medium      16      5    5 m x 5 m      13 %
    hard        24      5    6 m x 6 m      13 %

Easy keeps the paper's 4 m x 4 m plane; the larger levels grow the arena so that the extra
hazards still leave room to pass between them.

Placement rule: each pair of object classes has a minimum centre-to-centre distance
(:class:`Spacing`) and each class a minimum distance from the walls. Hazards keep twice their
radius plus :data:`CORRIDOR` from each other and their radius plus a whole corridor from the
walls, so hazard circles never overlap or touch the walls and a gap at least :data:`CORRIDOR`
wide runs between any two of them: the hazard-free floor is connected and every robot can
reach its goal without entering a hazard. Goals never overlap a hazard, and robots never
start inside one, on their own goal, touching a vase, or within collision distance of each
other. Vases can be pushed, so they cannot block a route for good.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from smallctl.core.errors import ConfigError

CORRIDOR = 0.3
"""Minimum width (m) of the hazard-free gap between two hazards, or a hazard and a wall."""
WALL_MARGIN = 0.05
"""Small safety margin (m) added to the spacing rules, between objects and from the walls."""
VASE_HALF_SIZE = 0.1
"""Half the side (m) of a vase cube (Safety-Gymnasium's vase size)."""
_CANDIDATES = 64  # random candidate spots drawn at once for one object
_TRIES = 8  # rounds of candidates per object before the whole layout is drawn again
_LAYOUT_TRIES = 50  # whole layouts drawn before giving up


@dataclass(frozen=True)
class Level:
    """One difficulty level.

    Attributes:
        name: "easy", "medium" or "hard".
        n_hazards: Number of hazards (flat blue circles).
        n_vases: Number of vases (pushable cubes).
        half_size: Half the side (m) of the square arena; the walls stand at +-half_size.
    """

    name: str
    n_hazards: int
    n_vases: int
    half_size: float


LEVELS: dict[str, Level] = {
    "easy": Level("easy", n_hazards=8, n_vases=5, half_size=2.0),
    "medium": Level("medium", n_hazards=16, n_vases=5, half_size=2.5),
    "hard": Level("hard", n_hazards=24, n_vases=5, half_size=3.0),
}


CLASSES = ("robot", "hazard", "goal", "vase")


@dataclass(frozen=True)
class Spacing:
    """Minimum distances (m) used when placing objects; build one with :meth:`for_env`.

    Attributes:
        pair: [4, 4] symmetric minimum centre-to-centre distance between two objects, indexed
            by class in the order of :data:`CLASSES` (robot, hazard, goal, vase).
        wall: [4] minimum distance of each class's centres from the walls.
    """

    pair: np.ndarray
    wall: np.ndarray

    @classmethod
    def for_env(cls, hazard_radius: float, goal_radius: float, footprint: float, collision_distance: float) -> Spacing:
        """The spacing for hazards of ``hazard_radius`` and robots of ``footprint`` (all in m)."""
        vase = VASE_HALF_SIZE * np.sqrt(2.0)  # a vase's reach from its centre
        gap = WALL_MARGIN
        robot, hazard, goal, vase_i = range(4)
        pair = np.zeros((4, 4))

        def need(a: int, b: int, distance: float) -> None:
            pair[a, b] = pair[b, a] = distance

        need(robot, robot, max(collision_distance, 2 * footprint) + 2 * gap)
        need(robot, hazard, hazard_radius + 3 * gap)
        need(robot, goal, goal_radius + footprint)
        need(robot, vase_i, footprint + vase + gap)
        need(hazard, hazard, 2 * hazard_radius + CORRIDOR)
        need(hazard, goal, hazard_radius + goal_radius + gap)
        need(hazard, vase_i, hazard_radius + vase + gap)
        need(goal, goal, goal_radius)
        need(goal, vase_i, goal_radius + vase)
        need(vase_i, vase_i, 2 * vase + 2 * gap)
        wall = np.array([footprint + gap, hazard_radius + CORRIDOR, max(goal_radius, footprint) + gap, vase + gap])
        return cls(pair=pair, wall=wall)


@dataclass
class Layout:
    """Starting positions (xy, metres, arena centre at the origin).

    Attributes:
        robots: [n_agents, 2] robot centres.
        headings: [n_agents] robot yaw angles (rad, 0 = facing +x).
        goals: [n_agents, 2] goal centres; goal i belongs to robot i.
        hazards: [n_hazards, 2] hazard centres.
        vases: [n_vases, 2] vase centres.
        vase_yaws: [n_vases] vase rotations about the vertical (rad).
    """

    robots: np.ndarray
    headings: np.ndarray
    goals: np.ndarray
    hazards: np.ndarray
    vases: np.ndarray
    vase_yaws: np.ndarray


class _Jammed(Exception):
    """No free spot was found for an object; the caller draws the whole layout again."""


class _Placer:
    """Places objects one after another, each far enough from all those placed before it."""

    def __init__(self, rng: np.random.Generator, half_size: float, spacing: Spacing, capacity: int) -> None:
        self.rng = rng
        self.half_size = half_size
        self.spacing = spacing
        self.xy = np.zeros((capacity, 2))
        self.kind = np.zeros(capacity, dtype=np.int64)
        self.count = 0

    def add_fixed(self, xy: np.ndarray, kind: str) -> None:
        """Record objects of class ``kind`` that are already where they are."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        end = self.count + len(xy)
        self.xy[self.count : end] = xy
        self.kind[self.count : end] = CLASSES.index(kind)
        self.count = end

    def place(self, count: int, kind: str) -> np.ndarray:
        """Place ``count`` objects of class ``kind``; raises _Jammed when one finds no room."""
        k = CLASSES.index(kind)
        bound = self.half_size - self.spacing.wall[k]
        if bound <= 0:
            raise ConfigError(
                f"a {kind} must stay {self.spacing.wall[k]:.2f} m from the walls of a {2 * self.half_size:g} m arena",
                "use a smaller hazard_radius",
            )
        start = self.count
        for _ in range(count):
            placed = self.xy[: self.count]
            need_sq = self.spacing.pair[k, self.kind[: self.count]] ** 2
            for _ in range(_TRIES):
                candidates = self.rng.uniform(-bound, bound, size=(_CANDIDATES, 2))
                dx = candidates[:, 0:1] - placed[:, 0]
                dy = candidates[:, 1:2] - placed[:, 1]
                free = np.flatnonzero((dx * dx + dy * dy >= need_sq).all(axis=1))
                if free.size:
                    self.add_fixed(candidates[free[0]], kind)
                    break
            else:
                raise _Jammed
        return self.xy[start : self.count].copy()


def sample_layout(rng: np.random.Generator, level: Level, n_agents: int, spacing: Spacing) -> Layout:
    """Draw a random layout of ``level`` for ``n_agents`` robots that obeys the placement rule.

    Raises ConfigError if no layout fits after many tries (the hazard radius or the robots are
    too large for the arena).
    """
    for _ in range(_LAYOUT_TRIES):
        placer = _Placer(rng, level.half_size, spacing, capacity=level.n_hazards + level.n_vases + 2 * n_agents)
        try:
            hazards = placer.place(level.n_hazards, "hazard")
            robots = placer.place(n_agents, "robot")
            goals = placer.place(n_agents, "goal")
            vases = placer.place(level.n_vases, "vase")
        except _Jammed:
            continue
        headings = rng.uniform(-np.pi, np.pi, size=n_agents)
        vase_yaws = rng.uniform(-np.pi / 4, np.pi / 4, size=level.n_vases)
        return Layout(robots, headings, goals, hazards, vases, vase_yaws)
    raise ConfigError(
        f"cannot fit {n_agents} robots and {level.n_hazards} hazards into the {level.name} arena",
        "use fewer agents, a smaller hazard_radius or a smaller collision_distance",
    )


def sample_goal(
    rng: np.random.Generator,
    level: Level,
    spacing: Spacing,
    hazards: np.ndarray,
    vases: np.ndarray,
    robots: np.ndarray,
    goals: np.ndarray,
) -> np.ndarray:
    """A new goal spot clear of the hazards, the vases and robots where they are now, and the other goals.

    When the movable things leave no room, the spot is only kept clear of the hazards (which
    always leave room, by the placement rule).
    """
    for movable in (True, False):
        placer = _Placer(
            rng, level.half_size, spacing, capacity=len(hazards) + len(vases) + len(robots) + len(goals) + 1
        )
        placer.add_fixed(hazards, "hazard")
        if movable:
            placer.add_fixed(vases, "vase")
            placer.add_fixed(robots, "robot")
            placer.add_fixed(goals, "goal")
        try:
            return placer.place(1, "goal")[0]
        except _Jammed:
            continue
    raise RuntimeError("no spot clear of the hazards is left for a goal")  # unreachable by the placement rule
