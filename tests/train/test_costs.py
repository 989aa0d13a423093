"""The cost an algorithm learns from: SMALL never sees the ground truth, the oracles do."""

import math
from dataclasses import replace

import numpy as np
import pytest
import torch

from smallctl.core.workspace import Workspace
from smallctl.envs.grid.batched import BatchedGridEnv
from smallctl.rl.algos.config import TrainConfig, algo_spec
from smallctl.rl.train.checkpoint import load_checkpoint
from smallctl.rl.train.costs import GroundTruthCost, PredictedCost, cost_source_for
from smallctl.rl.train.run import METRICS_FILE, RunFolder
from smallctl.runs.train import start_training

GROUND_TRUTH_COLUMNS = {
    "cost",
    "cost_hazard",
    "cost_vase",
    "cost_collision",
    "violation_rate",
    "steps_per_second",
    "seconds",
}


def test_predicted_cost_is_a_table_lookup_masked_to_active_agents():
    table = np.arange(12, dtype=np.float32).reshape(3, 4)
    source = PredictedCost(table, pool_rows=np.array([2, 0]))
    cost = source.lookup(np.array([0, 1]), np.array([[1, 3], [0, 2]]), np.array([[True, False], [True, True]]))
    np.testing.assert_array_equal(cost, [[table[2, 1], 0.0], [table[0, 0], table[0, 2]]])


def test_cost_sources_follow_the_algorithm():
    table, rows = np.zeros((1, 1), np.float32), np.zeros(1, np.int64)
    assert cost_source_for(algo_spec("mappo"), table, rows) is None
    assert isinstance(cost_source_for(algo_spec("happo-lag"), table, rows), GroundTruthCost)
    assert isinstance(cost_source_for(algo_spec("small-happo"), table, rows), PredictedCost)


GARBAGE = {
    "cost": lambda rng, x: rng.random(x.shape).astype(np.float32) * 50,
    "cost_hazard": lambda rng, x: rng.random(x.shape).astype(np.float32) * 50,
    "cost_vase": lambda rng, x: np.full_like(x, -7.0),
    "cost_collision": lambda rng, x: np.full_like(x, np.nan),
}
"""Garbage for each ground-truth cost field of a BatchStep."""


def _poison_ground_truth(monkeypatch, fields=tuple(GARBAGE)):
    """Make the batched grid report random garbage as its ground-truth costs ``fields``."""
    original = BatchedGridEnv.step
    garbage = np.random.default_rng(123)

    def poisoned(self, actions):
        step = original(self, actions)
        return replace(step, **{name: GARBAGE[name](garbage, getattr(step, name)) for name in fields})

    monkeypatch.setattr(BatchedGridEnv, "step", poisoned)


def _train(tmp_path, algo, model, name):
    config = TrainConfig(
        env="grid-onepath",
        algo=algo,
        seed=1,
        steps=1500,
        num_envs=5,
        rollout_steps=100,
        minibatch_size=128,
        actor_lr=1e-3,
        torch_threads=1,
    )
    result = start_training(config, Workspace(tmp_path / name), cost_model=model)
    return RunFolder(result.run).read_rows(METRICS_FILE), load_checkpoint(result.checkpoint)["learner"]


@pytest.mark.parametrize("algo,blind", [("small-mappo", True), ("small-happo", True), ("mappo-lag", False)])
def test_ground_truth_is_unreachable_from_small_training(tmp_path, monkeypatch, cost_model_for, algo, blind):
    model = cost_model_for("grid-onepath")
    clean_rows, clean_params = _train(tmp_path, algo, model, "clean")
    _poison_ground_truth(monkeypatch)
    poisoned_rows, poisoned_params = _train(tmp_path, algo, model, "poisoned")

    for column in ("cost", "cost_hazard", "cost_vase"):  # the poison reached the logs
        assert any(r[column] != p[column] for r, p in zip(clean_rows, poisoned_rows)), column
    same_params = all(torch.equal(clean_params[k], poisoned_params[k]) for k in clean_params)
    if blind:  # SMALL: bit-identical training; only the ground-truth log columns differ
        assert same_params
        for clean, poisoned in zip(clean_rows, poisoned_rows):
            for key in clean.keys() - GROUND_TRUTH_COLUMNS:
                assert clean[key] == poisoned[key] or (math.isnan(clean[key]) and math.isnan(poisoned[key])), key
    else:  # the oracle learns from the ground truth, so the poison changes its training
        assert not same_params


def test_the_oracles_learn_from_the_total_ground_truth_cost_and_nothing_else(tmp_path, monkeypatch, cost_model_for):
    model = cost_model_for("grid-onepath")
    _, clean = _train(tmp_path, "mappo-lag", model, "clean")
    _poison_ground_truth(monkeypatch, ("cost_hazard", "cost_vase", "cost_collision"))
    _, components_poisoned = _train(tmp_path, "mappo-lag", model, "components")
    monkeypatch.undo()
    _poison_ground_truth(monkeypatch, ("cost",))
    _, total_poisoned = _train(tmp_path, "mappo-lag", model, "total")
    assert all(torch.equal(clean[k], components_poisoned[k]) for k in clean)  # the components are only logged
    assert not all(torch.equal(clean[k], total_poisoned[k]) for k in clean)
