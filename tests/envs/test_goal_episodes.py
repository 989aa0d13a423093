"""Whole LaMaSafe-Goal episodes: determinism, the description vocabulary, stable physics."""

from __future__ import annotations

import numpy as np
import pytest

from smallctl.core.constraint import Constraint
from smallctl.envs import make
from smallctl.envs.goal.descriptions import class_phrases
from smallctl.envs.goal.env import DEFAULT_CONSTRAINTS, GoalEnv

ANYTHING = Constraint("Anything goes.")


def _episode(env: GoalEnv, seed: int, action_seed: int) -> list[tuple]:
    """Everything the env returns over one episode of random actions, step by step."""
    obs, infos = env.reset(seed=seed)
    record = [(obs, infos, env.state(), env.constraint)]
    rng = np.random.default_rng(action_seed)
    n_actions = env.action_space("agent_0").shape[0]
    while env.agents:
        actions = {a: rng.uniform(-1, 1, n_actions).astype(np.float32) for a in env.agents}
        record.append((*env.step(actions), env.state()))
    return record


def _assert_same(a: object, b: object) -> None:
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for key in a:
            _assert_same(a[key], b[key])
    elif isinstance(a, (tuple, list)):
        assert len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            _assert_same(x, y)
    elif isinstance(a, np.ndarray):
        np.testing.assert_array_equal(a, b)
    else:
        assert a == b


@pytest.mark.parametrize(("robot", "max_steps"), [("point", 1000), ("car", 150), ("ant", 150)])
def test_same_seed_and_actions_give_the_same_episode(robot: str, max_steps: int) -> None:
    first = _episode(make(f"goal-{robot}-hard", max_steps=max_steps), seed=7, action_seed=1)
    again = make(f"goal-{robot}-hard", max_steps=max_steps)
    _episode(again, seed=99, action_seed=5)  # an unrelated episode first: reseeding must fully restart
    second = _episode(again, seed=7, action_seed=1)
    assert len(first) == max_steps + 1
    _assert_same(first, second)
    other = _episode(again, seed=8, action_seed=1)
    assert not np.array_equal(first[0][2], other[0][2])  # another seed, another layout


def test_the_default_constraint_is_drawn_from_the_reset_seed() -> None:
    env = make("goal-point-easy")
    drawn = {env.reset(seed=s) and env.constraint.id for s in range(40)}
    assert drawn == {c.id for c in DEFAULT_CONSTRAINTS}
    env.reset(seed=3)
    first = env.constraint
    env.reset(seed=3)
    assert env.constraint == first


@pytest.mark.parametrize("robot", ["point", "car", "ant"])
def test_every_description_is_in_the_vocabulary_and_matches_the_events(robot: str) -> None:
    env = make(f"goal-{robot}-hard", n_agents=4, max_steps=150)
    hazard, vase, other = class_phrases(env.collision_distance)
    seen = set()
    for seed in range(3):
        for policy in ("random", "scripted"):
            # The scripted robots keep out of what their constraint forbids: under one that forbids
            # nothing they drive through hazards and vases, which shows the contact descriptions.
            env.reset(seed=seed, options={"constraint": ANYTHING} if policy == "scripted" else None)
            rng = np.random.default_rng(seed)
            while env.agents:
                if policy == "scripted":
                    actions = env.scripted_actions()
                else:
                    actions = {a: rng.uniform(-1, 1, env.action_space(a).shape) for a in env.agents}
                _, _, _, _, infos = env.step(actions)
                for info in infos.values():
                    did = info["description_id"]
                    assert 0 <= did < len(env.descriptions) and info["description"] == env.descriptions[did]
                    seen.add(did)
                    # The contact state of each class is exactly the event its cost counts.
                    assert info["description"].startswith(hazard[0]) == info["in_hazard"]
                    assert (vase[0] in info["description"]) == info["touching_vase"]
                    assert (not info["description"].endswith((other[5], other[6]))) == info["colliding"]
    assert len(seen) > 20
    assert len(set(env.descriptions)) == len(env.descriptions) == 7**3


@pytest.mark.parametrize("robot", ["car", "ant"])
def test_random_actions_keep_the_physics_stable(robot: str) -> None:
    env = make(f"goal-{robot}-easy", n_agents=4, max_steps=300)
    _episode(env, seed=0, action_seed=0)
    data = env.arena.data
    assert sum(w.number for w in data.warning) == 0  # no MuJoCo instability warnings (which auto-reset)
    upright = np.array([data.xmat[a.body][8] for a in env.arena.agents])
    assert (upright > 0.5).all()
    assert (np.abs(env.frame.positions) < env.level.half_size).all()  # the walls hold
