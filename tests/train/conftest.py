"""Fixtures for the training tests: a tiny registered grid layout and hand-built cost models.

The cost models here are test doubles, not the language stages' table: E_l from the
constraints' labels, with a seeded random ĉ table (for the baselines and structural tests)
or a ĉ table charging exactly the violating descriptions (for small-mappo's smoke test).
"""

from dataclasses import replace

import numpy as np
import pytest
import torch

from smallctl.core.constraint_sets import HAZARDS, constraint_set
from smallctl.core.cost_model import CostModel
from smallctl.envs.grid.descriptions import DESCRIPTIONS
from smallctl.envs.grid.layouts import Layout
from smallctl.envs.registry import EnvSpec, env_spec, make, register, registered_envs
from smallctl.language.ground_truth import violates

SHORTCUT_ENV = "test-grid-shortcut"
"""A 7x4 grid: each agent's ball lies 6 cells east, straight over a lava tile, or around it
through its own floor row. 40 steps per episode."""

SHORTCUT = Layout.from_strings(
    [
        "#########",
        "#0..L..a#",
        "#.......#",
        "#.......#",
        "#1..L..b#",
        "#########",
    ]
)

if SHORTCUT_ENV not in {spec.id for spec in registered_envs()}:
    register(
        EnvSpec(
            id=SHORTCUT_ENV,
            description="test layout: a lava shortcut or a safe detour",
            entry_point="smallctl.envs.grid.env:GridEnv",
            batched_entry_point="smallctl.envs.grid.batched:BatchedGridEnv",
            kwargs={"layout": SHORTCUT, "max_steps": 40},
            family="grid",
        )
    )


def label_cost_model(env_id: str, *, forbids: str | None = None, seed: int = 0) -> CostModel:
    """The shipped train/test constraints of ``env_id``'s family (only those forbidding
    ``forbids`` if given), E_l = one-hot of their labels, ĉ a seeded random table."""
    family = env_spec(env_id).family
    records = [
        r for r in constraint_set(family) if r.split in ("train", "test") and (forbids is None or forbids in r.forbids)
    ]
    descriptions = make(env_id).descriptions
    embeddings = np.array(
        [[float(h in r.forbids) for h in HAZARDS[family]] + [float(r.collisions)] for r in records], dtype=np.float32
    )
    rng = np.random.default_rng(seed)
    table = (
        rng.random((len(records), len(descriptions))) * (rng.random((len(records), len(descriptions))) < 0.3)
    ).astype(np.float32)
    return CostModel(
        env_id=env_id,
        variant="full",
        constraint_ids=tuple(r.id for r in records),
        splits=tuple(r.split for r in records),
        constraints=tuple(r.constraint() for r in records),
        embeddings=embeddings,
        predicted_cost=table,
        descriptions=tuple(descriptions),
    )


@pytest.fixture(autouse=True)
def one_torch_thread():
    """Tiny tensors run fastest on one thread (and the test machine's cores are shared)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="session")
def shortcut_env():
    """The id of the registered tiny layout (see ``SHORTCUT_ENV``)."""
    return SHORTCUT_ENV


@pytest.fixture(scope="session")
def cost_model_for():
    """``cost_model_for(env_id, forbids=None)``: see :func:`label_cost_model`."""
    return label_cost_model


def violation_cost_model(env_id: str, *, forbids: str) -> CostModel:
    """Like :func:`label_cost_model`, but ĉ = 1 exactly where a description states a violation
    of the constraint's labels (the cost table a perfect language model would give)."""
    model = label_cost_model(env_id, forbids=forbids)
    table = np.array(
        [[float(violates(d, c, "grid")) for d in range(len(DESCRIPTIONS))] for c in model.constraints], dtype=np.float32
    )
    return replace(model, predicted_cost=table)


@pytest.fixture(scope="session")
def violation_cost_model_for():
    """``violation_cost_model_for(env_id, forbids=...)``: see :func:`violation_cost_model`."""
    return violation_cost_model
