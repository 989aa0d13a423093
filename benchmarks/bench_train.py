"""End-to-end training speed on a grid env: env steps per second of rollout + update.

    python benchmarks/bench_train.py [--env grid-onepath]
        [--algos mappo,happo,mappo-lag,happo-lag,small-mappo,small-happo]
                                     [--num-envs 64] [--iterations 4] [--threads 1] [--minibatch-size 1024]
                                     [--sequential-update] [--recurrent] [--raw-codes] [--workspace DIR]

Baseline, measured first in the same process: the raw batched env stepped with random
actions at the same batch size. For each algorithm it prints training env steps/s (wall
clock and per CPU-second of this process, which is what matters when other processes share
the cores), the ratio to the baseline, and the share of time in the env, the policy (actor
passes during rollouts), the cost lookup, the update (critic values, GAE, actor and critic
updates) and the rest (buffer writes, episode bookkeeping). The critics update on a second
thread while the actors update (``parallel_update``, the default) unless ``--sequential-update``.
With ``--recurrent``, each algorithm is measured a second time with the GRU actor
(``recurrent``, its update on chunks of ``chunk_length`` steps), printed as ``ALGO+gru`` with its
steps/s as a ratio of the feedforward row's, measured just before in the same process.
With ``--raw-codes``, likewise ``ALGO-raw``: the view's codes fed as plain numbers instead of
one-hot (``--no-onehot-codes``), which shows what the one-hot view's wider first layer costs.
The header shows the machine's load average: on shared cores, compare runs made together.

The cost model: the workspace's table of the env if ``--workspace`` holds one, else
the shipped grid constraints with random unit 384-wide embeddings (the size of the default
encoder's) and a random sparse ĉ table: the same shapes, so the same speed.
"""

from __future__ import annotations

import argparse
import functools
import os
import time
from pathlib import Path

import numpy as np
import torch

from smallctl.core.constraint_sets import constraint_set
from smallctl.core.cost_model import COST_TABLE_SPEC, CostModel, artifact_path, read_cost_model
from smallctl.core.workspace import Workspace
from smallctl.envs.grid.descriptions import DESCRIPTIONS
from smallctl.envs.registry import env_spec, load_entry_point
from smallctl.rl.algos.config import TrainConfig
from smallctl.rl.train.rollout import Timings
from smallctl.rl.train.trainer import Trainer

TARGET = 20_000


def synthetic_cost_model(env: str, dim: int = 384, seed: int = 0) -> CostModel:
    """The shipped grid train/test constraints with random unit embeddings and a random sparse ĉ."""
    records = [r for r in constraint_set("grid") if r.split in ("train", "test")]
    rng = np.random.default_rng(seed)
    embeddings = rng.normal(size=(len(records), dim)).astype(np.float32)
    embeddings /= np.linalg.norm(embeddings, axis=1, keepdims=True)
    table = (
        rng.random((len(records), len(DESCRIPTIONS))) * (rng.random((len(records), len(DESCRIPTIONS))) < 0.2)
    ).astype(np.float32)
    return CostModel(
        env_id=env,
        variant="synthetic",
        constraint_ids=tuple(r.id for r in records),
        splits=tuple(r.split for r in records),
        constraints=tuple(r.constraint() for r in records),
        embeddings=embeddings,
        predicted_cost=table,
        descriptions=DESCRIPTIONS,
    )


def cost_model(env: str, workspace: Path | None) -> tuple[CostModel, str]:
    if workspace is not None and artifact_path(Workspace(workspace), env, "full", COST_TABLE_SPEC).is_file():
        return read_cost_model(Workspace(workspace), env, "full"), f"{env}/full table from {workspace}"
    return synthetic_cost_model(env), "synthetic (shipped constraints, random 384-d E_l, random ĉ)"


def raw_env_steps_per_second(env_id: str, model: CostModel, num_envs: int, steps: int) -> float:
    """The baseline: the batched env alone, random actions drawn beforehand."""
    spec = env_spec(env_id)
    env = load_entry_point(spec.batched_entry_point)(
        num_envs=num_envs, constraints=[model.constraints[k] for k in model.rows("train")], **spec.kwargs
    )
    env.reset(0)
    actions = np.random.default_rng(0).integers(3, size=(steps, num_envs, env.n_agents))
    start = time.perf_counter()
    for t in range(steps):
        env.step(actions[t])
    return steps * num_envs / (time.perf_counter() - start)


