"""Run folders written by hand, with known numbers, for the report tests.

Each folder has what the trainer writes and a report reads: ``config.json`` (its ``train``
config), ``metrics.parquet`` (per-iteration training-episode means) and ``eval.parquet``
(evaluation episodes). The numbers are chosen so each test knows the right answer.
"""

import json

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from smallctl.rl.algos.config import TrainConfig


def write_run(
    folder,
    *,
    env="grid-onepath",
    algo="mappo",
    seed=0,
    variant="full",
    n_agents=2,
    reward=1.0,
    cost=0.0,
    iterations=20,
    batch=100,
    curve_slope=0.1,
    vase=None,
    max_steps=None,
    lengths=(10, 10),
    iteration_seconds=0.5,
):
    """A run whose final evaluation has mean ``reward`` and hazard cost ``cost`` (collision 0),
    and whose training curve rises linearly by ``curve_slope`` per iteration from ``reward``.

    With ``vase``, the run is in the newer format with a ``cost_vase`` part and a total ``cost``
    column (hazard + vase); without, it has only the hazard and collision parts. With
    ``max_steps``, its ``config.json`` records that step limit, as the trainer's does; each
    evaluation's two episodes last ``lengths`` steps; each training iteration took
    ``iteration_seconds``."""
    folder.mkdir(parents=True)
    config = TrainConfig(
        env=env,
        algo=algo,
        seed=seed,
        cost_variant=variant,
        n_agents=n_agents,
        steps=iterations * batch,
        num_envs=1,
        rollout_steps=batch,
    ).as_dict()
    described = {"train": config, **({"env": {"max_steps": max_steps}} if max_steps is not None else {})}
    (folder / "config.json").write_text(json.dumps(described))
    steps = np.arange(1, iterations + 1) * batch
    rewards = [
        reward + curve_slope * k if k % 3 else float("nan") for k in range(iterations)
    ]  # no episode ends every third iteration
    parts = (
        {"cost_hazard": cost, "cost_collision": 0.0}
        if vase is None
        else {"cost": cost + vase, "cost_hazard": cost, "cost_vase": vase, "cost_collision": 0.0}
    )
    pq.write_table(
        pa.table(
            {
                "iteration": list(range(1, iterations + 1)),
                "env_steps": steps.tolist(),
                "reward": rewards,
                **{k: [v] * iterations for k, v in parts.items()},
                "cost_predicted": [0.0] * iterations,
                "seconds": [iteration_seconds] * iterations,
            }
        ),
        folder / "metrics.parquet",
    )
    episodes = []
    for origin, iteration, offset in (
        ("train", iterations // 2, 100.0),
        ("train", iterations, 0.0),
        ("eval", iterations, 50.0),
    ):
        for k, spread in enumerate((-0.5, 0.5)):  # two episodes around the mean
            episodes.append(
                {
                    "origin": origin,
                    "checkpoint": "",
                    "iteration": iteration,
                    "env_steps": iteration * batch,
                    "episode": k,
                    "constraint_id": "c",
                    "reward": reward + offset + spread,
                    **parts,
                    "cost_predicted": 0.0,
                    "violation_rate": 0.1,
                    "length": lengths[k],
                }
            )
    pq.write_table(pa.Table.from_pylist(episodes), folder / "eval.parquet")
    return folder


@pytest.fixture
def make_run(tmp_path):
    """``make_run(name, **numbers)``: see :func:`write_run`; folders go under ``tmp_path/runs``."""
    return lambda name, **kw: write_run(tmp_path / "runs" / name, **kw)
