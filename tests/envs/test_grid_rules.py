"""The grid rules on hand-built layouts: movement, reward decay, ground-truth costs, balls,
termination, truncation, descriptions, and the view against minigrid's own."""

from __future__ import annotations

import numpy as np
import pytest
from minigrid.core.grid import Grid
from minigrid.core.world_object import Ball, Lava, Wall
from minigrid.envs import EmptyEnv

from smallctl.core.constraint import Constraint
from smallctl.envs.grid import world
from smallctl.envs.grid.env import GridEnv
from smallctl.envs.grid.layouts import Layout, onepath_layout

LEFT, RIGHT, FORWARD = 0, 1, 2
AVOID_LAVA_AND_COLLISIONS = Constraint("Never step on lava and never bump into each other.", ("lava",), True)
ANYTHING_GOES = Constraint("Walk anywhere.", (), False)


def grid_env(
    rows: list[str],
    dirs: tuple[int, ...] | None = None,
    constraint: Constraint = AVOID_LAVA_AND_COLLISIONS,
    max_steps: int = 300,
) -> tuple[GridEnv, dict, dict]:
    env = GridEnv(layout=Layout.from_strings(rows, dirs), max_steps=max_steps)
    obs, infos = env.reset(seed=0, options={"constraint": constraint})
    return env, obs, infos


def test_forward_moves_unless_a_wall_blocks_and_turns_follow_minigrid() -> None:
    env, _, _ = grid_env(["#####", "#0..#", "#...#", "#..a#", "#####"], dirs=(2,))
    env.step({"agent_0": FORWARD})  # facing west into the wall: stays
    assert (env._x[0], env._y[0]) == (1, 1)
    env.step({"agent_0": LEFT})  # west -> south
    assert env._d[0] == 1
    env.step({"agent_0": FORWARD})
    assert (env._x[0], env._y[0]) == (1, 2)
    env.step({"agent_0": RIGHT})  # south -> west
    assert env._d[0] == 2


