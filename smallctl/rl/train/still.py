"""Which agents stood still in a step: the diagnostic of a constrained run that stops moving.

A Lagrangian run whose penalty outweighs its reward learns that the safest policy is not to
move (on LaMaSafe-Grid: to turn on the spot, or to walk into a wall). The rollout records,
per step and agent, whether the action left the agent on the cell it started from; the update
reports the share of such samples and whether the actor advantage favours them
(:class:`~smallctl.rl.algos.base.AdvantageStats`).

The agent's cell is read from the global state, whose layout the env defines; LaMaSafe-Grid's
(native batch or not) ends with one block of ``world.AGENT_STATE_FEATURES`` per agent, x and y
first, and the time. Other envs have no detector, and the share is logged as NaN.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from smallctl.envs.batch_api import BatchedEnv
from smallctl.envs.grid import world
from smallctl.envs.registry import env_spec
from smallctl.rl.train.environment import is_import_path

StillDetector = Callable[[np.ndarray, np.ndarray], np.ndarray]
"""``still(state_before [B, state_dim], state_after [B, state_dim]) -> bool [B, N]``."""


def grid_still_detector(state_dim: int, n_agents: int) -> StillDetector:
    """The detector of LaMaSafe-Grid's global state: an agent stood still when its x and y
    did not change (an agent that found its ball leaves the world, which counts as a move)."""
    start = state_dim - n_agents * world.AGENT_STATE_FEATURES - 1
    x = start + world.AGENT_STATE_FEATURES * np.arange(n_agents)
    cells = np.stack([x, x + 1], axis=1)  # [N, 2]: the columns of each agent's x and y

    def still(before: np.ndarray, after: np.ndarray) -> np.ndarray:
        return (before[:, cells] == after[:, cells]).all(axis=2)

    return still


def still_detector(env_id: str, env: BatchedEnv) -> StillDetector | None:
    """The detector for ``env`` (registered as ``env_id``), or None if its state does not tell."""
    if is_import_path(env_id) or env_spec(env_id).family != "grid":
        return None
    return grid_still_detector(env.state_dim, env.n_agents)
