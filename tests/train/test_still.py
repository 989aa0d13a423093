"""Which agents stood still: turns and steps into walls do, steps forward and finding the ball do not."""

import numpy as np

from smallctl.envs.grid.batched import BatchedGridEnv
from smallctl.envs.grid.env import GridEnv
from smallctl.envs.grid.layouts import Layout
from smallctl.rl.train.still import grid_still_detector, still_detector

# Both agents face east; agent 0 has its ball two cells east, agent 1 a wall right in front.
LAYOUT = Layout.from_strings(
    [
        "######",
        "#0.a.#",
        "#..b1#",
        "######",
    ]
)


def test_turns_and_bumps_stand_still_and_steps_move():
    env = BatchedGridEnv(num_envs=1, constraints=[{"text": "", "forbids": [], "collisions": False}], layout=LAYOUT)
    still = grid_still_detector(env.state_dim, env.n_agents)
    before = env.reset(0).state
    step = env.step(np.array([[2, 2]]))  # agent 0 steps east; agent 1 walks into the wall
    np.testing.assert_array_equal(still(before, step.final_state), [[False, True]])
    before = step.state
    step = env.step(np.array([[0, 1]]))  # both turn on the spot
    np.testing.assert_array_equal(still(before, step.final_state), [[True, True]])
    before = step.state
    step = env.step(np.array([[1, 2]]))  # agent 0 turns back east; agent 1, now facing south, bumps the wall again
    before = step.state
    step = env.step(np.array([[2, 0]]))  # agent 0 steps onto its ball and leaves the world: a move
    assert step.terminated[0, 0]
    assert not still(before, step.final_state)[0, 0]


def test_the_parallel_env_state_has_the_same_layout():
    env = GridEnv(layout=LAYOUT)
    env.reset(seed=0)
    before = env.state()[None]
    env.step({"agent_0": 2, "agent_1": 2})
    np.testing.assert_array_equal(grid_still_detector(before.shape[1], 2)(before, env.state()[None]), [[False, True]])


def test_only_grid_envs_have_a_detector(shortcut_env):
    env = BatchedGridEnv(num_envs=2, constraints=[{"text": "", "forbids": [], "collisions": False}], layout=LAYOUT)
    assert still_detector(shortcut_env, env) is not None
    assert still_detector("mpe2.simple_spread_v4:parallel_env", env) is None
