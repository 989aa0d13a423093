"""The hand-made policies every env can be played with: ``random`` and ``scripted``.

- ``random`` samples each live agent's action space, seeded, so the same seed plays the same
  actions. It is the floor a learner must rise above.
- ``scripted`` is the env's own ``scripted_actions`` (grid and goal envs have one: the
  shortest route the episode's constraint allows). It is the yardstick a learner aims at.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Literal

from smallctl.core.config import choices
from smallctl.core.errors import ConfigError

Policy = Literal["random", "scripted"]
POLICIES: tuple[str, ...] = choices(Policy)

JointPolicy = Callable[[], dict[str, Any]]
"""A function giving the next joint action: one action per live agent of its env."""


def joint_policy(env: Any, name: str, seed: int) -> JointPolicy:
    """The policy ``name`` playing ``env`` (a PettingZoo ParallelEnv); ``seed`` seeds ``random``.

    Raises ConfigError for an unknown name, or ``scripted`` on an env without ``scripted_actions``.
    """
    if name == "random":
        spaces = {agent: env.action_space(agent) for agent in env.possible_agents}
        for offset, space in enumerate(spaces.values()):
            space.seed(seed + offset)
        return lambda: {agent: spaces[agent].sample() for agent in env.agents}
    if name == "scripted":
        if not hasattr(env, "scripted_actions"):
            raise ConfigError(f"env {type(env).__name__} has no scripted policy", "use --policy random")
        return env.scripted_actions
    raise ConfigError(f"unknown policy {name!r}", f"choose one of: {', '.join(POLICIES)}")
