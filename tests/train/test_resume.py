"""Determinism and exact resume: 2k steps in one go == 1k + resume to 2k; same seed, same curve."""

import math

import pytest
import torch

from smallctl.core.workspace import Workspace
from smallctl.rl.algos.config import TrainConfig
from smallctl.rl.train.checkpoint import load_checkpoint
from smallctl.rl.train.run import METRICS_FILE, RunFolder
from smallctl.runs.train import resume_training, start_training

TIMING = {"steps_per_second", "seconds"}


def _curve(run):
    rows = RunFolder(run).read_rows(METRICS_FILE)
    return [{k: v for k, v in row.items() if k not in TIMING} for row in rows]


def _same(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert x.keys() == y.keys()
        for key in x:
            assert x[key] == y[key] or (isinstance(x[key], float) and math.isnan(x[key]) and math.isnan(y[key])), key


CONTINUOUS_SPREAD = "mpe2.simple_spread_v4:parallel_env"


@pytest.mark.parametrize(
    "env,algo,native,recurrent",
    [
        ("grid-onepath", "small-happo", True, False),  # the numpy-batched grid, restored from its arrays
        ("grid-onepath", "mappo-lag", False, False),  # N copies of the ParallelEnv, restored by replay
        (CONTINUOUS_SPREAD, "happo-lag", True, False),  # Box actions, a plain PettingZoo env, no cost table
        (
            "test-grid-shortcut",
            "mappo-lag",
            True,
            True,
        ),  # a GRU actor, its hidden states carried; 40-step episodes end mid-chunk
    ],
)
def test_resume_continues_exactly_and_runs_are_deterministic(tmp_path, cost_model_for, env, algo, native, recurrent):
    workspace = Workspace(tmp_path)
    continuous = env == CONTINUOUS_SPREAD
    model = None if continuous else cost_model_for(env)
    config = TrainConfig(
        env=env,
        algo=algo,
        seed=3,
        steps=2000,
        num_envs=5,
        rollout_steps=100,
        minibatch_size=128,
        actor_lr=1e-3,
        native_batch=native,
        torch_threads=1,
        recurrent=recurrent,
        chunk_length=7,
        env_kwargs={"N": 2, "max_cycles": 25, "continuous_actions": True} if continuous else {},
    )
    straight = start_training(config, workspace, cost_model=model)
    again = start_training(config, workspace, cost_model=model)
    half = start_training(TrainConfig(**{**config.as_dict(), "steps": 1000}), workspace, cost_model=model)
    assert half.iterations == 2
    resumed = resume_training(half.run, workspace, steps=2000, cost_model=model)
    assert resumed.iterations == straight.iterations == 4

    _same(_curve(straight.run), _curve(again.run))
    _same(_curve(straight.run), _curve(resumed.run))
    assert _curve(straight.run)[-1]["episodes"] > 0
    a, b = load_checkpoint(straight.checkpoint)["learner"], load_checkpoint(resumed.checkpoint)["learner"]
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    assert any(k.startswith("critics.cost") for k in a) and "lambdas" in a
    if continuous:
        assert any("log_std" in k for k in a)
    if recurrent:
        assert any(".gru." in k for k in a)
