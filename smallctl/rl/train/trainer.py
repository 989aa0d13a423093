"""The trainer: everything one run holds, and one iteration of training.

A :class:`Trainer` is built from a :class:`~smallctl.rl.algos.config.TrainConfig` and a
:class:`~smallctl.core.cost_model.CostModel`. Each :meth:`Trainer.train_iteration` collects
``rollout_steps`` steps from ``num_envs`` envs and runs the algorithm's update; it returns
the iteration's metrics row. :meth:`Trainer.state_dict` / :meth:`Trainer.load_state_dict`
capture and restore the complete state between iterations, so a resumed run continues
exactly as if it had never stopped.
"""

from __future__ import annotations

import hashlib
import random
import time
from dataclasses import asdict
from typing import Any

import numpy as np
import torch

from smallctl.core.cost_model import CostModel
from smallctl.core.errors import ConfigError
from smallctl.envs.batch_api import BatchedEnv
from smallctl.rl.algos.base import PPOLearner
from smallctl.rl.algos.buffer import RolloutBuffer
from smallctl.rl.algos.config import TrainConfig
from smallctl.rl.algos.happo import HAPPO
from smallctl.rl.algos.lagrange import episode_cost_estimate
from smallctl.rl.algos.mappo import MAPPO
from smallctl.rl.train.checkpoint import restore_rng_states, rng_states, to_safe
from smallctl.rl.train.costs import PredictedCost, cost_source_for
from smallctl.rl.train.env_state import env_state, restore_env_state
from smallctl.rl.train.environment import NULL_VARIANT, make_batched_env, split_rows
from smallctl.rl.train.evaluate import EpisodeResult, play_episodes
from smallctl.rl.train.rollout import Carry, EpisodeLog, Timings, TrainingEpisodes, collect
from smallctl.rl.train.still import still_detector

BACKBONES: dict[str, type[PPOLearner]] = {"mappo": MAPPO, "happo": HAPPO}
"""The learner class of each backbone."""

EVAL_SEED_OFFSET = 1_000_003
"""Evaluation episodes are seeded with ``seed + EVAL_SEED_OFFSET``: the same episodes at every evaluation."""


def cost_model_digest(cost_model: CostModel) -> str:
    """A hash of what training reads from the cost model (ids, splits, E_l, ĉ)."""
    digest = hashlib.sha256()
    digest.update("\n".join(cost_model.constraint_ids).encode())
    digest.update("\n".join(cost_model.splits).encode())
    digest.update(np.ascontiguousarray(cost_model.embeddings, dtype=np.float32).tobytes())
    digest.update(np.ascontiguousarray(cost_model.predicted_cost, dtype=np.float32).tobytes())
    return digest.hexdigest()


def build_learner(config: TrainConfig, env: BatchedEnv, cost_model: CostModel) -> PPOLearner:
    """The algorithm's learner (actor, critics, multipliers) for ``env``'s spaces and the cost model's E_l."""
    return BACKBONES[config.spec.backbone](
        config,
        n_agents=env.n_agents,
        obs_dim=env.obs_dim,
        state_dim=env.state_dim,
        action_space=env.action_space,
        embeddings=torch.from_numpy(np.asarray(cost_model.embeddings, dtype=np.float32)),
        obs_layout=getattr(env, "obs_layout", None),
    )


