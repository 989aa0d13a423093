"""The Lagrange multiplier update of the Lagrangian algorithms (MAPPO-L, HAPPO-L, SMALL)."""

from __future__ import annotations

import numpy as np


def lagrange_update(lambdas: np.ndarray, mean_episode_cost: np.ndarray, cost_limit: float, lr: float) -> np.ndarray:
    """One projected gradient-ascent step per agent: lambda_i <- max(0, lambda_i + lr * (J_c^i - d)).

    Args:
        lambdas: [N] current multipliers.
        mean_episode_cost: [N] each agent's mean episode cost J_c^i over the episodes that
            finished in the last iteration (ground-truth or predicted, whichever the
            algorithm learns from).
        cost_limit: The budget d.
        lr: The step size alpha_lambda.

    Returns:
        [N] float64 new multipliers, never negative. Inputs are not modified.
    """
    step = lr * (np.asarray(mean_episode_cost, dtype=np.float64) - cost_limit)
    return np.maximum(0.0, np.asarray(lambdas, dtype=np.float64) + step)
