"""Which cost an algorithm learns from, chosen once from its name.

The rollout stores, as the training cost, exactly what the run's :class:`CostSource`
returns, and nothing else of the env's costs:

* the oracle baselines (``mappo-lag``, ``happo-lag``) get :class:`GroundTruthCost`: the
  env's total ground-truth cost ``cost`` (hazards, vases and collisions, as the episode's
  constraint forbids them);
* SMALL (``small-mappo``, ``small-happo``) gets :class:`PredictedCost`: ĉ looked up in the
  language cost table by (the episode's constraint, the agent's description id). It never
  reads the env's cost fields, so the ground truth cannot reach SMALL's learning; the
  ground-truth costs are only logged (:class:`~smallctl.rl.train.rollout.EpisodeLog`);
* ``mappo`` and ``happo`` learn no cost (no source).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from smallctl.envs.batch_api import BatchStep
from smallctl.rl.algos.config import AlgoSpec


class CostSource(Protocol):
    """Gives each agent's training cost [B, N] for one batched step."""

    def __call__(self, step: BatchStep) -> np.ndarray: ...


class GroundTruthCost:
    """The env's total ground-truth cost per agent, ``step.cost`` (oracles only)."""

    def __call__(self, step: BatchStep) -> np.ndarray:
        return step.cost


class PredictedCost:
    """ĉ[constraint row, description id] per agent, 0 for agents that did not act.

    A pure array index: no model is called during training.

    Args:
        table: float32 [K, V] predicted cost of each constraint row and description id.
        pool_rows: int64 [P] the table row of each constraint of the env's pool.
    """

    def __init__(self, table: np.ndarray, pool_rows: np.ndarray) -> None:
        self.table = np.asarray(table, dtype=np.float32)
        self.pool_rows = np.asarray(pool_rows, dtype=np.int64)

    def __call__(self, step: BatchStep) -> np.ndarray:
        return self.lookup(step.constraint_index, step.description_id, step.active)

    def lookup(self, constraint_index: np.ndarray, description_id: np.ndarray, active: np.ndarray) -> np.ndarray:
        """ĉ [B, N] for pool indices [B], description ids [B, N] and the active mask [B, N]."""
        cost = self.table[self.pool_rows[constraint_index][:, None], description_id]
        return np.where(active, cost, np.float32(0.0))


def cost_source_for(spec: AlgoSpec, table: np.ndarray, pool_rows: np.ndarray) -> CostSource | None:
    """The training cost of algorithm ``spec``: None, the ground truth, or the predicted cost."""
    if spec.cost == "ground-truth":
        return GroundTruthCost()
    if spec.cost == "predicted":
        return PredictedCost(table, pool_rows)
    return None
