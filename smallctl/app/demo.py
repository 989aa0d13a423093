"""The main job on the embedded defaults: the whole SMALL pipeline on one env, end to end.

condense → finetune → precompute (the language chain, offline models) → train ``mappo`` and
``small-mappo`` → evaluate both on the test split's constraints (rendering one episode of each to
``<workspace>/demo-<algo>.gif``) → one comparison table.
Every stage is skipped when its output is up to date, so a second demo only retrains.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from rich.console import Console

from smallctl.core.config import Validated, at_least, setting
from smallctl.core.workspace import Workspace
from smallctl.envs.registry import env_spec
from smallctl.language.config import LanguageConfig
from smallctl.language.pipeline import build
from smallctl.rl.algos.config import TrainConfig
from smallctl.runs.evaluate import EvalResult, evaluate_run
from smallctl.runs.train import TrainResult, start_training


@dataclass(frozen=True)
class DemoConfig(Validated):
    """What the demo runs; each field's help is its ``metadata["help"]``."""

    by_flag = True

    env: str = setting("grid-onepath", "Env id to run the pipeline on.")
    algos: tuple[str, ...] = setting(
        ("mappo", "small-mappo"), "The algorithms to train and compare, each on the same seed and budget."
    )
    steps: int = setting(400_000, "Env steps per training run.", rule=at_least(1))
    seed: int = setting(0, "Seed of every training run.")
    eval_episodes: int = setting(10, "Deterministic test-split episodes per evaluation.", rule=at_least(1))


@dataclass(frozen=True)
class DemoResult:
    """What the demo produced.

    Attributes:
        seconds: Wall-clock seconds of each step, in the order they ran.
        detection: Precision, recall and F1 of ĉ > 0 against ground truth, per split.
        runs: Each algorithm's training result.
        evaluations: Each algorithm's evaluation on the test split.
    """

    seconds: dict[str, float]
    detection: dict[str, Any]
    runs: dict[str, TrainResult]
    evaluations: dict[str, EvalResult]


def run_demo(
    config: DemoConfig,
    workspace: Workspace,
    *,
    console: Console | None = None,
    on_iteration: Callable[[str, dict[str, Any]], None] | None = None,
    should_stop: Callable[[], bool] = lambda: False,
) -> DemoResult:
    """Run the pipeline of ``config`` in ``workspace``; ``on_iteration(algo, row)`` sees training."""
    workspace = workspace.ensure()
    language = LanguageConfig()
    family = env_spec(config.env).family
    seconds: dict[str, float] = {}

    def timed(name: str, step: Callable[[], Any]) -> Any:
        start = time.perf_counter()
        if console is not None:
            console.rule(name)
        value = step()
        seconds[name] = time.perf_counter() - start
        return value

    if console is not None:
        console.rule("language chain")
    table = build(
        "cost_table", language, workspace, family=family, env_id=config.env, console=console, seconds=seconds
    )["cost_table"].artifact
    runs: dict[str, TrainResult] = {}
    evaluations: dict[str, EvalResult] = {}
    for algo in config.algos:
        train_config = TrainConfig(
            env=config.env, algo=algo, seed=config.seed, steps=config.steps, eval_episodes=config.eval_episodes
        )
        report = (lambda row, algo=algo: on_iteration(algo, row)) if on_iteration is not None else None
        runs[algo] = timed(
            f"train {algo}",
            lambda: start_training(
                train_config, workspace, console=console, on_iteration=report, should_stop=should_stop
            ),
        )
        if runs[algo].interrupted:
            break
        gif = workspace.root / f"demo-{algo}.gif"
        evaluations[algo] = timed(
            f"eval {algo}",
            lambda: evaluate_run(runs[algo].run, workspace, episodes=config.eval_episodes, gif=gif, console=console),
        )
    return DemoResult(seconds=seconds, detection=table.scores("split"), runs=runs, evaluations=evaluations)
