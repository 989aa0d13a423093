"""The batched env and the cost model a run trains with.

Registered envs (``grid-onepath`` ...) use their native array-batched form when the registry
names one (``batched_entry_point``), else N copies of the ParallelEnv; ``module:factory``
envs always get N copies (:class:`~smallctl.envs.vector.VectorEnv`).

The cost model gives the constraint embeddings E_l every algorithm is conditioned on and
the predicted costs SMALL learns from. Registered envs read the language stages' artifacts
(built on the fly if missing): only the embeddings for algorithms that never read ĉ, so
mappo, happo and the ground-truth Lagrangian forms never wait for the verifier. ``module:factory`` envs carry no constraints: they get
:func:`null_cost_model`, one empty constraint per split with a zero-width embedding, so the
baselines and the ground-truth Lagrangian forms run on them unchanged.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from rich.console import Console

from smallctl.algos.config import TrainConfig
from smallctl.constraint import Constraint
from smallctl.cost_model import CostModel, read_cost_model
from smallctl.envs.batch_api import BatchedEnv
from smallctl.envs.registry import env_spec, load_entry_point, make
from smallctl.envs.vector import VectorEnv
from smallctl.errors import ConfigError
from smallctl.workspace import Workspace

NULL_VARIANT = "none"
"""The variant name of :func:`null_cost_model`."""


def is_import_path(env_id: str) -> bool:
    """Whether ``env_id`` names a ``module:factory`` rather than a registered env."""
    return ":" in env_id


def null_cost_model(env_id: str) -> CostModel:
    """A cost model for envs without language constraints: E_l of width 0, ĉ = 0."""
    return CostModel(
        env_id=env_id, variant=NULL_VARIANT, constraint_ids=("none-train", "none-test"), splits=("train", "test"),
        constraints=(Constraint(""), Constraint("")), embeddings=np.zeros((2, 0), np.float32),
        predicted_cost=np.zeros((2, 1), np.float32), descriptions=("",),
    )


def resolve_cost_model(config: TrainConfig, workspace: Workspace, console: Console | None = None, *, build: bool = True) -> CostModel:
    """The cost model ``config`` trains with (see the module docstring). With ``build=False``
    a missing artifact is an ArtifactError instead of being built."""
    if is_import_path(config.env):
        if config.spec.reads_cost_table:
            raise ConfigError(f"{config.algo} learns from a language cost table, which {config.env} has none of",
                              "train a smallctl env, or use mappo, happo, mappo-lag or happo-lag")
        return null_cost_model(config.env)
    from smallctl.pipeline import load_cost_model

    env_spec(config.env)
    with_costs = config.spec.reads_cost_table
    if not build:
        return read_cost_model(workspace, config.env, config.cost_variant, with_costs=with_costs)
    return load_cost_model(workspace, config.env, config.cost_variant, with_costs=with_costs, console=console)


def split_rows(cost_model: CostModel, split: str) -> np.ndarray:
    """The table rows of ``split``'s constraints; a ConfigError if there are none."""
    rows = cost_model.rows(split)
    if rows.size == 0:
        present = ", ".join(sorted(set(cost_model.splits)))
        raise ConfigError(f"the {cost_model.env_id}/{cost_model.variant} cost table has no {split!r} constraints",
                          f"pick a split it has: {present}")
    return rows


def make_batched_env(config: TrainConfig, constraints: Sequence[Constraint], num_envs: int, *, pass_constraint: bool) -> BatchedEnv:
    """``num_envs`` copies of ``config.env`` with the constraint pool ``constraints``."""
    extra: dict[str, Any] = dict(config.env_kwargs)
    if is_import_path(config.env):
        factory = load_entry_point(config.env)
        return VectorEnv(lambda: factory(**extra), num_envs=num_envs, constraints=constraints, pass_constraint=pass_constraint)
    spec = env_spec(config.env)
    kwargs = {**spec.kwargs, "n_agents": config.n_agents, **extra}
    if spec.batched_entry_point is not None and config.native_batch:
        return load_entry_point(spec.batched_entry_point)(num_envs=num_envs, constraints=list(constraints), **kwargs)
    return VectorEnv(lambda: make(config.env, n_agents=config.n_agents, **extra), num_envs=num_envs, constraints=constraints,
                     pass_constraint=pass_constraint)
