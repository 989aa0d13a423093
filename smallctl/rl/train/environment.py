"""The batched env a run trains with, and the cost model of envs without language constraints.

Registered envs (``grid-onepath`` ...) use their native array-batched form when the registry
names one (``batched_entry_point``), else N copies of the ParallelEnv; ``module:factory``
envs always get N copies (:class:`~smallctl.envs.vector.VectorEnv`).

``module:factory`` envs carry no constraints: they get :func:`null_cost_model`, one empty
constraint per split with a zero-width embedding, so the baselines and the ground-truth
Lagrangian forms run on them unchanged.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from smallctl.core.constraint import Constraint
from smallctl.core.cost_model import CostModel
from smallctl.core.errors import ConfigError
from smallctl.envs.batch_api import BatchedEnv
from smallctl.envs.registry import env_spec, load_entry_point, make
from smallctl.envs.vector import VectorEnv
from smallctl.rl.algos.config import TrainConfig

NULL_VARIANT = "none"
"""The variant name of :func:`null_cost_model`."""


def is_import_path(env_id: str) -> bool:
    """Whether ``env_id`` names a ``module:factory`` rather than a registered env."""
    return ":" in env_id


def null_cost_model(env_id: str) -> CostModel:
    """A cost model for envs without language constraints: E_l of width 0, ĉ = 0."""
    return CostModel(
        env_id=env_id,
        variant=NULL_VARIANT,
        constraint_ids=("none-train", "none-test"),
        splits=("train", "test"),
        constraints=(Constraint(""), Constraint("")),
        embeddings=np.zeros((2, 0), np.float32),
        predicted_cost=np.zeros((2, 1), np.float32),
        descriptions=("",),
    )


def split_rows(cost_model: CostModel, split: str) -> np.ndarray:
    """The table rows of ``split``'s constraints; a ConfigError if there are none."""
    rows = cost_model.rows(split)
    if rows.size == 0:
        present = ", ".join(sorted(set(cost_model.splits)))
        raise ConfigError(
            f"the {cost_model.env_id}/{cost_model.variant} cost table has no {split!r} constraints",
            f"pick a split it has: {present}",
        )
    return rows


def make_batched_env(
    config: TrainConfig, constraints: Sequence[Constraint], num_envs: int, *, pass_constraint: bool
) -> BatchedEnv:
    """``num_envs`` copies of ``config.env`` with the constraint pool ``constraints``."""
    extra: dict[str, Any] = dict(config.env_kwargs)
    if is_import_path(config.env):
        factory = load_entry_point(config.env)
        return VectorEnv(
            lambda: factory(**extra), num_envs=num_envs, constraints=constraints, pass_constraint=pass_constraint
        )
    spec = env_spec(config.env)
    kwargs = {**spec.kwargs, "n_agents": config.n_agents, **extra}
    if spec.batched_entry_point is not None and config.native_batch:
        return load_entry_point(spec.batched_entry_point)(num_envs=num_envs, constraints=list(constraints), **kwargs)
    return VectorEnv(
        lambda: make(config.env, n_agents=config.n_agents, **extra),
        num_envs=num_envs,
        constraints=constraints,
        pass_constraint=pass_constraint,
    )
