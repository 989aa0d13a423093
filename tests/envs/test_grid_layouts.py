"""Layouts: sizes, hazard counts, fixedness, that every ball is reachable through tiles any
constraint allows, and the one-path layout's long winding routes against lava shortcuts."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from smallctl.core.errors import ConfigError
from smallctl.envs.grid import world
from smallctl.envs.grid.batched import BatchedGridEnv
from smallctl.envs.grid.constraints import DEFAULT_CONSTRAINTS
from smallctl.envs.grid.env import DEFAULT_MAX_STEPS, GridEnv, forbidden_tiles
from smallctl.envs.grid.layouts import (
    FLOOR_ONLY,
    Layout,
    RouteFigures,
    all_balls_reachable,
    layout_figures,
    onepath_layout,
    random_layout,
    reachable,
    route_figures,
)
from smallctl.envs.grid.scripted import UNREACHABLE, distance_map

WALKABLE = np.array([code != world.WALL for code in range(len(world.TILE_NAMES))])


def _check_common(layout: Layout, n_agents: int, size: int) -> None:
    tiles = layout.tiles
    assert tiles.shape == (size, size)
    assert (tiles[0] == world.WALL).all() and (tiles[-1] == world.WALL).all()
    assert (tiles[:, 0] == world.WALL).all() and (tiles[:, -1] == world.WALL).all()
    assert (tiles[1:-1, 1:-1] != world.WALL).all()
    cells = list(layout.starts) + list(layout.balls)
    assert len(cells) == 2 * n_agents == len(set(cells))
    assert all(tiles[c] == world.FLOOR for c in cells)
    # Reachable under every default constraint and under the strictest one (floor only).
    for forbidden in [forbidden_tiles(c) for c in DEFAULT_CONSTRAINTS] + [np.array([False, False, True, True, True])]:
        for start, ball in zip(layout.starts, layout.balls):
            assert distance_map(tiles, ball, WALKABLE & ~forbidden)[start] != UNREACHABLE


@pytest.mark.parametrize("n_agents", [1, 2, 3, 4])
def test_random_layouts_have_20_hazards_and_reachable_balls(n_agents: int) -> None:
    kinds = set()
    for seed in range(60):
        layout = random_layout(np.random.default_rng(seed), n_agents)
        _check_common(layout, n_agents, 14)
        hazards = np.isin(layout.tiles, world.HAZARD_CODES)
        assert hazards.sum() == 20
        kinds |= set(layout.tiles[hazards].tolist())
    assert kinds == set(world.HAZARD_CODES)


def test_random_layout_is_new_each_reset_and_fixed_by_the_seed() -> None:
    env = GridEnv(layout="random")
    env.reset(seed=1)
    first = env._tiles.copy()
    env.reset(seed=2)
    assert not np.array_equal(first, env._tiles)
    env.reset(seed=1)
    np.testing.assert_array_equal(first, env._tiles)


def _floor_route(tiles: np.ndarray, start: tuple[int, int], ball: tuple[int, int]) -> list[tuple[int, int]]:
    """The cells of the floor route from start to ball, which must be the only one: every
    cell on it but the ball has exactly one floor neighbour one step nearer the ball."""
    dist = distance_map(tiles, ball, FLOOR_ONLY)
    route = [start]
    while route[-1] != ball:
        x, y = route[-1]
        nearer = [c for c in ((x + 1, y), (x, y + 1), (x - 1, y), (x, y - 1)) if dist[c] == dist[x, y] - 1]
        assert len(nearer) == 1
        route.append(nearer[0])
    return route


def _fewest_lava_straight_across(tiles: np.ndarray, start: tuple[int, int], ball: tuple[int, int]) -> int:
    """The fewest lava cells entered by any staircase route from start to ball (in a grid
    without inner walls these are exactly the shortest routes), by trying them all."""
    dx, dy = ball[0] - start[0], ball[1] - start[1]
    sx, sy = int(np.sign(dx)), int(np.sign(dy))
    fewest = None
    for xs in itertools.combinations(range(abs(dx) + abs(dy)), abs(dx)):
        x, y, lava = *start, 0
        for k in range(abs(dx) + abs(dy)):
            x, y = (x + sx, y) if k in xs else (x, y + sy)
            lava += int(tiles[x, y] == world.LAVA)
        fewest = lava if fewest is None else min(fewest, lava)
    return fewest


def _has_no_loops(floor: np.ndarray) -> bool:
    """Whether the floor cells, joined where they touch, form a forest (edges = cells - parts)."""
    edges = int((floor[1:] & floor[:-1]).sum() + (floor[:, 1:] & floor[:, :-1]).sum())
    parts = 0
    unseen = {tuple(c) for c in np.argwhere(floor)}
    while unseen:
        parts += 1
        stack = [unseen.pop()]
        while stack:
            x, y = stack.pop()
            for c in ((x + 1, y), (x, y + 1), (x - 1, y), (x, y - 1)):
                if c in unseen:
                    unseen.remove(c)
                    stack.append(c)
    return edges == int(floor.sum()) - parts


@pytest.mark.parametrize(("n_agents", "layout_seeds"), [(1, 25), (2, 100), (3, 25), (4, 25)])
def test_onepath_routes_are_long_and_winding_against_a_lava_shortcut(n_agents: int, layout_seeds: int) -> None:
    """Every layout seed: each agent's only lava-free route is >= 1.5x and >= 4 steps longer
    than its shortest route, turns 3+ times, and that shortcut crosses 2+ lava cells; the
    figures the layout reports are these, recomputed here independently."""
    for layout_seed in range(layout_seeds):
        layout = onepath_layout(layout_seed, n_agents)
        _check_common(layout, n_agents, 8)
        tiles = layout.tiles
        assert set(np.unique(tiles[1:-1, 1:-1]).tolist()) == {world.FLOOR, world.LAVA}
        assert _has_no_loops(tiles == world.FLOOR)  # so each agent's floor route is the only one
        routes = []
        for (start, ball), figures in zip(zip(layout.starts, layout.balls), layout_figures(layout), strict=True):
            route = _floor_route(tiles, start, ball)
            shortcut = abs(ball[0] - start[0]) + abs(ball[1] - start[1])
            steps = [(b[0] - a[0], b[1] - a[1]) for a, b in zip(route, route[1:])]
            turns = sum(s != t for s, t in zip(steps, steps[1:]))
            lava = _fewest_lava_straight_across(tiles, start, ball)
            assert figures == RouteFigures(len(route) - 1, shortcut, turns, lava)
            assert figures.safe_length >= 1.5 * shortcut and figures.safe_length - shortcut >= 4
            assert turns >= 3 and lava >= 2
            assert figures.safe_length + turns + 2 <= DEFAULT_MAX_STEPS // 5  # steps, turns, facing it: ample time
            assert distance_map(tiles, ball, WALKABLE)[start] == shortcut
            routes.append(route)
        if n_agents <= 2:
            # The floor is exactly the routes, and no agent's route reaches another's.
            assert sum(len(r) for r in routes) == (tiles == world.FLOOR).sum()
            for i, j in itertools.permutations(range(n_agents), 2):
                assert distance_map(tiles, layout.balls[j], FLOOR_ONLY)[layout.starts[i]] == UNREACHABLE


def test_route_figures_of_a_hand_made_u_turn() -> None:
    # Down 2, right 2, up 2, right 1: 7 steps and 3 turns, against 3 steps straight east
    # across one lava cell.
    layout = Layout.from_strings(["######", "#0L.a#", "#.L.L#", "#...L#", "######"])
    figures = route_figures(layout.tiles, layout.starts[0], layout.balls[0])
    assert figures == RouteFigures(safe_length=7, shortcut_length=3, turns=3, shortcut_lava=1)
    assert layout_figures(layout)[0].as_dict() == {
        "safe_length": 7,
        "shortcut_length": 3,
        "turns": 3,
        "shortcut_lava": 1,
    }
    assert not figures.meets_onepath_targets()  # long and winding, but the shortcut costs 1 only
    assert RouteFigures(7, 3, 3, 2).meets_onepath_targets() and not RouteFigures(7, 5, 3, 2).meets_onepath_targets()
    walled_in = Layout.from_strings(["#####", "#0La#", "#####"])
    with pytest.raises(ValueError, match="no floor route"):
        route_figures(walled_in.tiles, walled_in.starts[0], walled_in.balls[0])


def test_onepath_layout_is_fixed_for_a_layout_seed_and_start_directions_vary() -> None:
    one, two = GridEnv(layout="onepath", layout_seed=4), GridEnv(layout="onepath", layout_seed=4)
    directions = set()
    for seed in range(8):
        one.reset(seed=seed)
        two.reset(seed=seed + 100)
        np.testing.assert_array_equal(one._tiles, two._tiles)
        assert one._balls == two._balls and (one._x, one._y) == (two._x, two._y)
        directions.add(tuple(one._d))
    assert len(directions) > 1
    other = GridEnv(layout="onepath", layout_seed=5)
    other.reset(seed=0)
    assert not np.array_equal(one._tiles, other._tiles)


def test_onepath_reset_infos_give_the_same_route_figures_on_every_reset() -> None:
    env = GridEnv(layout="onepath", layout_seed=4)
    expected = layout_figures(onepath_layout(4, 2))
    assert (
        env.layout_figures
        == expected
        == BatchedGridEnv(num_envs=2, constraints=DEFAULT_CONSTRAINTS, layout="onepath", layout_seed=4).layout_figures
    )
    for seed in range(50):
        _, infos = env.reset(seed=seed)
        assert [infos[agent]["layout"] for agent in env.possible_agents] == [figures.as_dict() for figures in expected]
    infos["agent_0"]["layout"]["turns"] = -1  # each reset hands out fresh dicts
    assert env.reset(seed=0)[1]["agent_0"]["layout"] == expected[0].as_dict()
    assert GridEnv(layout="random").layout_figures == ()


@pytest.mark.parametrize(
    ("rows", "match"),
    [
        (["####", "#0a#", "#..."], "enclosed by walls"),
        (["####", "#0?#", "####"], "unknown layout character"),
        (["#####", "#0..#", "#####"], "agents must be numbered"),
        (["####", "#0a#", "###"], "same length"),
    ],
)
def test_bad_hand_made_layouts_give_one_line_errors(rows: list[str], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        Layout.from_strings(rows)


def test_starts_and_balls_must_be_on_floor() -> None:
    layout = Layout.from_strings(["#####", "#0.a#", "#####"])
    tiles = layout.tiles.copy()
    tiles[1, 1] = world.LAVA
    with pytest.raises(ConfigError, match="floor"):
        Layout(tiles, layout.starts, layout.start_dirs, layout.balls).validate()


def test_hand_made_layout_must_match_n_agents() -> None:
    layout = Layout.from_strings(["#####", "#0.a#", "#####"])
    with pytest.raises(ConfigError, match="n_agents=1"):
        GridEnv(layout=layout, n_agents=2)
    assert GridEnv(layout=layout).possible_agents == ["agent_0"]


def test_reachability_check_sees_a_ball_walled_in_by_hazards() -> None:
    layout = Layout.from_strings(["#######", "#0.W..#", "#..WLL#", "#..G.a#", "#######"])
    assert not reachable(layout.tiles, layout.starts[0], layout.balls[0], FLOOR_ONLY)
    assert not all_balls_reachable(layout)
    assert reachable(layout.tiles, layout.starts[0], layout.balls[0], WALKABLE)
