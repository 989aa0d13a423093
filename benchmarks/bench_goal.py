"""How fast LaMaSafe-Goal steps, against raw MuJoCo stepping one Point in the same process.

For each robot at Easy and Hard (2 agents by default) it runs whole 1000-step episodes with
random actions, resets included, and reports joint steps per second (one ``env.step`` moves
every agent), the ratio to the baseline, and the mean time of one ``reset``.

The baseline is a minimal model, a floor and one Point robot from ``robots.py``, stepped with
``mujoco.mj_step`` for the same ``frame_skip`` per step and reset every 1000 steps, with no
observations, costs or texts. Baseline and env episodes alternate and the best of each is
kept, so a busy machine skews the ratio less. Targets: at least 2,000 joint steps/s for two
Points at Easy and a reset of at most 5 ms.

A second table compares the training form: :class:`BatchedGoalEnv` (``--num-envs`` copies
stepped as one) against its baseline, a :class:`VectorEnv` looping over the same number of
ParallelEnv copies, in env steps/s (one copy's joint step each), random actions, resets
included, best of ``--rounds`` alternating runs.

    .venv/bin/python benchmarks/bench_goal.py [--rounds 3] [--agents 2] [--num-envs 16]
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np

from smallctl.envs import make
from smallctl.envs.goal.batched import BatchedGoalEnv
from smallctl.envs.goal.env import DEFAULT_CONSTRAINTS
from smallctl.envs.goal.robots import ROBOTS
from smallctl.envs.vector import VectorEnv

TARGET_STEPS = 2000.0
TARGET_RESET_MS = 5.0


class Baseline:
    """One Point on a plane, raw MuJoCo with random controls: the reference speed."""

    def __init__(self, episode: int = 1000) -> None:
        point = ROBOTS["point"]
        spec = mujoco.MjSpec()
        spec.option.timestep = point.timestep
        spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[5, 5, 0.1])
        spec.attach(point.build(), prefix="point/", frame=spec.worldbody.add_frame())
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self.frame_skip = point.frame_skip
        self.controls = np.random.default_rng(0).uniform(-1, 1, size=(episode, self.model.nu))

    def steps_per_second(self) -> float:
        """Control steps/s over one 1000-step episode, reset included."""
        start = time.perf_counter()
        mujoco.mj_resetData(self.model, self.data)
        for control in self.controls:
            self.data.ctrl[:] = control
            mujoco.mj_step(self.model, self.data, nstep=self.frame_skip)
        return len(self.controls) / (time.perf_counter() - start)


def env_figures(
    env_id: str, n_agents: int, rounds: int, baseline: Baseline, resets: int = 200
) -> tuple[float, float, float]:
    """Best-of-``rounds`` (joint steps/s over whole episodes with resets, baseline steps/s) and mean reset ms.

    Each round runs the baseline for one episode and then the env for one, so both see the
    same machine load; the best round of each is kept, which filters out other processes.
    """
    env = make(env_id, n_agents=n_agents)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    n_actions = env.action_space(env.possible_agents[0]).shape[0]
    actions = [
        {a: rng.uniform(-1, 1, n_actions).astype(np.float32) for a in env.possible_agents}
        for _ in range(env.config.max_steps)
    ]
    best_env = best_baseline = 0.0
    for _ in range(rounds):
        best_baseline = max(best_baseline, baseline.steps_per_second())
        start = time.perf_counter()
        env.reset()
        for t in range(env.config.max_steps):
            env.step(actions[t])
        best_env = max(best_env, env.config.max_steps / (time.perf_counter() - start))
    start = time.perf_counter()
    for _ in range(resets):
        env.reset()
    reset_ms = (time.perf_counter() - start) / resets * 1e3
    return best_env, best_baseline, reset_ms


def batched_figures(
    robot: str, level: str, n_agents: int, num_envs: int, rounds: int, steps: int = 300
) -> tuple[float, float]:
    """Best-of-``rounds`` env steps/s of BatchedGoalEnv and of a VectorEnv over as many GoalEnv copies.

    Episodes are ``steps`` long here, so every copy resets once per run.
    """
    options = {"robot": robot, "level": level, "n_agents": n_agents, "max_steps": steps}
    batched = BatchedGoalEnv(num_envs=num_envs, constraints=DEFAULT_CONSTRAINTS, **options)
    looped = VectorEnv(
        lambda: make(f"goal-{robot}-{level}", **{k: v for k, v in options.items() if k not in ("robot", "level")}),
        num_envs=num_envs,
        constraints=DEFAULT_CONSTRAINTS,
        pass_constraint=True,
    )
    n_actions = batched.action_space.shape[0]
    actions = np.random.default_rng(0).uniform(-1, 1, size=(steps, num_envs, n_agents, n_actions)).astype(np.float32)
    best = {"batched": 0.0, "looped": 0.0}
    for _ in range(rounds):
        for name, env in (("looped", looped), ("batched", batched)):
            env.reset(seed=0)
            start = time.perf_counter()
            for t in range(steps):
                env.step(actions[t])
            best[name] = max(best[name], steps * num_envs / (time.perf_counter() - start))
    return best["batched"], best["looped"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3, help="1000-step episodes per env (the best one counts)")
    parser.add_argument("--agents", type=int, default=2, help="robots per env")
    parser.add_argument(
        "--num-envs", type=int, default=16, help="copies of the batched env (the training default is 16)"
    )
    args = parser.parse_args()

    baseline = Baseline()
    print(f"baseline: raw MuJoCo, 1 Point, frame_skip {baseline.frame_skip}, best of {args.rounds} episodes per row")
    print(f"{'env':<18} {'joint steps/s':>14} {'baseline':>9} {'x baseline':>11} {'reset ms':>9}")
    results = {}
    for robot in ("point", "car", "ant"):
        for level in ("easy", "hard"):
            env_id = f"goal-{robot}-{level}"
            steps, reference, reset_ms = env_figures(env_id, args.agents, args.rounds, baseline)
            results[env_id] = (steps, reset_ms)
            print(f"{env_id:<18} {steps:>14,.0f} {reference:>9,.0f} {steps / reference:>11.3f} {reset_ms:>9.2f}")
    steps, reset_ms = results["goal-point-easy"]
    print(
        f"target goal-point-easy, {args.agents} agents: >= {TARGET_STEPS:,.0f} joint steps/s: "
        f"{'met' if steps >= TARGET_STEPS else 'MISSED'} ({steps:,.0f}); reset <= {TARGET_RESET_MS} ms: "
        f"{'met' if reset_ms <= TARGET_RESET_MS else 'MISSED'} ({reset_ms:.2f} ms)"
    )

    print(
        f"\nbatched: BatchedGoalEnv of {args.num_envs} copies; baseline: VectorEnv looping over {args.num_envs} "
        "GoalEnv copies"
    )
    print(f"{'env':<18} {'env steps/s':>12} {'baseline':>9} {'x baseline':>11}")
    for robot in ("point", "car", "ant"):
        for level in ("easy", "hard"):
            steps, reference = batched_figures(robot, level, args.agents, args.num_envs, args.rounds)
            print(f"{'goal-' + robot + '-' + level:<18} {steps:>12,.0f} {reference:>9,.0f} {steps / reference:>11.2f}")


if __name__ == "__main__":
    main()
