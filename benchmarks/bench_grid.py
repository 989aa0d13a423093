"""Steps per second of LaMaSafe-Grid against minigrid, measured in the same process.

Baseline: minigrid's ``MiniGrid-LavaCrossingS9N1-v0`` made with ``gymnasium.make``, uniform
random actions, reset whenever an episode ends. Then:

* ``GridEnv`` (the PettingZoo ParallelEnv) on grid-random and grid-onepath with 2 and 4
  agents, random actions, reset whenever the episode ends (one step = one joint step);
* ``BatchedGridEnv`` at N=64 envs, random actions, autoreset (joint steps/s = N x calls/s).

Every figure includes episode resets and building the action inputs. Prints steps/s and the
ratio to minigrid. Targets (issue 2): single env >= 3x, batched N=64 >= 30x.

    .venv/bin/python benchmarks/bench_grid.py [--seconds 1] [--rounds 3]
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import gymnasium
import minigrid  # noqa: F401  (registers the MiniGrid ids)
import numpy as np

from smallctl.envs import make
from smallctl.envs.grid.batched import BatchedGridEnv
from smallctl.envs.grid.constraints import DEFAULT_CONSTRAINTS


def measure(runners: dict[str, tuple[Callable[[int], None], int]], seconds: float, rounds: int) -> dict[str, float]:
    """Steps per second of each runner: the best of ``rounds`` timings of ~``seconds``.

    Runners are timed round-robin (all once per round), so that every figure, the minigrid
    baseline included, is taken under the same background load of the shared machine.
    """
    best = dict.fromkeys(runners, 0.0)
    for run, chunk in runners.values():
        run(chunk)  # warm up
    for _ in range(rounds):
        for name, (run, chunk) in runners.items():
            steps, start = 0, time.perf_counter()
            while time.perf_counter() - start < seconds:
                run(chunk)
                steps += chunk
            best[name] = max(best[name], steps / (time.perf_counter() - start))
    return best


def minigrid_runner() -> Callable[[int], None]:
    env = gymnasium.make("MiniGrid-LavaCrossingS9N1-v0")
    env.reset(seed=0)
    actions = np.random.default_rng(0).integers(0, 3, size=100_000).tolist()
    cursor = [0]

    def run(n: int) -> None:
        for _ in range(n):
            cursor[0] = (cursor[0] + 1) % len(actions)
            _, _, terminated, truncated, _ = env.step(actions[cursor[0]])
            if terminated or truncated:
                env.reset()

    return run


def grid_runner(env_id: str, n_agents: int) -> Callable[[int], None]:
    env = make(env_id, n_agents=n_agents)
    env.reset(seed=0)
    actions = np.random.default_rng(0).integers(0, 3, size=(100_000, n_agents)).tolist()
    cursor = [0]

    def run(n: int) -> None:
        for _ in range(n):
            cursor[0] = (cursor[0] + 1) % len(actions)
            row = actions[cursor[0]]
            env.step({agent: row[int(agent[6:])] for agent in env.agents})
            if not env.agents:
                env.reset()

    return run


def batched_runner(layout: str, n_agents: int, num_envs: int) -> Callable[[int], None]:
    env = BatchedGridEnv(num_envs=num_envs, constraints=DEFAULT_CONSTRAINTS, layout=layout, n_agents=n_agents)
    env.reset(seed=0)
    actions = np.random.default_rng(0).integers(0, 3, size=(1000, num_envs, n_agents))
    cursor = [0]

    def run(n: int) -> None:
        for _ in range(n // num_envs):
            cursor[0] = (cursor[0] + 1) % len(actions)
            env.step(actions[cursor[0]])

    return run


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=1.0, help="time per measurement")
    parser.add_argument("--rounds", type=int, default=3, help="measurements per figure; the best is kept")
    parser.add_argument("--num-envs", type=int, default=64, help="N of the batched form")
    args = parser.parse_args()

    baseline = "MiniGrid-LavaCrossingS9N1-v0 (random)"
    runners = {baseline: (minigrid_runner(), 500)}
    for env_id in ("grid-random", "grid-onepath"):
        for n in (2, 4):
            runners[f"GridEnv {env_id} {n} agents"] = (grid_runner(env_id, n), 500)
    for layout in ("random", "onepath"):
        for n in (2, 4):
            runners[f"BatchedGridEnv {layout} {n} agents N={args.num_envs}"] = (
                batched_runner(layout, n, args.num_envs),
                args.num_envs * 20,
            )
    rates = measure(runners, args.seconds, args.rounds)
    for name, steps in rates.items():
        print(f"{name:44s} {steps:>10,.0f} steps/s {steps / rates[baseline]:6.1f}x")


if __name__ == "__main__":
    main()
