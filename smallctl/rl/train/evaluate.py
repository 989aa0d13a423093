"""Evaluation episodes (deterministic, or sampled from the policy), their summary, and rendering one
episode to a GIF."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import torch

from smallctl.core.constraint import Constraint
from smallctl.core.gif import EpisodeCaptions, gif_timing, write_gif
from smallctl.envs.batch_api import BatchedEnv
from smallctl.envs.registry import load_entry_point, make
from smallctl.rl.algos.config import TrainConfig
from smallctl.rl.algos.networks import Actor
from smallctl.rl.train.costs import PredictedCost
from smallctl.rl.train.environment import is_import_path
from smallctl.rl.train.episode_sums import EPISODE_SUMS, EpisodeMetrics, metric_values, step_increments


@dataclass(frozen=True)
class EpisodeResult(EpisodeMetrics):
    """One evaluation episode: its :class:`~smallctl.rl.train.episode_sums.EpisodeMetrics` and the
    id of its constraint.

    Attributes:
        length: Steps, a whole number.
        constraint_id: Id of the episode's constraint.
    """

    length: int
    constraint_id: str

    def as_row(self) -> dict[str, Any]:
        """The result as a flat dict (one Parquet row)."""
        return asdict(self)


METRIC_NAMES = tuple(f.name for f in fields(EpisodeResult) if f.name != "constraint_id")
"""The numeric columns of an :class:`EpisodeResult`."""


def summarize(results: Sequence[EpisodeResult]) -> dict[str, float]:
    """Mean of every numeric column over ``results`` (NaN for none)."""
    return {name: float(np.mean([getattr(r, name) for r in results])) if results else math.nan for name in METRIC_NAMES}


def play_episodes(
    actor: Actor,
    env: BatchedEnv,
    *,
    seed: int,
    pool_rows: np.ndarray,
    constraint_ids: Sequence[str],
    predicted: PredictedCost,
    sample: bool = False,
) -> list[EpisodeResult]:
    """The first episode of each of ``env``'s B copies, acting deterministically (argmax / mean),
    or, if ``sample``, drawing actions from the policy as in training (torch's generator seeded
    with ``seed`` inside a forked RNG state, so the same seed plays the same episodes).

    ``pool_rows`` maps the env's pool indices to cost-table rows; ``constraint_ids`` names the
    table's rows. A recurrent actor starts every episode from a zero hidden state. Results come
    in env order.
    """
    start = env.reset(seed)
    obs, constraint_index = start.obs, start.constraint_index
    b = env.num_envs
    first_constraint = constraint_index.copy()
    sums = {name: np.zeros(b) for name in EPISODE_SUMS}
    finished = np.zeros(b, bool)
    hidden = actor.initial_hidden(b)
    # The actor does not change during evaluation, and sampling leaves training's generator as it was.
    with actor.net.fixed(), torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        while not finished.all():
            with torch.inference_mode():
                actions, _, hidden = actor.act(
                    torch.from_numpy(obs),
                    torch.from_numpy(pool_rows[constraint_index]),
                    deterministic=not sample,
                    hidden=hidden,
                )
            step = env.step(actor.to_env(actions).numpy())
            if hidden is not None and step.done.any():
                hidden = hidden.masked_fill(torch.from_numpy(step.done)[:, None, None], 0.0)
            live = ~finished
            for name, value in step_increments(step, predicted).items():
                sums[name] += live * value
            finished |= step.done
            obs, constraint_index = step.obs, step.next_constraint_index
    return [
        EpisodeResult(
            **metric_values(
                {name: float(values[k]) for name, values in sums.items()},
                violation_rate=float(sums["violations"][k] / sums["length"][k]),
            )
            | {"length": int(sums["length"][k])},
            constraint_id=constraint_ids[pool_rows[first_constraint[k]]],
        )
        for k in range(b)
    ]


def render_episode(
    actor: Actor,
    config: TrainConfig,
    *,
    constraint: Constraint,
    row: int,
    seed: int,
    path: Path,
    pass_constraint: bool,
    predicted_row: np.ndarray | None = None,
) -> int:
    """Play one deterministic episode of the ParallelEnv with ``constraint`` and write it to ``path``
    as a captioned GIF (:mod:`smallctl.core.gif`: the constraint, each agent's ground-truth cost and,
    given ``predicted_row`` (ĉ per description id), its predicted cost so far), in real time
    at no more than :data:`~smallctl.core.gif.GIF_FPS` frames per second; return the number of steps."""
    if is_import_path(config.env):
        env = load_entry_point(config.env)(render_mode="rgb_array", **config.env_kwargs)
    else:
        env = make(config.env, n_agents=config.n_agents, render_mode="rgb_array", **config.env_kwargs)
    names = list(env.possible_agents)
    observations, _ = env.reset(seed=seed, options={"constraint": constraint} if pass_constraint else None)
    obs = np.zeros((1, len(names), actor.net.in_dim), np.float32)
    stride, fps = gif_timing(env)
    frames = [env.render()]
    episode = EpisodeCaptions(constraint.text if pass_constraint else "", names, predicted_row)
    captions = [episode.caption()]
    rows = torch.tensor([row])
    hidden = actor.initial_hidden(1)
    steps = 0
    while env.agents:
        for i, name in enumerate(names):
            if name in observations:
                obs[0, i] = np.asarray(observations[name], dtype=np.float32).ravel()
        with torch.inference_mode():
            actions, _, hidden = actor.act(torch.from_numpy(obs), rows, deterministic=True, hidden=hidden)
        chosen = actor.to_env(actions)[0].numpy()
        joint = {
            name: (int(chosen[i]) if actor.discrete else chosen[i])
            for i, name in enumerate(names)
            if name in env.agents
        }
        observations, _, _, _, infos = env.step(joint)
        episode.step(infos)
        steps += 1
        if steps % stride == 0:
            frames.append(env.render())
            captions.append(episode.caption())
    env.close()
    write_gif(path, frames, fps=fps, captions=captions)
    return steps
