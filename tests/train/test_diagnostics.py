"""Every run logs, per iteration, what explains a Lagrangian run that stops moving."""

import math

from smallctl.core.workspace import Workspace
from smallctl.rl.algos.config import TrainConfig
from smallctl.rl.train.run import METRICS_FILE, RunFolder
from smallctl.runs.train import start_training

PER_AGENT = ("lambda", "training_cost", "cost_adv_std", "cost_adv_abs", "penalty_ratio")


def _rows(tmp_path, model, algo, **fields):
    config = TrainConfig(
        env=model.env_id,
        algo=algo,
        seed=0,
        steps=1600,
        num_envs=8,
        rollout_steps=100,
        minibatch_size=256,
        eval_interval=10**6,
        eval_episodes=2,
        torch_threads=1,
        **fields,
    )
    result = start_training(config, Workspace(tmp_path / algo), cost_model=model)
    return RunFolder(result.run).read_rows(METRICS_FILE)


def test_lagrangian_runs_log_multipliers_advantage_scales_and_still_actions(tmp_path, shortcut_env, cost_model_for):
    model = cost_model_for(shortcut_env, forbids="lava")
    rows = _rows(
        tmp_path,
        model,
        "mappo-lag",
        cost_adv_norm="standard",
        penalty_scaling=True,
        lambda_init=0.5,
        lambda_lr=0.05,
        pid_kp=0.1,
        cost_limit=0.5,
    )
    assert len(rows) == 2
    for row in rows:
        assert {f"{name}_{agent}" for name in PER_AGENT for agent in (0, 1)} <= row.keys()
        assert row["reward_adv_std"] > 0 and row["reward_adv_abs"] > 0 and row["cost_value_loss"] >= 0
        assert all(row[f"cost_adv_std_{agent}"] > 0 for agent in (0, 1))
        assert 0.0 < row["still_share"] < 1.0 and math.isfinite(row["still_gap"])
    first, second = rows
    assert first["lambda_0"] != 0.5  # the multiplier moved
    # Normalised apart, the penalty is about λ times the reward term (A_r is normalised over both agents together),
    # with the λ the advantage was built from.
    for agent in (0, 1):
        assert math.isclose(first[f"penalty_ratio_{agent}"], 0.5, rel_tol=0.05)
        assert math.isclose(second[f"penalty_ratio_{agent}"], first[f"lambda_{agent}"], rel_tol=0.05)


def test_unconstrained_runs_log_nan_for_the_multiplier_columns(tmp_path, shortcut_env, cost_model_for):
    (row, _) = _rows(tmp_path, cost_model_for(shortcut_env), "mappo")
    assert all(math.isnan(row[f"{name}_0"]) for name in PER_AGENT)
    assert row["reward_adv_std"] > 0 and 0.0 < row["still_share"] < 1.0
