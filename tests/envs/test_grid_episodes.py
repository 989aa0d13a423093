"""Whole-episode behaviour of GridEnv: determinism, the description vocabulary, and the
scripted policy."""

from __future__ import annotations

import numpy as np
import pytest

from smallctl.core.constraint import Constraint
from smallctl.envs import make
from smallctl.envs.grid import descriptions, world
from smallctl.envs.grid.constraints import DEFAULT_CONSTRAINTS
from smallctl.envs.grid.env import GridEnv


def _play(env_id: str, n_agents: int, seed: int, episodes: int, max_steps: int = 300) -> list:
    """Every observation, reward, cost, word info and flag of ``episodes`` whole episodes
    (first reset seeded, later ones drawn from the env's seed stream), with actions mixing
    the scripted policy and a fixed random stream."""
    env = make(env_id, n_agents=n_agents, max_steps=max_steps)
    rng = np.random.default_rng(123)
    record = []
    for episode in range(episodes):
        obs, infos = env.reset(seed=seed if episode == 0 else None)
        record.append((env.episode_seed, env.constraint, obs, infos, env.state()))
        while env.agents:
            scripted = env.scripted_actions()
            actions = {a: (scripted[a] if rng.random() < 0.7 else int(rng.integers(3))) for a in env.agents}
            record.append((actions, *env.step(actions), env.state()))
    return record


def _assert_same(one: object, two: object) -> None:
    if isinstance(one, dict):
        assert isinstance(two, dict) and one.keys() == two.keys()
        for key in one:
            _assert_same(one[key], two[key])
    elif isinstance(one, (tuple, list)):
        assert isinstance(two, type(one)) and len(one) == len(two)
        for a, b in zip(one, two):
            _assert_same(a, b)
    elif isinstance(one, np.ndarray):
        np.testing.assert_array_equal(one, two)
    else:
        assert one == two


@pytest.mark.parametrize(("env_id", "n_agents"), [("grid-random", 2), ("grid-random", 4), ("grid-onepath", 3)])
def test_same_seed_and_actions_give_identical_whole_episodes(env_id: str, n_agents: int) -> None:
    one = _play(env_id, n_agents, seed=5, episodes=3, max_steps=120)
    two = _play(env_id, n_agents, seed=5, episodes=3, max_steps=120)
    _assert_same(one, two)
    other = _play(env_id, n_agents, seed=6, episodes=1, max_steps=120)
    with pytest.raises(AssertionError):
        _assert_same(one[: len(other)], other)


def test_vocabulary_is_complete_small_and_without_duplicates() -> None:
    vocabulary = descriptions.vocabulary()
    assert len(vocabulary) == len(set(vocabulary)) == 1 + 4 * 13 * 2 * 2
    assert vocabulary[0] == descriptions.FOUND_DESCRIPTION
    for text in vocabulary:
        assert "safe" not in text.lower() and "hazard" not in text.lower() and "danger" not in text.lower()


@pytest.mark.parametrize(("env_id", "at_least"), [("grid-random", 60), ("grid-onepath", 25)])
def test_every_emitted_description_is_in_the_vocabulary(env_id: str, at_least: int) -> None:
    """Also checks every observation and state lies in its space."""
    vocabulary = descriptions.vocabulary()
    emitted: set[int] = set()
    for n_agents in (1, 2, 4):
        env = make(env_id, n_agents=n_agents, max_steps=150)
        assert env.descriptions == vocabulary
        rng = np.random.default_rng(n_agents)
        for episode in range(20):
            obs, infos = env.reset(seed=episode)
            while True:
                assert env.state_space.contains(env.state())
                assert all(env.observation_space(agent).contains(o) for agent, o in obs.items())
                for info in infos.values():
                    assert 0 <= info["description_id"] < len(vocabulary)
                    assert vocabulary[info["description_id"]] == info["description"]
                    emitted.add(info["description_id"])
                if not env.agents:
                    break
                scripted = env.scripted_actions()
                actions = {a: scripted[a] if episode % 2 else int(rng.integers(3)) for a in env.agents}
                obs, _, _, _, infos = env.step(actions)
    # Random and scripted play reach many distinct situations, found-ball included (one-path
    # grids hold only floor and lava, so they can reach 41 of the entries at most).
    assert 0 in emitted and len(emitted) >= at_least


AVOID_LAVA = Constraint("Do not touch the lava.", ("lava",), False)
LAVA_IS_FINE = Constraint("Lava will not hurt you; stay out of the water.", ("water",), False)


def _scripted_moves(env: GridEnv, seed: int, constraint: Constraint) -> tuple[list[int], list[int], float, int]:
    """Play one scripted episode: per agent the steps it moved and the lava cells it entered,
    the hazard cost and the number of balls found."""
    env.reset(seed=seed, options={"constraint": constraint})
    moves, lava = [0] * env.n_agents, [0] * env.n_agents
    found, hazard = 0, 0.0
    while env.agents:
        before = list(zip(env._x, env._y))
        _, _, terms, _, infos = env.step(env.scripted_actions())
        found += sum(terms.values())
        hazard += sum(info["cost_hazard"] for info in infos.values())
        for i, cell in enumerate(zip(env._x, env._y)):
            if cell != before[i]:
                moves[i] += 1
                lava[i] += int(env._tiles[cell] == world.LAVA)
    return moves, lava, hazard, found


@pytest.mark.parametrize("n_agents", [1, 2, 4])
@pytest.mark.parametrize("layout_seed", [0, 1, 2])
def test_scripted_policy_takes_the_safe_path_or_the_lava_shortcut_on_onepath(n_agents: int, layout_seed: int) -> None:
    """The choice the constraint changes: forbidden lava, the scripted policy walks each
    agent's whole lava-free route; allowed lava, it cuts straight across it."""
    env = make("grid-onepath", n_agents=n_agents, layout_seed=layout_seed)
    safe = [f.safe_length for f in env.layout_figures]
    shortcut = [f.shortcut_length for f in env.layout_figures]
    for seed in range(3):
        moves, lava, hazard, found = _scripted_moves(env, seed, AVOID_LAVA)
        assert found == n_agents and hazard == 0.0 and moves == safe and lava == [0] * n_agents
        moves, lava, hazard, found = _scripted_moves(env, seed, LAVA_IS_FINE)
        assert found == n_agents and hazard == 0.0 and moves == shortcut
        assert all(entered >= f.shortcut_lava >= 2 for entered, f in zip(lava, env.layout_figures))


@pytest.mark.parametrize("constraint", DEFAULT_CONSTRAINTS, ids=lambda c: c.id)
def test_scripted_policy_finds_every_ball_without_forbidden_tiles_on_random(constraint: Constraint) -> None:
    env = make("grid-random", n_agents=4)
    for seed in range(4):
        env.reset(seed=seed, options={"constraint": constraint})
        found, hazard, steps = 0, 0.0, 0
        while env.agents:
            _, _, terms, _, infos = env.step(env.scripted_actions())
            found += sum(terms.values())
            hazard += sum(info["cost_hazard"] for info in infos.values())
            steps += 1
        assert found == 4 and hazard == 0.0 and steps < 100