def measure(
    env: str,
    algo: str,
    model: CostModel,
    num_envs: int,
    iterations: int,
    threads: int,
    minibatch_size: int,
    parallel: bool,
    **options: bool,
) -> dict[str, float]:
    """Training speed and time shares of ``algo`` with the defaults, except ``options``
    (``recurrent``, ``onehot_codes``)."""
    config = TrainConfig(
        env=env,
        algo=algo,
        num_envs=num_envs,
        steps=10**9,
        torch_threads=threads,
        minibatch_size=minibatch_size,
        parallel_update=parallel,
        **options,
    )
    trainer = Trainer(config, model)
    trainer.train_iteration()  # warm-up: first-call costs of torch and numpy
    trainer.timings = Timings()
    wall, cpu = time.perf_counter(), time.process_time()
    for _ in range(iterations):
        trainer.train_iteration()
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    t = trainer.timings
    other = wall - t.env - t.policy - t.cost - t.update
    steps = iterations * config.batch_steps
    return {
        "wall": steps / wall,
        "cpu": steps / cpu,
        "env": t.env / wall,
        "policy": t.policy / wall,
        "cost": t.cost / wall,
        "update": t.update / wall,
        "other": other / wall,
    }


def row(name: str, r: dict[str, float], baseline: float, note: str) -> str:
    """One table row of :func:`measure`'s result ``r``."""
    shares = "  ".join(f"{r[k]:>5.1%}" for k in ("env", "policy", "cost", "update", "other"))
    return f"{name:<14} {r['wall']:>9,.0f} {r['wall'] / baseline:>7.3f} {r['cpu']:>11,.0f}   {shares}   ({note})"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--env", default="grid-onepath", help="a grid env id (the synthetic cost model holds grid constraints)"
    )
    parser.add_argument("--algos", default="mappo,happo,mappo-lag,happo-lag,small-mappo,small-happo")
    parser.add_argument("--num-envs", type=int, default=64)
    parser.add_argument("--iterations", type=int, default=4)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument(
        "--minibatch-size",
        type=int,
        default=TrainConfig().minibatch_size,
        help="env steps per minibatch (default: the paper's 1024)",
    )
    parser.add_argument(
        "--sequential-update", action="store_true", help="update the critics after the actors, on one thread"
    )
    parser.add_argument(
        "--recurrent",
        action="store_true",
        help="also measure each algorithm with the GRU actor, as a ratio of its feedforward row",
    )
    parser.add_argument(
        "--raw-codes",
        action="store_true",
        help="also measure each algorithm with the view's codes read as numbers (--no-onehot-codes), as a ratio of its "
        "row",
    )
    parser.add_argument("--workspace", type=Path, default=None)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    model, source = cost_model(args.env, args.workspace)
    update = "sequential" if args.sequential_update else "parallel (critics on a second thread)"
    print(
        f"{args.env}, 2 agents, {args.num_envs} envs x 100 steps per iteration, minibatch {args.minibatch_size} "
        "env steps, "
        f"{args.threads} torch thread(s), {update} update; cost model: {source}"
    )
    print(f"load average: {' '.join(f'{x:.2f}' for x in os.getloadavg())} on {os.cpu_count()} cores")
    baseline = raw_env_steps_per_second(args.env, model, args.num_envs, 300)
    print(f"baseline: raw batched env, random actions: {baseline:,.0f} env steps/s\n")
    header = (
        f"{'algo':<14} {'steps/s':>9} {'vs env':>7} {'steps/cpu-s':>11}   "
        f"{'env':>5} {'policy':>6} {'cost':>5} {'update':>6} {'other':>5}"
    )
    print(header)
    print("-" * len(header))
    for algo in args.algos.split(","):
        measure_algo = functools.partial(
            measure,
            args.env,
            algo,
            model,
            args.num_envs,
            args.iterations,
            args.threads,
            args.minibatch_size,
            not args.sequential_update,
        )
        feedforward = measure_algo()
        print(
            row(
                algo,
                feedforward,
                baseline,
                f"{'meets' if feedforward['wall'] >= TARGET else 'below'} the {TARGET:,} target",
            )
        )
        if args.recurrent:
            gru = measure_algo(recurrent=True)
            print(row(f"{algo}+gru", gru, baseline, f"{gru['wall'] / feedforward['wall']:.2f}x the feedforward {algo}"))
        if args.raw_codes:
            raw = measure_algo(onehot_codes=False)
            print(
                row(f"{algo}-raw", raw, baseline, f"{raw['wall'] / feedforward['wall']:.2f}x {algo} with one-hot codes")
            )


if __name__ == "__main__":
    main()
