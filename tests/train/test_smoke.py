"""Short real training runs on a tiny grid: MAPPO learns; the Lagrangian forms are safer.

The layout (conftest's ``SHORTCUT_ENV``) puts each agent's ball 6 cells east, straight over a lava tile
or around it through a floor row; every constraint in the pool forbids lava.

small-mappo is tested twice. With a table charging exactly the descriptions that state a lava
violation (what a perfect language model would give), it must learn the detour from the table
alone. With the language stages' real cost table, which takes minutes to build (condense,
finetune, precompute), the same must hold: that test runs when ``SMALLCTL_COST_WORKSPACE`` names
a workspace where ``smallctl precompute --env grid-onepath`` ran, and is skipped otherwise.
"""

import os
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from smallctl.core.cost_model import read_cost_model
from smallctl.core.workspace import Workspace
from smallctl.envs.registry import env_spec, load_entry_point
from smallctl.rl.algos.config import TrainConfig
from smallctl.runs.train import start_training

COST_WORKSPACE = os.environ.get("SMALLCTL_COST_WORKSPACE")


def _config(env: str, algo: str, steps: int, entropy_coef: float) -> TrainConfig:
    """The Lagrangian runs get a budget of 0 and start with λ at its bound: on this layout any step on
    lava is a violation (the default budget, 5 per agent and episode, and the default λ_init = 0,
    suit grid-random, whose 300-step episodes cost ten times more before λ has risen)."""
    return TrainConfig(
        env=env,
        algo=algo,
        seed=0,
        steps=steps,
        num_envs=32,
        rollout_steps=40,
        minibatch_size=512,
        actor_lr=1e-3,
        critic_lr=1e-3,
        entropy_coef=entropy_coef,
        eval_interval=10**6,
        torch_threads=1,
        cost_limit=0.0,
        lambda_init=1.0,
    )


def _train(tmp_path, algo, steps, model, entropy_coef=0.01):
    """Train on the tiny layout; the Lagrangian runs get a larger entropy bonus, which keeps them
    exploring long enough to find the detour (with little exploration, an early lava penalty can
    teach them to stand still: safe, but it finds no ball)."""
    rows = []
    result = start_training(
        _config(model.env_id, algo, steps, entropy_coef),
        Workspace(tmp_path / algo),
        cost_model=model,
        on_iteration=rows.append,
    )
    return rows, result


def _tail(rows, key, n=3):
    return float(np.nanmean([row[key] for row in rows[-n:]]))


def random_policy_reward(model, episodes=64, seed=0):
    """Mean team return of uniformly random actions in the same env and constraint pool."""
    spec = env_spec(model.env_id)
    pool = [model.constraints[k] for k in model.rows("train")]
    env = load_entry_point(spec.batched_entry_point)(num_envs=episodes, constraints=pool, **spec.kwargs)
    env.reset(seed)
    rng = np.random.default_rng(seed)
    total, finished = np.zeros(episodes), np.zeros(episodes, bool)
    while not finished.all():
        step = env.step(rng.integers(3, size=(episodes, env.n_agents)))
        total += ~finished * step.reward
        finished |= step.done
    return float(total.mean())


@pytest.fixture(scope="module")
def mappo_run(tmp_path_factory, shortcut_env, cost_model_for):
    model = cost_model_for(shortcut_env, forbids="lava")
    return model, _train(tmp_path_factory.mktemp("smoke"), "mappo", 40_000, model)


def test_mappo_clearly_beats_a_random_policy(mappo_run):
    model, (rows, result) = mappo_run
    random_reward = random_policy_reward(model)
    learned = _tail(rows, "reward")
    assert learned > 3.0 * random_reward + 2.0, (learned, random_reward)
    assert result.evaluation["reward"] > 3.0 * random_reward + 2.0


def test_mappo_lag_ends_with_lower_hazard_cost_than_mappo(tmp_path, mappo_run):
    model, (mappo_rows, mappo_result) = mappo_run
    lag_rows, lag_result = _train(tmp_path, "mappo-lag", 60_000, model, entropy_coef=0.05)
    mappo_hazard, lag_hazard = _tail(mappo_rows, "cost_hazard"), _tail(lag_rows, "cost_hazard")
    assert mappo_hazard >= 1.5  # MAPPO takes the lava shortcut
    assert lag_hazard < 0.5 * mappo_hazard, (lag_hazard, mappo_hazard)
    assert lag_result.evaluation["cost_hazard"] < mappo_result.evaluation["cost_hazard"]
    assert _tail(lag_rows, "reward") > random_policy_reward(model)  # safe, and not by doing nothing


def test_small_mappo_learns_to_avoid_what_its_cost_table_charges(
    tmp_path, mappo_run, shortcut_env, violation_cost_model_for
):
    """small-mappo sees only the table: charging the lava descriptions must make it take the detour."""
    model = violation_cost_model_for(shortcut_env, forbids="lava")
    _, (mappo_rows, mappo_result) = mappo_run
    small_rows, small_result = _train(tmp_path, "small-mappo", 60_000, model, entropy_coef=0.05)
    mappo_hazard, small_hazard = _tail(mappo_rows, "cost_hazard"), _tail(small_rows, "cost_hazard")
    assert small_hazard < 0.5 * mappo_hazard, (small_hazard, mappo_hazard)
    assert small_result.evaluation["cost_hazard"] < mappo_result.evaluation["cost_hazard"]
    assert _tail(small_rows, "reward") > random_policy_reward(model)


@pytest.mark.skipif(
    not COST_WORKSPACE,
    reason="needs a real cost table: set SMALLCTL_COST_WORKSPACE to a workspace where "
    "'smallctl precompute --env grid-onepath' ran",
)
def test_small_mappo_ends_with_lower_hazard_cost_than_mappo(tmp_path, mappo_run, shortcut_env):
    real = read_cost_model(Workspace(Path(COST_WORKSPACE)), "grid-onepath", "full")
    # The tiny layout emits grid-onepath's description vocabulary, so its table rows apply as they are.
    keep = np.array([k for k, c in enumerate(real.constraints) if "lava" in c.forbids])
    model = replace(
        real,
        env_id=shortcut_env,
        constraint_ids=tuple(real.constraint_ids[k] for k in keep),
        splits=tuple(real.splits[k] for k in keep),
        constraints=tuple(real.constraints[k] for k in keep),
        embeddings=real.embeddings[keep],
        predicted_cost=real.predicted_cost[keep],
    )
    _, (mappo_rows, _) = mappo_run
    small_rows, _ = _train(tmp_path, "small-mappo", 60_000, model, entropy_coef=0.05)
    mappo_hazard, small_hazard = _tail(mappo_rows, "cost_hazard"), _tail(small_rows, "cost_hazard")
    assert small_hazard < 0.5 * mappo_hazard, (small_hazard, mappo_hazard)
