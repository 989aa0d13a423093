"""Expanding a :class:`~smallctl.lab.sweep.spec.SweepSpec` into runs, each with a deterministic key.

A run's key reads as ``<env>__<algo>__<variant>__n<agents>__s<seed>__<digest>``, where the
digest is the first 10 hex digits of the SHA-256 of the run's whole resolved training config
(every TrainConfig field, defaults included) except the fields that only change how a run is
executed (:data:`EXECUTION_FIELDS`). So the same config always gets the same key, on every
machine and in every process, and any change that could change a result (a new budget, an
override, a changed default) gets a new key and a new run.

Runs are ordered seed first: every (env, agents, variant, algo) line gets its seed 0 before
any gets its seed 1, so a sweep stopped halfway already has one curve of each line.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

from smallctl.core.errors import ConfigError
from smallctl.core.hashing import stable_hash
from smallctl.lab.sweep.spec import SweepSpec
from smallctl.rl.algos.config import TrainConfig

EXECUTION_FIELDS: tuple[str, ...] = ("torch_threads", "checkpoint_interval", "keep_checkpoints")
"""TrainConfig fields left out of a run's key: they change how a run executes, not what it learns."""


@dataclass(frozen=True)
class PlannedRun:
    """One run of a sweep.

    Attributes:
        key: The run's deterministic key; also the name of its run folder.
        env: Env id.
        algo: Algorithm.
        variant: Cost-table variant.
        n_agents: Agent count.
        seed: Seed.
        config: The run's resolved training config.
    """

    key: str
    env: str
    algo: str
    variant: str
    n_agents: int
    seed: int
    config: TrainConfig

    @property
    def label(self) -> str:
        """A short human-readable name: the key without its digest."""
        return self.key.rsplit("__", 1)[0]


def run_key(config: TrainConfig) -> str:
    """The deterministic key of a run of ``config`` (see the module docstring)."""
    values = {k: v for k, v in config.as_dict().items() if k not in EXECUTION_FIELDS}
    env = re.sub(r"[^A-Za-z0-9_.-]+", "-", config.env)
    return (
        f"{env}__{config.algo}__{config.cost_variant}__n{config.n_agents}__s{config.seed}__{stable_hash(values)[:10]}"
    )


def plan_runs(spec: SweepSpec) -> list[PlannedRun]:
    """Every run of ``spec``'s grid, seed-major (see the module docstring)."""
    axes = spec.axes
    runs: list[PlannedRun] = []
    for seed in axes.seeds:
        for env in axes.envs:
            if seed not in spec.seeds_for(env):
                continue
            for n_agents in axes.n_agents:
                for variant in axes.variants:
                    for algo in spec.algos_for(env):
                        values: dict[str, Any] = {
                            **spec.train_for(env),
                            "env": env,
                            "algo": algo,
                            "seed": seed,
                            "cost_variant": variant,
                            "n_agents": n_agents,
                            "steps": spec.steps_for(env),
                        }
                        try:
                            config = TrainConfig(**values)
                        except ConfigError as error:
                            raise ConfigError(f"{spec.source}: {error.message}", error.hint) from None
                        runs.append(PlannedRun(run_key(config), env, algo, variant, n_agents, seed, config))
    return runs
