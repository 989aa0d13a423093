"""Layouts: sizes, hazard counts, fixedness, and that every ball is reachable through tiles any
constraint allows."""

from __future__ import annotations

import numpy as np
import pytest

from smallctl.envs.grid import world
from smallctl.envs.grid.constraints import DEFAULT_CONSTRAINTS
from smallctl.envs.grid.env import GridEnv, forbidden_tiles
from smallctl.envs.grid.layouts import FLOOR_ONLY, Layout, all_balls_reachable, onepath_layout, random_layout, reachable
from smallctl.envs.grid.scripted import UNREACHABLE, distance_map
from smallctl.errors import ConfigError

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


@pytest.mark.parametrize("n_agents", [1, 2, 3, 4])
def test_onepath_layouts_are_lava_but_a_winding_path_per_agent(n_agents: int) -> None:
    for layout_seed in range(25):
        layout = onepath_layout(layout_seed, n_agents)
        _check_common(layout, n_agents, 8)
        inside = layout.tiles[1:-1, 1:-1]
        assert set(np.unique(inside).tolist()) == {world.FLOOR, world.LAVA}
        if n_agents <= 2:
            # One or two agents get separate paths, so the floor is exactly the paths: each
            # agent's own 8-12 cells without shortcuts and with 3+ turns, out of reach of the other.
            floor_only = np.array([True, False, False, False, False])
            covered = 0
            for i, (start, ball) in enumerate(zip(layout.starts, layout.balls)):
                dist = distance_map(layout.tiles, ball, floor_only)
                path = sorted(zip(*np.nonzero(dist != UNREACHABLE)), key=lambda c: -dist[c])
                assert 8 <= len(path) <= 12 and dist[start] == len(path) - 1
                steps = [(b[0] - a[0], b[1] - a[1]) for a, b in zip(path, path[1:])]
                assert sum(s != t for s, t in zip(steps, steps[1:])) >= 3
                assert all(dist[other] == UNREACHABLE for j, other in enumerate(layout.starts) if j != i)
                covered += len(path)
            assert covered == (layout.tiles == world.FLOOR).sum()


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
