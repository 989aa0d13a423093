"""The cost model a run trains with: the language chain's tables for a registered env (built on
the fly if missing), the null cost model for a ``module:factory`` env.

Algorithms that never read ĉ (mappo, happo and the ground-truth Lagrangian forms) load only the
constraint embeddings E_l, so they never wait for the verifier.
"""

from __future__ import annotations

from rich.console import Console

from smallctl.core.cost_model import CostModel, read_cost_model
from smallctl.core.errors import ConfigError
from smallctl.core.workspace import Workspace
from smallctl.envs.registry import env_spec
from smallctl.language.pipeline import load_cost_model
from smallctl.rl.algos.config import TrainConfig
from smallctl.rl.train.environment import is_import_path, null_cost_model


def resolve_cost_model(
    config: TrainConfig, workspace: Workspace, console: Console | None = None, *, build: bool = True
) -> CostModel:
    """The cost model ``config`` trains with (see the module docstring). With ``build=False``
    a missing artifact is an ArtifactError instead of being built."""
    if is_import_path(config.env):
        if config.spec.reads_cost_table:
            raise ConfigError(
                f"{config.algo} learns from a language cost table, which {config.env} has none of",
                "train a smallctl env, or use mappo, happo, mappo-lag or happo-lag",
            )
        return null_cost_model(config.env)
    env_spec(config.env)
    with_costs = config.spec.reads_cost_table
    if not build:
        return read_cost_model(workspace, config.env, config.cost_variant, with_costs=with_costs)
    return load_cost_model(workspace, config.env, config.cost_variant, with_costs=with_costs, console=console)
