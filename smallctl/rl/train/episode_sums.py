"""What one batched env step adds to each env's episode sums, and the metrics made from them, for
training logs and evaluation."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from smallctl.envs.batch_api import GROUND_TRUTH_COSTS, BatchStep
from smallctl.rl.train.costs import PredictedCost

EPISODE_SUMS: tuple[str, ...] = ("reward", *GROUND_TRUTH_COSTS, "cost_predicted", "length", "violations")
"""The names of the per-episode sums, in the order :func:`step_increments` returns them."""


@dataclass(frozen=True)
class EpisodeMetrics:
    """An episode's metrics, or their means over several episodes.

    Attributes:
        reward: Team return.
        cost: Total ground-truth cost (the env's ``cost``), summed over steps and agents.
        cost_hazard: Its hazard part, likewise.
        cost_vase: Its vase part, likewise (0 in envs without vases).
        cost_collision: Its collision part, likewise.
        cost_predicted: Predicted cost ĉ of the active agents, likewise.
        violation_rate: Fraction of steps with a positive ground-truth cost (any agent).
        length: Steps.
    """

    reward: float
    cost: float
    cost_hazard: float
    cost_vase: float
    cost_collision: float
    cost_predicted: float
    violation_rate: float
    length: float


def metric_values(sums: Mapping[str, float], violation_rate: float) -> dict[str, float]:
    """The :class:`EpisodeMetrics` fields from values keyed by :data:`EPISODE_SUMS` (one
    episode's sums, or their means), with its ``violation_rate``."""
    return {
        "reward": sums["reward"],
        **{name: sums[name] for name in GROUND_TRUTH_COSTS},
        "cost_predicted": sums["cost_predicted"],
        "violation_rate": violation_rate,
        "length": sums["length"],
    }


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