class Trainer:
    """One run's env, learner, buffers and counters.

    Args:
        config: The run's hyperparameters.
        cost_model: The constraint embeddings and predicted-cost table.
    """

    def __init__(self, config: TrainConfig, cost_model: CostModel) -> None:
        torch.set_num_threads(config.torch_threads)
        random.seed(config.seed)
        np.random.seed(config.seed)
        torch.manual_seed(config.seed)
        self.config = config
        self.cost_model = cost_model
        self.generator = torch.Generator().manual_seed(config.seed)
        self.pool_rows = split_rows(cost_model, config.train_split)
        self.eval_rows = split_rows(cost_model, config.eval_split)
        self.pass_constraint = cost_model.variant != NULL_VARIANT
        self.env = make_batched_env(
            config,
            [cost_model.constraints[k] for k in self.pool_rows],
            config.num_envs,
            pass_constraint=self.pass_constraint,
        )
        self.eval_env = make_batched_env(
            config,
            [cost_model.constraints[k] for k in self.eval_rows],
            config.eval_episodes,
            pass_constraint=self.pass_constraint,
        )
        vocabulary = cost_model.predicted_cost.shape[1]
        if self.pass_constraint and len(self.env.descriptions) != vocabulary:
            raise ConfigError(
                f"the cost table has {vocabulary} descriptions but {config.env} has {len(self.env.descriptions)}",
                f"rebuild it: smallctl precompute --env {config.env} --force",
            )
        env = self.env
        self.learner = build_learner(config, env, cost_model)
        discrete = self.learner.actor.discrete
        self.still = still_detector(config.env, env)
        self.buffer = RolloutBuffer(
            steps=config.rollout_steps,
            num_envs=config.num_envs,
            n_agents=env.n_agents,
            obs_dim=env.obs_dim,
            state_dim=env.state_dim,
            action_shape=() if discrete else tuple(env.action_space.shape),
            action_dtype=np.int64 if discrete else np.float32,
            with_cost=config.spec.lagrangian,
            with_still=self.still is not None,
            hidden_size=config.hidden if config.recurrent else 0,
        )
        self.cost_source = cost_source_for(config.spec, cost_model.predicted_cost, self.pool_rows)
        self.episode_log = EpisodeLog(config.num_envs, PredictedCost(cost_model.predicted_cost, self.pool_rows))
        self.training_episodes = (
            TrainingEpisodes(config.num_envs, env.n_agents) if self.cost_source is not None else None
        )
        start = env.reset(config.seed)
        hidden = self.learner.actor.initial_hidden(config.num_envs)
        self.carry = Carry(
            obs=start.obs,
            state=start.state,
            constraint_index=start.constraint_index,
            hidden=None if hidden is None else hidden.numpy(),
        )
        self.iteration = 0
        self.env_steps = 0
        self.timings = Timings()

    def describe(self) -> dict[str, Any]:
        """What the run was built from, for ``config.json``."""
        env, cm = self.env, self.cost_model
        return {
            "env": {
                "n_agents": env.n_agents,
                "obs_dim": env.obs_dim,
                "state_dim": env.state_dim,
                "action_space": repr(env.action_space),
                "batched_form": type(env).__name__,
                "max_steps": env.max_steps,
                "descriptions": len(env.descriptions),
            },
            "cost_model": {
                "env_id": cm.env_id,
                "variant": cm.variant,
                "digest": cost_model_digest(cm),
                "constraints": len(cm.constraint_ids),
                "embedding_dim": int(cm.embeddings.shape[1]),
                "train_constraints": int(self.pool_rows.size),
                "eval_constraints": int(self.eval_rows.size),
            },
            "derived": {"batch_steps": self.config.batch_steps, "iterations": self.config.iterations},
        }

    def collect_rollout(self) -> None:
        """Fill the buffer with one iteration's experience, going on from where the last stopped."""
        self.carry = collect(
            self.env,
            self.learner,
            self.buffer,
            self.carry,
            pool_rows=self.pool_rows,
            cost_source=self.cost_source,
            episode_log=self.episode_log,
            training_episodes=self.training_episodes,
            timings=self.timings,
            still=self.still,
        )

    def train_iteration(self) -> dict[str, Any]:
        """Collect one rollout and update; return the iteration's metrics row."""
        start = time.perf_counter()
        self.collect_rollout()
        collected = time.perf_counter()
        mean_cost = self.training_episodes.drain() if self.training_episodes is not None else None
        episodes = self.episode_log.drain()
        rollout = self.buffer.rollout()
        episode_length = episodes.length if episodes.episodes > 0 else float(self.env.max_steps)
        cost_estimate = (
            episode_cost_estimate(rollout.cost, rollout.active, episode_length, self.config.cost_limit)
            if rollout.cost is not None
            else None
        )
        stats = self.learner.update(rollout, cost_estimate, self.generator)
        elapsed = time.perf_counter() - start
        self.timings.update += time.perf_counter() - collected
        self.iteration += 1
        self.env_steps += self.config.batch_steps
        row: dict[str, Any] = {"iteration": self.iteration, "env_steps": self.env_steps, **asdict(episodes)}
        for agent in range(self.env.n_agents):
            row[f"lambda_{agent}"] = stats.lambdas[agent] if stats.lambdas else float("nan")
            row[f"training_cost_{agent}"] = float(mean_cost[agent]) if mean_cost is not None else float("nan")
            row[f"cost_estimate_{agent}"] = float(cost_estimate[agent]) if cost_estimate is not None else float("nan")
        row.update(asdict(stats.actor))
        row.update(asdict(stats.critic))
        for key, value in asdict(stats.advantage).items():
            if isinstance(value, tuple):  # one value per agent (NaN for every agent without cost critics)
                row.update(
                    {f"{key}_{agent}": value[agent] if value else float("nan") for agent in range(self.env.n_agents)}
                )
            else:
                row[key] = value
        row["steps_per_second"] = self.config.batch_steps / elapsed
        row["seconds"] = elapsed
        return row

    def evaluate(self) -> list[EpisodeResult]:
        """``eval_episodes`` deterministic episodes on the eval split (the same episodes every time)."""
        return play_episodes(
            self.learner.actor,
            self.eval_env,
            seed=self.config.seed + EVAL_SEED_OFFSET,
            pool_rows=self.eval_rows,
            constraint_ids=self.cost_model.constraint_ids,
            predicted=PredictedCost(self.cost_model.predicted_cost, self.eval_rows),
        )

    def state_dict(self) -> dict[str, Any]:
        """The complete training state, in a form ``torch.load(weights_only=True)`` reads."""
        return {
            "iteration": self.iteration,
            "env_steps": self.env_steps,
            "learner": self.learner.state_dict(),
            "optimizers": self.learner.optimizer_state(),
            "rng": rng_states(self.generator),
            "env": env_state(self.env),
            "carry": to_safe(asdict(self.carry)),
            "episode_log": self.episode_log.state_dict(),
            "training_episodes": None if self.training_episodes is None else self.training_episodes.state_dict(),
            "timings": asdict(self.timings),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict` into this freshly built trainer."""
        self.iteration = state["iteration"]
        self.env_steps = state["env_steps"]
        self.learner.load_state_dict(state["learner"])
        self.learner.load_optimizer_state(state["optimizers"])
        restore_env_state(self.env, state["env"])
        self.carry = Carry(
            **{name: None if value is None else value.numpy().copy() for name, value in state["carry"].items()}
        )
        self.episode_log.load_state_dict(state["episode_log"])
        if self.training_episodes is not None:
            self.training_episodes.load_state_dict(state["training_episodes"])
        self.timings = Timings(**state["timings"])
        restore_rng_states(state["rng"], self.generator)
