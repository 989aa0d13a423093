"""smallctl's environments, all PettingZoo ``ParallelEnv``\\ s made by id.

>>> from smallctl.envs import make
>>> env = make("grid-onepath", n_agents=2, render_mode="rgb_array")
"""

from smallctl.envs.registry import EnvSpec, env_spec, make, register, registered_envs

__all__ = ["EnvSpec", "env_spec", "make", "register", "registered_envs"]

# Registrations live beside each env family so this file stays a plain index.
from smallctl.envs import catalogue as _catalogue  # noqa: E402,F401
