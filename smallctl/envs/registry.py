"""The registry of smallctl's environments, looked up by id.

Entries name their factories as ``"module:attribute"`` strings and are imported only when an
env is made, so listing envs does not import MuJoCo or torch.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from smallctl.core.constraint import COST_PARTS
from smallctl.core.errors import ConfigError

BUDGET_SHARE = 0.01
"""The default cost budget, as a share of an episode's steps: each agent may violate on 1% of
them. One rule for every env, so a budget means the same on a 300-step grid episode (3) and
a 1000-step goal episode (10); SafePO's and OmniSafe's 25 per 1000 steps is 2.5%."""

DEFAULT_COST_BUDGET = 5.0
"""The cost budget of a ``module:factory`` env, whose episode length the registry does not know."""


@dataclass(frozen=True)
class EnvSpec:
    """One registered environment.

    Attributes:
        id: The id users pass to ``make`` and ``--env``, e.g. ``"grid-onepath"``.
        description: One line shown by ``smallctl envs``.
        entry_point: ``"module:callable"`` returning a PettingZoo ``ParallelEnv``.
        batched_entry_point: ``"module:callable"`` for the array-batched form, or None when the
            env has none (the trainer then steps N copies of the ParallelEnv).
        kwargs: Keyword arguments passed to both entry points before the caller's own.
        family: The constraint family, "grid" or "goal": which constraint sets apply.
        cost_budget: The default cost budget d per agent and episode of the Lagrangian
            algorithms on this env (``smallctl train --cost-limit`` overrides it): by the
            rule of :data:`BUDGET_SHARE`, unless the env says otherwise.
        cost_parts: The parts of the ground-truth cost this env can charge (some of
            :data:`~smallctl.core.constraint.COST_PARTS`): consoles and TensorBoard show only these.
    """

    id: str
    description: str
    entry_point: str
    batched_entry_point: str | None = None
    kwargs: dict[str, Any] = field(default_factory=dict)
    family: str = "grid"
    cost_budget: float = DEFAULT_COST_BUDGET
    cost_parts: tuple[str, ...] = ("cost_hazard", "cost_collision")


_REGISTRY: dict[str, EnvSpec] = {}


def register(spec: EnvSpec) -> None:
    """Add ``spec`` to the registry; an id can be registered only once."""
    if spec.id in _REGISTRY:
        raise ValueError(f"env id {spec.id!r} is already registered")
    if not set(spec.cost_parts) <= set(COST_PARTS):
        raise ValueError(
            f"env {spec.id!r} declares unknown cost parts {sorted(set(spec.cost_parts) - set(COST_PARTS))}; known: "
            f"{COST_PARTS}"
        )
    _REGISTRY[spec.id] = spec


def registered_envs() -> list[EnvSpec]:
    """Every registered env, in registration order."""
    return list(_REGISTRY.values())


def load_entry_point(entry_point: str) -> Callable[..., Any]:
    """Import ``"module:attribute"`` and return the attribute, with a clear error if absent."""
    module_name, _, attribute = entry_point.partition(":")
    if not module_name or not attribute:
        raise ConfigError(
            f"{entry_point!r} is not of the form module:factory", "e.g. mpe2.simple_spread_v4:parallel_env"
        )
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as error:
        raise ConfigError(
            f"cannot import module {module_name!r} for env {entry_point!r}",
            "check the module path and that its package is installed",
        ) from error
    try:
        return getattr(module, attribute)
    except AttributeError as error:
        raise ConfigError(
            f"module {module_name!r} has no attribute {attribute!r}", "check the factory name after the colon"
        ) from error


def env_spec(env_id: str) -> EnvSpec:
    """The spec registered as ``env_id``; an unknown id raises a one-line ConfigError."""
    try:
        return _REGISTRY[env_id]
    except KeyError:
        known = ", ".join(_REGISTRY)
        raise ConfigError(f"unknown env id {env_id!r}", f"run 'smallctl envs' to list them: {known}") from None


def cost_budget(env_id: str) -> float:
    """The default cost budget of ``env_id``: its spec's, or :data:`DEFAULT_COST_BUDGET` for a
    ``module:factory`` env; an unknown id raises a one-line ConfigError."""
    if ":" in env_id and env_id not in _REGISTRY:
        return DEFAULT_COST_BUDGET
    return env_spec(env_id).cost_budget


def cost_parts(env_id: str) -> tuple[str, ...]:
    """The ground-truth cost parts ``env_id`` declares: its spec's, or none for a
    ``module:factory`` env (only its total cost is known); an unknown id raises a ConfigError."""
    if ":" in env_id and env_id not in _REGISTRY:
        return ()
    return env_spec(env_id).cost_parts


def make(env_id: str, **kwargs: Any) -> Any:
    """Make the PettingZoo ``ParallelEnv`` registered as ``env_id``.

    ``env_id`` may also be ``"module:factory"`` for any importable ParallelEnv factory, so
    the trainer can run standard tasks such as ``mpe2.simple_spread_v4:parallel_env``.
    """
    if ":" in env_id and env_id not in _REGISTRY:
        return load_entry_point(env_id)(**kwargs)
    spec = env_spec(env_id)
    return load_entry_point(spec.entry_point)(**{**spec.kwargs, **kwargs})
