"""What one batched env step adds to each env's episode sums, for training logs and evaluation."""

from __future__ import annotations

import numpy as np

from smallctl.envs.batch_api import GROUND_TRUTH_COSTS, BatchStep
from smallctl.rl.train.costs import PredictedCost

EPISODE_SUMS: tuple[str, ...] = ("reward", *GROUND_TRUTH_COSTS, "cost_predicted", "length", "violations")
"""The names of the per-episode sums, in the order :func:`step_increments` returns them."""


def step_increments(step: BatchStep, predicted: PredictedCost) -> dict[str, np.ndarray]:
    """[B] what ``step`` adds to each env's episode sums, keyed by :data:`EPISODE_SUMS`.

    ``reward`` is the team reward; each ground-truth cost and ``cost_predicted`` (ĉ of the
    active agents) are summed over agents; ``length`` is 1; ``violations`` is True where
    any agent has a positive ground-truth cost.
    """
    return {
        "reward": step.reward,
        **{name: getattr(step, name).sum(1) for name in GROUND_TRUTH_COSTS},
        "cost_predicted": predicted.lookup(step.constraint_index, step.description_id, step.active).sum(1),
        "length": np.ones(len(step.reward)),
        "violations": (step.cost > 0).any(1),
    }
