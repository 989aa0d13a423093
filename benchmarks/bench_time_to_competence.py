"""Time to competence: how long MAPPO trains before it reaches 0.8x and 0.9x the scripted reference.

    python benchmarks/bench_time_to_competence.py [--envs goal-point-easy,grid-random] [--seed 0]
                                                  [--eval-every 100000] [--eval-episodes 20]
                                                  [--budget quick] [--max-steps N] [--workspace DIR]

For each env, in one process: the scripted reference's mean reward on the test constraints
(:func:`~smallctl.lab.reference.play_reference`), the raw batched env's steps per second with
random actions (the baseline), then MAPPO trained with the options of
``experiments/learners.toml``'s budget for that env (its ``train`` and ``per_env`` tables), on
training-split constraints. Every ``--eval-every`` env steps it plays ``--eval-episodes``
deterministic test episodes; the figures are the training wall-clock minutes (evaluation time
excluded) and env steps at which that evaluation first reached 0.8x and 0.9x the reference,
and the training speed as a ratio of the baseline. Training stops at 0.9x or at the budget's
steps for the env (``--max-steps`` overrides).

The cost model is the workspace's (``--workspace``, default ``./smallctl-workspace``): MAPPO
reads only its constraint embeddings, and a workspace without them builds the env's language
chain first.
"""

from __future__ import annotations

import argparse
import os
import time
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np
import torch
from rich.console import Console

from smallctl.core.workspace import Workspace
from smallctl.envs.registry import env_spec, load_entry_point
from smallctl.lab.reference import play_reference, split_constraints
from smallctl.lab.sweep.spec import load_spec
from smallctl.rl.algos.config import TrainConfig
from smallctl.rl.train.evaluate import summarize
from smallctl.rl.train.trainer import Trainer
from smallctl.runs.cost_model import resolve_cost_model

SPEC = Path(__file__).resolve().parent.parent / "experiments" / "learners.toml"
FRACTIONS = (0.8, 0.9)


@dataclass
class Competence:
    """When one fraction of the reference was first reached (None: not within the budget)."""

    fraction: float
    minutes: float | None = None
    env_steps: int | None = None


def raw_env_steps_per_second(config: TrainConfig, constraints: list, steps: int = 200) -> float:
    """The baseline: ``config``'s batched env alone, stepped with random actions drawn beforehand."""
    spec = env_spec(config.env)
    env = load_entry_point(spec.batched_entry_point)(num_envs=config.num_envs, constraints=constraints, **spec.kwargs)
    env.reset(0)
    space = env.action_space
    rng = np.random.default_rng(0)
    if hasattr(space, "n"):
        actions = rng.integers(space.n, size=(steps, config.num_envs, env.n_agents))
    else:
        actions = rng.uniform(space.low, space.high, size=(steps, config.num_envs, env.n_agents, *space.shape)).astype(
            np.float32
        )
    start = time.perf_counter()
    for t in range(steps):
        env.step(actions[t])
    return steps * config.num_envs / (time.perf_counter() - start)


def budget_config(env: str, seed: int, budget: str, eval_episodes: int, max_steps: int | None) -> TrainConfig:
    """MAPPO with the learners sweep's options for ``env`` at ``budget``."""
    spec = load_spec(SPEC, budget)
    known = {f.name for f in fields(TrainConfig)}
    options = {k: v for k, v in spec.train_for(env).items() if k in known}
    options.update(
        env=env, algo="mappo", seed=seed, steps=max_steps or spec.steps_for(env), eval_episodes=eval_episodes
    )
    return TrainConfig(**options)


def time_to_competence(config: TrainConfig, workspace: Workspace, eval_every: int, console: Console) -> None:
    """Train ``config`` and print the reference, the baseline and each fraction's time and steps."""
    reference = play_reference(
        config.env, split_constraints(config.env, config.eval_split), episodes=config.eval_episodes, seed=0
    )
    trainer = Trainer(config, resolve_cost_model(config, workspace, console))
    baseline = raw_env_steps_per_second(config, [trainer.cost_model.constraints[k] for k in trainer.pool_rows])
    console.print(
        f"\n[bold]{config.env}[/]: scripted reference {reference.reward:.3f} on {config.eval_episodes} test episodes; "
        f"raw batched env {baseline:,.0f} env steps/s ({config.num_envs} envs, random actions)"
    )
    found = [Competence(f) for f in FRACTIONS]
    training = 0.0
    next_eval = eval_every
    while trainer.env_steps < config.iterations * config.batch_steps and found[-1].minutes is None:
        start = time.perf_counter()
        trainer.train_iteration()
        training += time.perf_counter() - start
        if trainer.env_steps < next_eval:
            continue
        next_eval += eval_every
        reward = summarize(trainer.evaluate())["reward"]
        console.print(
            f"  {trainer.env_steps:>10,} env steps  {training / 60:6.2f} min  eval reward {reward:7.3f} "
            f"({reward / reference.reward:.2f}x reference)  {trainer.env_steps / training:,.0f} env steps/s"
        )
        for c in found:
            if c.minutes is None and reward >= c.fraction * reference.reward:
                c.minutes, c.env_steps = training / 60, trainer.env_steps
    speed = trainer.env_steps / training
    console.print(f"  training {speed:,.0f} env steps/s = {speed / baseline:.3f} x the raw env")
    for c in found:
        reached = (
            f"{c.minutes:.2f} min, {c.env_steps:,} env steps"
            if c.minutes is not None
            else f"not reached in {trainer.env_steps:,} env steps ({training / 60:.2f} min)"
        )
        console.print(f"  {c.fraction:.1f}x reference: {reached}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", default="goal-point-easy,grid-random")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--eval-every", type=int, default=100_000, help="env steps between evaluations")
    parser.add_argument("--eval-episodes", type=int, default=20)
    parser.add_argument(
        "--budget", default="quick", help="the budget of experiments/learners.toml whose options and steps are used"
    )
    parser.add_argument("--max-steps", type=int, default=None, help="stop here instead of at the budget's steps")
    parser.add_argument(
        "--workspace", type=Path, default=Path(os.environ.get("SMALLCTL_WORKSPACE", "smallctl-workspace"))
    )
    args = parser.parse_args()
    console = Console(soft_wrap=True)
    console.print(
        f"load average: {' '.join(f'{x:.2f}' for x in os.getloadavg())} on {os.cpu_count()} cores; "
        f"{torch.get_num_threads()} torch thread(s) before the run's own setting"
    )
    for env in args.envs.split(","):
        config = budget_config(env, args.seed, args.budget, args.eval_episodes, args.max_steps)
        time_to_competence(config, Workspace(args.workspace).ensure(), args.eval_every, console)


if __name__ == "__main__":
    main()
