"""BatchedGoalEnv gives exactly the steps of a VectorEnv over GoalEnv copies, and resumes exactly."""

from __future__ import annotations

import copy
from dataclasses import fields

import numpy as np
import pytest

from smallctl.core.errors import ConfigError
from smallctl.envs.batch_api import BatchStep
from smallctl.envs.goal.batched import BatchedGoalEnv
from smallctl.envs.goal.env import DEFAULT_CONSTRAINTS, GoalEnv
from smallctl.envs.vector import VectorEnv
from smallctl.rl.algos.config import TrainConfig
from smallctl.rl.train.environment import make_batched_env


def _pair(num_envs: int, **options) -> tuple[BatchedGoalEnv, VectorEnv]:
    batched = BatchedGoalEnv(num_envs=num_envs, constraints=DEFAULT_CONSTRAINTS, **options)
    looped = VectorEnv(
        lambda: GoalEnv(**options), num_envs=num_envs, constraints=DEFAULT_CONSTRAINTS, pass_constraint=True
    )
    return batched, looped


def _actions(looped: VectorEnv, rng: np.random.Generator) -> np.ndarray:
    """Copy 0 follows the scripted policy (it reaches goals), copy 1 drives in wide circles
    (through hazards and into vases and walls), the others act at random, with out-of-range
    values that both envs must clip."""
    n_actions = looped.action_space.shape[0]
    actions = rng.uniform(-1.5, 1.5, size=(looped.num_envs, looped.n_agents, n_actions)).astype(np.float32)
    scripted = looped.envs[0].scripted_actions()
    actions[0] = np.stack([scripted[a] for a in looped.envs[0].possible_agents])
    if n_actions == 2:  # Point (forward, turn) or Car (left, right wheel)
        actions[1] = (1.0, 0.25) if looped.envs[1].robot.name == "point" else (1.0, 0.8)
    return actions


def _assert_same(one: BatchStep, two: BatchStep) -> None:
    for field in fields(BatchStep):
        a, b = getattr(one, field.name), getattr(two, field.name)
        assert a.dtype == b.dtype, field.name
        np.testing.assert_array_equal(a, b, err_msg=field.name)


# reaches: the scripted Point and Car reach goals within these short episodes; the slow Ant does
# not, and the goal relocation it would exercise is the same code for every robot.
@pytest.mark.parametrize(
    ("robot", "level", "n_agents", "reaches"),
    [("point", "easy", 2, True), ("point", "hard", 4, True), ("car", "medium", 2, True), ("ant", "easy", 2, False)],
)
def test_batched_matches_the_parallel_env(robot: str, level: str, n_agents: int, reaches: bool) -> None:
    batched, looped = _pair(4, robot=robot, level=level, n_agents=n_agents, max_steps=150, goal_radius=0.45)
    first, second = batched.reset(seed=5), looped.reset(seed=5)
    for field in fields(first):
        np.testing.assert_array_equal(getattr(first, field.name), getattr(second, field.name), err_msg=field.name)
    rng = np.random.default_rng(0)
    seen = dict.fromkeys(("bonus", "cost", "done"), 0.0)
    for _ in range(450):  # past three autoresets of every copy
        actions = _actions(looped, rng)
        one, two = batched.step(actions), looped.step(actions)
        _assert_same(one, two)
        seen["bonus"] += float(
            (one.reward > 0.2).sum()
        )  # a goal reached: its bonus of 1, shared by <= 4 agents, outweighs any progress
        seen["cost"] += float(one.cost.sum())
        seen["done"] += float(one.done.sum())
    # The comparison covered goals reached (and moved), costs and autoresets.
    assert (seen["bonus"] > 0) == reaches and seen["cost"] > 0 and seen["done"] == 4 * 3


def test_state_dict_continues_exactly_mid_episode() -> None:
    env = BatchedGoalEnv(num_envs=3, constraints=DEFAULT_CONSTRAINTS, max_steps=40, goal_radius=0.6)
    env.reset(seed=1)
    rng = np.random.default_rng(2)
    for _ in range(55):  # past an autoreset, into the middle of the next episodes
        env.step(rng.uniform(-1, 1, size=(3, 2, 2)).astype(np.float32))
    saved = env.state_dict()
    kept = copy.deepcopy(saved)
    twin = BatchedGoalEnv(num_envs=3, constraints=DEFAULT_CONSTRAINTS, max_steps=40, goal_radius=0.6)
    twin.load_state_dict(saved)
    for _ in range(40):
        actions = rng.uniform(-1, 1, size=(3, 2, 2)).astype(np.float32)
        _assert_same(env.step(actions), twin.step(actions))
    np.testing.assert_array_equal(saved["seeds"], kept["seeds"])  # a copy, untouched by the steps since
    assert all(np.array_equal(a, b) for a, b in zip(saved["history"], kept["history"]))


def test_bad_arguments_give_one_line_errors() -> None:
    with pytest.raises(ConfigError, match="one constraint"):
        BatchedGoalEnv(num_envs=2, constraints=[])
    with pytest.raises(ConfigError, match="unknown robot"):
        BatchedGoalEnv(num_envs=2, constraints=DEFAULT_CONSTRAINTS, robot="drone")
    with pytest.raises(ConfigError, match="does not have"):
        BatchedGoalEnv(num_envs=2, constraints=[{"text": "Stay off the lava.", "forbids": ["lava"]}])


def test_training_steps_goal_envs_batched_unless_told_otherwise() -> None:
    native = make_batched_env(TrainConfig(env="goal-car-hard"), DEFAULT_CONSTRAINTS, 2, pass_constraint=True)
    assert type(native) is BatchedGoalEnv and native.config.robot == "car" and native.config.level == "hard"
    assert native.max_steps == 1000
    looped = make_batched_env(
        TrainConfig(env="goal-car-hard", native_batch=False), DEFAULT_CONSTRAINTS, 2, pass_constraint=True
    )
    assert type(looped) is VectorEnv and looped.max_steps == 1000
