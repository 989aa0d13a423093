"""Which episode metrics apply to a run, so that no console or log shows a cost that cannot be there.

A run's episodes always have a reward, a ground-truth cost, a violation rate and a length. Of
the cost's parts (:data:`~smallctl.core.constraint.COST_PARTS`) only those its env declares
(:attr:`~smallctl.envs.registry.EnvSpec.cost_parts`: grid has no vases, a ``module:factory``
env declares none) apply, and the predicted cost ĉ applies only to the algorithms that read it
(``small-mappo``, ``small-happo``): the others train without the cost table, so their ĉ is NaN.
The train and eval tables and the TensorBoard log (:mod:`smallctl.runs.tensorboard`) all iterate
:func:`episode_metrics`.
"""

from __future__ import annotations

from smallctl.core.constraint import COST_PARTS, cost_part_name
from smallctl.envs.registry import cost_parts
from smallctl.rl.algos.config import algo_spec

HEADERS: dict[str, str] = {
    "reward": "reward",
    "cost": "gt cost",
    **{part: f"gt {cost_part_name(part)}" for part in COST_PARTS},
    "cost_predicted": "predicted cost",
    "violation_rate": "violation rate",
    "length": "length",
}
"""The column header of each episode metric."""


def cost_metrics(env_id: str, algo: str) -> tuple[str, ...]:
    """The cost metrics of a run of ``algo`` on ``env_id``: ``cost``, the parts the env
    declares (in :data:`COST_PARTS` order), and ``cost_predicted`` if the algorithm reads ĉ."""
    declared = cost_parts(env_id)
    parts = tuple(part for part in COST_PARTS if part in declared)
    return ("cost", *parts, *(("cost_predicted",) if algo_spec(algo).reads_cost_table else ()))


def episode_metrics(env_id: str, algo: str) -> tuple[str, ...]:
    """Every episode metric of such a run, in table order: reward, its cost metrics, violation rate, length."""
    return ("reward", *cost_metrics(env_id, algo), "violation_rate", "length")


def skipped_metrics(env_id: str, algo: str) -> frozenset[str]:
    """The episode metrics a run logs that do not apply to it (a part the env lacks, or ĉ)."""
    return frozenset({*COST_PARTS, "cost_predicted"} - set(cost_metrics(env_id, algo)))


def total_cost_note(env_id: str) -> str:
    """``"gt cost = hazard + collision"`` (the env's own parts), or ``""`` with no declared parts."""
    parts = [cost_part_name(part) for part in COST_PARTS if part in cost_parts(env_id)]
    return f"gt cost = {' + '.join(parts)}" if parts else ""
