"""BatchedGridEnv gives exactly GridEnv's trajectories, autoresets included, and resumes exactly."""

from __future__ import annotations

import copy
from dataclasses import fields

import numpy as np
import pytest

from smallctl.core.constraint import COST_PARTS
from smallctl.core.errors import ConfigError
from smallctl.envs.batch_api import BatchStep
from smallctl.envs.grid.batched import BatchedGridEnv
from smallctl.envs.grid.constraints import DEFAULT_CONSTRAINTS
from smallctl.envs.grid.env import GridEnv
from smallctl.envs.grid.layouts import Layout
from smallctl.envs.grid.rules import COSTS
from smallctl.envs.registry import env_spec

POOL = (
    *DEFAULT_CONSTRAINTS,
    {"text": "Stay off the water and the grass.", "forbids": ["water", "grass"], "collisions": True},
)


def _actions(mirror: GridEnv, rng: np.random.Generator, scripted: bool, n_agents: int) -> np.ndarray:
    """One env's actions: the scripted policy with some noise, or uniform random; invalid
    values for agents that are not live (the batched env must ignore them)."""
    row = rng.integers(0, 3, size=n_agents)
    for i, agent in enumerate(mirror.possible_agents):
        if agent not in mirror.agents:
            row[i] = -99
    if scripted:
        for agent, action in mirror.scripted_actions().items():
            if rng.random() < 0.8:
                row[int(agent.split("_")[1])] = action
    return row


def _check_reset(
    batched: BatchedGridEnv,
    mirrors: list[GridEnv],
    b: int,
    obs: np.ndarray,
    state: np.ndarray,
    description_id: np.ndarray,
) -> None:
    """Reset mirror b to batched env b's new episode and compare the first observation."""
    constraint = batched.constraints[batched.constraint_index[b]]
    mirror_obs, infos = mirrors[b].reset(seed=int(batched.episode_seeds[b]), options={"constraint": constraint})
    for i, agent in enumerate(mirrors[b].possible_agents):
        np.testing.assert_array_equal(obs[b, i], mirror_obs[agent])
        assert description_id[b, i] == infos[agent]["description_id"]
    np.testing.assert_array_equal(state[b], mirrors[b].state())


@pytest.mark.parametrize(
    ("layout", "n_agents", "max_steps"), [("random", 2, 70), ("random", 4, 50), ("onepath", 2, 40), ("onepath", 4, 30)]
)
def test_batched_matches_parallel_env(layout: str, n_agents: int, max_steps: int) -> None:
    B = 6
    batched = BatchedGridEnv(num_envs=B, constraints=POOL, layout=layout, n_agents=n_agents, max_steps=max_steps)
    mirrors = [GridEnv(layout=layout, n_agents=n_agents, max_steps=max_steps) for _ in range(B)]
    first = batched.reset(seed=7)
    assert first.obs.shape == (B, n_agents, batched.obs_dim) and first.state.shape == (B, batched.state_dim)
    for b in range(B):
        _check_reset(batched, mirrors, b, first.obs, first.state, first.description_id)
    np.testing.assert_array_equal(first.constraint_index, batched.constraint_index)

    rng = np.random.default_rng(0)
    seen = {"found": 0, "hazard": 0.0, "collision": 0.0, "done": 0, "truncated": 0}
    for _ in range(3 * max_steps):
        actions = np.stack([_actions(mirrors[b], rng, scripted=b % 2 == 0, n_agents=n_agents) for b in range(B)])
        out = batched.step(actions)
        for b in range(B):
            mirror = mirrors[b]
            live = list(mirror.agents)
            assert [out.active[b, i] for i in range(n_agents)] == [a in live for a in mirror.possible_agents]
            obs, rewards, terms, truncs, infos = mirror.step({a: int(actions[b, int(a.split("_")[1])]) for a in live})
            assert batched.constraints[out.constraint_index[b]] == mirror.constraint
            for i, agent in enumerate(mirror.possible_agents):
                assert out.cost_vase[b, i] == 0  # the grid has no vases
                if agent not in live:
                    assert (
                        out.cost[b, i] == out.cost_hazard[b, i] == out.cost_collision[b, i] == 0
                        and not out.terminated[b, i]
                    )
                    if not out.done[b]:
                        assert not out.obs[b, i].any()
                    continue
                assert out.reward[b] == np.float32(rewards[agent])
                assert out.cost_hazard[b, i] == infos[agent]["cost_hazard"]
                assert out.cost_collision[b, i] == infos[agent]["cost_collision"]
                assert out.cost[b, i] == infos[agent]["cost"]
                assert out.terminated[b, i] == terms[agent], (b, i, out.terminated[b], terms)
                assert out.description_id[b, i] == infos[agent]["description_id"], (
                    b,
                    i,
                    terms,
                    infos[agent],
                    mirror.descriptions[out.description_id[b, i]],
                )
                assert out.terminated[b, i] == terms[agent]
                assert out.truncated[b] == truncs[agent]
                if not out.done[b]:
                    np.testing.assert_array_equal(out.obs[b, i], obs[agent])
                seen["found"] += terms[agent]
                seen["hazard"] += infos[agent]["cost_hazard"]
                seen["collision"] += infos[agent]["cost_collision"]
            assert out.done[b] == (not mirror.agents)
            if out.done[b]:
                seen["done"] += 1
                seen["truncated"] += bool(out.truncated[b])
                np.testing.assert_array_equal(out.final_state[b], mirror.state())  # the state the episode ended in
                _check_reset(batched, mirrors, b, out.obs, out.state, batched._last_description)
                assert out.next_constraint_index[b] == batched.constraint_index[b]
            else:
                np.testing.assert_array_equal(out.state[b], mirror.state())
                np.testing.assert_array_equal(out.final_state[b], out.state[b])
                assert out.next_constraint_index[b] == out.constraint_index[b]
    # The comparison covered balls found, both costs, and autoresets after both endings.
    assert seen["found"] > 0 and seen["hazard"] > 0 and seen["collision"] > 0
    assert seen["truncated"] > 0 and seen["done"] > seen["truncated"]


