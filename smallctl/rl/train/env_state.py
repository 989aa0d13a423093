"""A batched env's mid-episode state in a checkpoint, for resumes that continue exactly.

Every batched env saves and restores itself with ``state_dict()`` / ``load_state_dict()``
(see :class:`smallctl.envs.batch_api.BatchedEnv`). Here its numpy arrays become tensors, so
the checkpoint loads with ``torch.load(weights_only=True)``, and back again.
"""

from __future__ import annotations

from typing import Any

from smallctl.envs.batch_api import BatchedEnv
from smallctl.rl.train.checkpoint import from_safe, to_safe


def env_state(env: BatchedEnv) -> dict[str, Any]:
    """``env.state_dict()`` with arrays as tensors (``torch.load(weights_only=True)``-safe)."""
    return to_safe(env.state_dict())


def restore_env_state(env: BatchedEnv, state: dict[str, Any]) -> None:
    """Put ``env`` back into the state :func:`env_state` returned."""
    env.load_state_dict(from_safe(state))
