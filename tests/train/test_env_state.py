"""Batched envs through a weights-only checkpoint: saved mid-episode, restored, the same steps after."""

from dataclasses import fields

import numpy as np
import pytest

from smallctl.core.constraint import Constraint
from smallctl.core.errors import ConfigError
from smallctl.envs import make
from smallctl.envs.batch_api import BatchStep
from smallctl.envs.grid.batched import BatchedGridEnv
from smallctl.envs.vector import VectorEnv
from smallctl.rl.train.checkpoint import load_checkpoint, save_checkpoint
from smallctl.rl.train.env_state import env_state, restore_env_state

POOL = [
    Constraint("Never step on lava.", ("lava",), True, "a"),
    Constraint("Keep off the grass.", ("grass",), False, "b"),
]

ENVS = {
    "native grid": lambda: BatchedGridEnv(num_envs=4, constraints=POOL, layout="onepath", max_steps=30),
    "grid copies": lambda: VectorEnv(
        lambda: make("grid-onepath", max_steps=30), num_envs=4, constraints=POOL, pass_constraint=True
    ),
}


@pytest.mark.parametrize("kind", ENVS)
def test_env_state_survives_a_weights_only_checkpoint(tmp_path, kind):
    rng = np.random.default_rng(0)
    env = ENVS[kind]()
    env.reset(seed=5)
    for _ in range(47):  # one autoreset behind, mid-episode now
        env.step(rng.integers(3, size=(4, 2)))
    path = save_checkpoint(tmp_path, 1, {"env": env_state(env)}, keep=1)
    twin = ENVS[kind]()
    restore_env_state(twin, load_checkpoint(path)["env"])  # torch.load(weights_only=True)
    for _ in range(40):
        actions = rng.integers(3, size=(4, 2))
        a, b = env.step(actions), twin.step(actions)
        for field in fields(BatchStep):
            np.testing.assert_array_equal(getattr(a, field.name), getattr(b, field.name), err_msg=field.name)


def test_a_vector_env_refuses_the_state_of_another_size():
    small, large = (
        ENVS["grid copies"](),
        VectorEnv(lambda: make("grid-onepath"), num_envs=5, constraints=POOL, pass_constraint=True),
    )
    small.reset(seed=0)
    with pytest.raises(ConfigError, match="same num_envs"):
        large.load_state_dict(small.state_dict())
