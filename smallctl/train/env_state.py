"""Saving and restoring a batched env's mid-episode state, for checkpoints that resume exactly.

An env that has ``state_dict()`` / ``load_state_dict()`` (like
:class:`~smallctl.envs.vector.VectorEnv`) is asked for its state. Otherwise the env is taken
to keep its episode state in numpy arrays, RNGs and scalars, as the numpy-batched envs do
(``smallctl.envs.grid.batched``): those attributes are copied. Arrays are restored *in
place* where they can be, so arrays that are views of one another stay views of one
another. Attributes of other types (layout sources, constraint pools, ...) must not change
after construction; the resume tests check that a resumed run matches an uninterrupted one.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

_SCALARS = (bool, int, float, str)


def env_state(env: Any) -> dict[str, Any]:
    """The state of ``env`` as tensors and plain Python values (``torch.load(weights_only=True)``-safe)."""
    if hasattr(env, "state_dict"):
        return {"kind": "state_dict", "state": env.state_dict()}
    arrays, generators, scalars = {}, {}, {}
    for name, value in vars(env).items():
        if isinstance(value, np.ndarray):
            arrays[name] = torch.from_numpy(value.copy())
        elif isinstance(value, np.random.Generator):
            generators[name] = value.bit_generator.state
        elif isinstance(value, _SCALARS) or value is None:
            scalars[name] = value
    return {"kind": "attributes", "arrays": arrays, "generators": generators, "scalars": scalars}


def restore_env_state(env: Any, state: dict[str, Any]) -> None:
    """Put ``env`` back into the state :func:`env_state` returned."""
    if state["kind"] == "state_dict":
        env.load_state_dict(state["state"])
        return
    for name, value in state["arrays"].items():
        saved, current = value.numpy(), getattr(env, name, None)
        if isinstance(current, np.ndarray) and current.shape == saved.shape and current.dtype == saved.dtype:
            if current.flags.writeable:
                np.copyto(current, saved)
        else:
            setattr(env, name, saved.copy())
    for name, saved in state["generators"].items():
        generator = np.random.default_rng()
        generator.bit_generator.state = saved
        setattr(env, name, generator)
    for name, value in state["scalars"].items():
        setattr(env, name, value)