def test_episode_seeds_and_constraints_come_from_the_batch_seed() -> None:
    one = BatchedGridEnv(num_envs=4, constraints=POOL)
    two = BatchedGridEnv(num_envs=4, constraints=POOL)
    one.reset(seed=3), two.reset(seed=3)
    np.testing.assert_array_equal(one.episode_seeds, two.episode_seeds)
    np.testing.assert_array_equal(one.constraint_index, two.constraint_index)
    assert one.episode_seeds.dtype == np.int64 and len(set(one.episode_seeds.tolist())) == 4
    two.reset(seed=4)
    assert not np.array_equal(one.episode_seeds, two.episode_seeds)


def test_bad_arguments_give_one_line_errors() -> None:
    with pytest.raises(ConfigError, match="at least one constraint"):
        BatchedGridEnv(num_envs=2, constraints=[])
    with pytest.raises(ConfigError, match="not grid tiles"):
        BatchedGridEnv(num_envs=2, constraints=[{"text": "no vases", "forbids": ["vase"]}])
    with pytest.raises(ConfigError, match="num_envs"):
        BatchedGridEnv(num_envs=0, constraints=POOL)
    env = BatchedGridEnv(num_envs=2, constraints=POOL)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros((3, 2), dtype=np.int64))
    with pytest.raises(ValueError, match="forward"):
        env.step(np.full((2, 2), 5))


def test_batched_matches_on_a_hand_made_layout_with_a_shared_cell() -> None:
    # Agents 1 and 2 step onto the same cell, in view of agent 0 (see test_grid_rules.py).
    layout = Layout.from_strings(
        ["#######", "#0...a#", "#.....#", "#.1.2.#", "#.....#", "#c...b#", "#######"], (1, 0, 2)
    )
    batched = BatchedGridEnv(num_envs=2, constraints=POOL, layout=layout)
    mirrors = [GridEnv(layout=layout), GridEnv(layout=layout)]
    first = batched.reset(seed=0)
    _check_reset(batched, mirrors, 0, first.obs, first.state, first.description_id)
    out = batched.step(np.full((2, 3), 2))
    obs, _, _, _, infos = mirrors[0].step({a: 2 for a in mirrors[0].agents})
    for i, agent in enumerate(mirrors[0].possible_agents):
        np.testing.assert_array_equal(out.obs[0, i], obs[agent])
        assert out.description_id[0, i] == infos[agent]["description_id"]
    np.testing.assert_array_equal(out.state[0], mirrors[0].state())


SMALL_ROOM = Layout.from_strings(["######", "#0.a.#", "#....#", "#.b.1#", "######"])
"""A 4x3 room where random actions find balls within a few steps."""


def _assert_same_steps(one: BatchedGridEnv, two: BatchedGridEnv, rng: np.random.Generator, steps: int) -> None:
    for _ in range(steps):
        actions = rng.integers(3, size=(one.num_envs, one.n_agents))
        a, b = one.step(actions), two.step(actions)
        for field in fields(BatchStep):
            np.testing.assert_array_equal(getattr(a, field.name), getattr(b, field.name), err_msg=field.name)


@pytest.mark.parametrize("layout", ["onepath", SMALL_ROOM])
def test_state_dict_continues_exactly_mid_episode(layout) -> None:
    rng = np.random.default_rng(2)
    env = BatchedGridEnv(num_envs=5, constraints=POOL, layout=layout, max_steps=25)
    env.reset(seed=1)
    for t in range(100):  # past autoresets, into the middle of episodes
        env.step(rng.integers(3, size=(5, env.n_agents)))
        if t >= 36 and (layout is not SMALL_ROOM or not env._in_world.all()):
            break
    if layout is SMALL_ROOM:
        assert not env._in_world.all()  # some balls are gone from the grid and its rotated views
    saved = env.state_dict()
    kept = copy.deepcopy(saved)
    twin = BatchedGridEnv(num_envs=5, constraints=POOL, layout=layout, max_steps=25)
    twin.load_state_dict(saved)  # never reset: everything comes from the saved state
    _assert_same_steps(env, twin, rng, 60)
    for name, value in kept.items():  # the saved state is a copy, untouched by the steps since
        if isinstance(value, np.ndarray):
            np.testing.assert_array_equal(saved[name], value)
        else:
            assert saved[name] == value


def test_state_dict_refuses_an_env_of_another_shape() -> None:
    env = BatchedGridEnv(num_envs=3, constraints=POOL, layout="onepath")
    env.reset(seed=0)
    with pytest.raises(ConfigError, match="same num_envs, layout and n_agents"):
        BatchedGridEnv(num_envs=4, constraints=POOL, layout="onepath").load_state_dict(env.state_dict())
    with pytest.raises(ConfigError, match="not a BatchedGridEnv's"):
        env.load_state_dict({"rng": None})


def test_the_grid_charges_the_cost_parts_its_spec_declares() -> None:
    assert set(COSTS) <= set(COST_PARTS) and env_spec("grid-onepath").cost_parts == COSTS
    env = BatchedGridEnv(num_envs=2, constraints=POOL)
    env.reset(seed=0)
    step = env.step(np.zeros((2, 2), dtype=np.int64))
    for part in set(COST_PARTS) - set(COSTS):
        assert not getattr(step, part).any()