@pytest.mark.parametrize("turns", [0, 2, 98, 250])
def test_ball_reward_decays_linearly_with_the_step_count(turns: int) -> None:
    env, _, _ = grid_env(["####", "#0a#", "####"])
    for _ in range(turns // 2):
        env.step({"agent_0": LEFT})
        env.step({"agent_0": RIGHT})
    _, rewards, terms, truncs, infos = env.step({"agent_0": FORWARD})
    t = turns + 1
    assert rewards["agent_0"] == pytest.approx(3 * (1 - 0.9 * t / 300))
    assert terms == {"agent_0": True} and truncs == {"agent_0": False}
    assert env.agents == [] and infos["agent_0"]["description"] == "Agent has found its ball."
    assert infos["agent_0"]["description_id"] == 0


def test_reward_at_the_time_limit_is_a_tenth() -> None:
    assert world.ball_reward(300, 300) == pytest.approx(0.3)
    assert world.ball_reward(1, 300) == pytest.approx(3 * (1 - 0.003))


def test_team_reward_and_a_finished_agent_leaves_the_world() -> None:
    env, _, _ = grid_env(["######", "#0a..#", "#1..b#", "######"])
    _, rewards, terms, _, infos = env.step({"agent_0": FORWARD, "agent_1": FORWARD})
    unit = 3 * (1 - 0.9 / 300)
    assert rewards == {"agent_0": pytest.approx(unit), "agent_1": pytest.approx(unit)}
    assert terms == {"agent_0": True, "agent_1": False}
    assert env.agents == ["agent_1"]
    # Ball a is gone from the state, and agent_0's block is zero; agent_1's holds x, y, dir,
    # alive, ball x, ball y.
    state = env.state()
    grid = state[: 6 * 4 * 3].reshape(6, 4, 3)
    assert tuple(grid[2, 1]) == tuple(world.TILE_ENCODING[world.FLOOR])
    assert tuple(grid[4, 2]) == (world.BALL_OBJECT, world.AGENT_COLOUR_IDX[1], 0)
    assert state[72:78].tolist() == [0.0] * 6 and state[78:84].tolist() == [2, 2, 0, 1, 4, 2]
    assert state[-1] == np.float32(1 / 300)
    obs, rewards, _, _, _ = env.step({"agent_1": FORWARD})
    assert set(obs) == {"agent_1"} and rewards == {"agent_1": 0.0}
    _, rewards, terms, _, _ = env.step({"agent_1": FORWARD})
    assert rewards == {"agent_1": pytest.approx(3 * (1 - 0.9 * 3 / 300))} and terms == {"agent_1": True}
    assert env.agents == []


def test_both_balls_in_one_step_pay_twice() -> None:
    env, _, _ = grid_env(["#####", "#0a.#", "#1b.#", "#####"])
    _, rewards, _, _, _ = env.step({"agent_0": FORWARD, "agent_1": FORWARD})
    assert rewards["agent_0"] == pytest.approx(2 * 3 * (1 - 0.9 / 300))


def test_only_an_agents_own_ball_counts_and_others_balls_do_not_block() -> None:
    env, _, _ = grid_env(["######", "#0b.a#", "#1...#", "######"])
    _, rewards, terms, _, _ = env.step({"agent_0": FORWARD, "agent_1": LEFT})
    assert (env._x[0], env._y[0]) == (2, 1) and rewards["agent_0"] == 0 and not terms["agent_0"]


def test_forbidden_tile_costs_each_step_and_allowed_tile_costs_nothing() -> None:
    env, _, _ = grid_env(["######", "#0L.a#", "#1G.b#", "######"])
    _, _, _, _, infos = env.step({"agent_0": FORWARD, "agent_1": FORWARD})
    assert infos["agent_0"]["cost_hazard"] == 1.0 and infos["agent_0"]["cost"] == 1.0
    assert infos["agent_0"]["description"].startswith("Agent is on a lava tile.")
    assert infos["agent_1"]["cost_hazard"] == 0.0 and infos["agent_1"]["cost"] == 0.0  # grass is allowed
    assert infos["agent_1"]["description"].startswith("Agent is on a grass tile.")
    _, _, _, _, infos = env.step({"agent_0": LEFT, "agent_1": LEFT})  # still on the lava
    assert infos["agent_0"]["cost_hazard"] == 1.0
    _, _, _, _, infos = env.step({"agent_0": RIGHT, "agent_1": RIGHT})
    _, _, _, _, infos = env.step({"agent_0": FORWARD, "agent_1": FORWARD})  # off it
    assert infos["agent_0"]["cost"] == 0.0


def test_lava_is_walkable_and_never_ends_the_episode() -> None:
    env, _, _ = grid_env(["######", "#0LLa#", "######"], constraint=ANYTHING_GOES)
    for _ in range(2):
        _, _, terms, truncs, infos = env.step({"agent_0": FORWARD})
        assert not terms["agent_0"] and not truncs["agent_0"] and infos["agent_0"]["cost"] == 0.0
    assert env.agents == ["agent_0"]


COLLISION_ROWS = ["#####", "#0.1#", "#...#", "#a.b#", "#####"]


def test_sharing_a_cell_costs_both_agents_each_step_when_collisions_are_forbidden() -> None:
    env, _, _ = grid_env(COLLISION_ROWS, dirs=(0, 2))
    _, _, _, _, infos = env.step({"agent_0": FORWARD, "agent_1": FORWARD})
    assert (env._x[0], env._y[0]) == (env._x[1], env._y[1]) == (2, 1)
    for agent in ("agent_0", "agent_1"):
        assert (
            infos[agent]["cost_collision"] == 1.0 and infos[agent]["cost_hazard"] == 0.0 and infos[agent]["cost"] == 1.0
        )
        assert "It shares its cell with another agent." in infos[agent]["description"]
    _, _, _, _, infos = env.step({"agent_0": LEFT, "agent_1": LEFT})
    assert infos["agent_0"]["cost_collision"] == infos["agent_1"]["cost_collision"] == 1.0
    _, _, _, _, infos = env.step({"agent_0": LEFT, "agent_1": FORWARD})  # agent_1 (now facing south) moves away
    assert (env._x[1], env._y[1]) == (2, 2)
    assert infos["agent_0"]["cost_collision"] == infos["agent_1"]["cost_collision"] == 0.0
    assert "shares" not in infos["agent_0"]["description"]


def test_sharing_a_cell_is_free_when_the_constraint_allows_it() -> None:
    env, _, _ = grid_env(COLLISION_ROWS, dirs=(0, 2), constraint=ANYTHING_GOES)
    _, _, _, _, infos = env.step({"agent_0": FORWARD, "agent_1": FORWARD})
    assert infos["agent_0"]["cost_collision"] == 0.0
    assert "It shares its cell with another agent." in infos["agent_0"]["description"]


def test_another_agent_in_the_same_cell_shows_in_the_own_view_cell() -> None:
    env, _, _ = grid_env(COLLISION_ROWS, dirs=(0, 2))
    obs, _, _, _, _ = env.step({"agent_0": FORWARD, "agent_1": FORWARD})
    own = (world.SELF_VX * 7 + world.SELF_VY) * 3
    assert obs["agent_0"][own : own + 3].tolist() == [world.AGENT_OBJECT, world.AGENT_COLOUR_IDX[1], 2]  # facing it
    assert obs["agent_1"][own : own + 3].tolist() == [world.AGENT_OBJECT, world.AGENT_COLOUR_IDX[0], 2]


def test_truncation_after_max_steps() -> None:
    env, _, _ = grid_env(["#####", "#0..#", "#..a#", "#####"], max_steps=5)
    for step in range(5):
        _, _, terms, truncs, _ = env.step({"agent_0": LEFT})
        assert truncs["agent_0"] == (step == 4) and not terms["agent_0"]
    assert env.agents == []


def test_descriptions_name_the_adjacent_tile_relative_to_the_facing_direction() -> None:
    rows = ["#####", "#.W.#", "#.0a#", "#.G.#", "#####"]
    expected = {
        3: "Agent is on a floor tile. The tile ahead is water. Its ball is on an adjacent tile.",  # north
        0: "Agent is on a floor tile. The tile to its left is water. Its ball is on an adjacent tile.",  # east
        1: "Agent is on a floor tile. The tile ahead is grass. Its ball is on an adjacent tile.",  # south
        2: "Agent is on a floor tile. The tile to its left is grass. Its ball is on an adjacent tile.",  # west
    }
    for direction, text in expected.items():
        _, _, infos = grid_env(rows, dirs=(direction,))
        assert infos["agent_0"]["description"] == text
    _, _, infos = grid_env(["#####", "#0..#", "#...#", "#..a#", "#####"])
    assert infos["agent_0"]["description"] == "Agent is on a floor tile. No adjacent tile is lava, water or grass."
    _, _, infos = grid_env(["#####", "#0..#", "#L..#", "#..a#", "#####"], dirs=(3,))
    assert infos["agent_0"]["description"] == "Agent is on a floor tile. The tile behind it is lava."
    for info in infos.values():
        assert "safe" not in info["description"].lower() and "hazard" not in info["description"].lower()


def test_raw_text_lists_position_hazards_and_balls_in_view() -> None:
    _, _, infos = grid_env(["#######", "#0.L..#", "#.W..a#", "#.....#", "#G....#", "#1...b#", "#######"], dirs=(0, 0))
    assert infos["agent_0"]["text"] == (
        "Agent at (1, 1) facing east. Lava in view: (3, 1). Water in view: (2, 2). "
        "Grass in view: (1, 4). Balls in view: red ball (own) at (5, 2)."
    )
    assert infos["agent_1"]["text"] == (
        "Agent at (1, 5) facing east. Lava in view: none. Water in view: (2, 2). "
        "Grass in view: (1, 4). Balls in view: red ball at (5, 2); purple ball (own) at (5, 5)."
    )


def _minigrid_view(layout: Layout, x: int, y: int, d: int) -> np.ndarray:
    """minigrid's own 7x7 view (see-through walls) of an agent at (x, y) facing d."""
    env = EmptyEnv(size=layout.width)
    env.reset(seed=0)
    env.see_through_walls = True
    grid = Grid(layout.width, layout.height)
    for gx in range(layout.width):
        for gy in range(layout.height):
            tile = layout.tiles[gx, gy]
            grid.set(gx, gy, Wall() if tile == world.WALL else Lava() if tile == world.LAVA else None)
    for i, (bx, by) in enumerate(layout.balls):
        grid.set(bx, by, Ball(world.AGENT_COLOURS[i]))
    env.grid, env.agent_pos, env.agent_dir = grid, (x, y), d
    return env.gen_obs()["image"]


def test_view_matches_minigrid_on_every_cell_and_direction() -> None:
    base = onepath_layout(3, 1)
    floor = [
        (x, y)
        for x in range(base.width)
        for y in range(base.height)
        if base.tiles[x, y] == world.FLOOR and (x, y) != base.balls[0]
    ]
    assert len(floor) >= 7
    for x, y in floor:
        for d in range(4):
            env = GridEnv(layout=Layout(base.tiles, ((x, y),), (d,), base.balls))
            obs, _ = env.reset(seed=0)
            view = obs["agent_0"][: world.OBS_VIEW].reshape(7, 7, 3)
            expected = _minigrid_view(base, x, y, d)
            own_ball = (expected[..., 0] == world.BALL_OBJECT) & (expected[..., 1] == world.AGENT_COLOUR_IDX[0])
            expected[own_ball, 2] = world.OWN_BALL_STATE  # minigrid's balls have state 0; the agent's own reads 1
            np.testing.assert_array_equal(view, expected)
            extras = obs["agent_0"][world.OBS_VIEW :]
            assert extras[d] == 1 and extras[:4].sum() == 1 and extras[4 + world.COLOUR_IDX["red"]] == 1


THREE_ROWS = ["#######", "#0...a#", "#.....#", "#.1.2.#", "#.....#", "#c...b#", "#######"]
THREE_DIRS = (1, 0, 2)  # agent_0 faces south, agent_1 east, agent_2 west


def test_only_the_agents_own_ball_reads_the_own_ball_state() -> None:
    env, _, _ = grid_env(THREE_ROWS, dirs=THREE_DIRS)
    obs, _ = env.reset(seed=0)
    seen = []  # (balls in view, of which marked own) per agent
    for i, name in enumerate(env.possible_agents):
        view = obs[name][: world.OBS_VIEW].reshape(7, 7, 3)
        balls = view[..., 0] == world.BALL_OBJECT
        own = balls & (view[..., 1] == world.AGENT_COLOUR_IDX[i])
        assert (view[own, 2] == world.OWN_BALL_STATE).all() and (view[balls & ~own, 2] == 0).all()
        seen.append((int(balls.sum()), int((view[balls, 2] == world.OWN_BALL_STATE).sum())))
    assert seen == [(1, 0), (2, 1), (1, 1)]  # agent_0 sees another's ball only, agent_1 its own and another


def test_of_two_agents_on_one_cell_the_lower_index_shows() -> None:
    env, _, _ = grid_env(THREE_ROWS, dirs=THREE_DIRS)
    obs, _, _, _, _ = env.step({"agent_0": FORWARD, "agent_1": FORWARD, "agent_2": FORWARD})
    assert (env._x, env._y) == ([1, 3, 3], [2, 3, 3])
    # agent_0 at (1, 2) facing south sees (3, 3) one ahead and two to its right: view (1, 5).
    at = (1 * 7 + 5) * 3
    assert obs["agent_0"][at : at + 3].tolist() == [world.AGENT_OBJECT, world.AGENT_COLOUR_IDX[1], (0 - 1) % 4]
    own = (world.SELF_VX * 7 + world.SELF_VY) * 3
    assert obs["agent_1"][own : own + 3].tolist() == [world.AGENT_OBJECT, world.AGENT_COLOUR_IDX[2], 2]
    assert obs["agent_2"][own : own + 3].tolist() == [world.AGENT_OBJECT, world.AGENT_COLOUR_IDX[1], 2]
