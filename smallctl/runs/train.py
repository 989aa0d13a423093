"""The ``train`` stage: start a training run, or resume one exactly, in a run folder.

:func:`start_training` makes ``runs/<env>__<algo>__s<seed>__<time>/`` and trains;
:func:`resume_training` rebuilds a run from its ``config.json`` and newest checkpoint and
continues it (optionally to a new ``--steps`` total). Both write ``metrics.parquet`` (one
row per iteration), ``eval.parquet`` (evaluation episodes) and checkpoints every
``checkpoint_interval`` seconds, at the end, and when ``should_stop`` says so (Ctrl-C), and
log every row and evaluation to TensorBoard event files in the run folder
(:mod:`smallctl.runs.tensorboard`).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from rich.console import Console

from smallctl import __version__
from smallctl.core.cost_model import CostModel
from smallctl.core.errors import ConfigError
from smallctl.core.hashing import training_code_fingerprint
from smallctl.core.workspace import Workspace
from smallctl.rl.algos.config import TrainConfig
from smallctl.rl.train.checkpoint import load_checkpoint, save_checkpoint
from smallctl.rl.train.evaluate import summarize
from smallctl.rl.train.run import EVAL_FILE, METRICS_FILE, RunFolder
from smallctl.rl.train.trainer import Trainer, cost_model_digest
from smallctl.runs.cost_model import resolve_cost_model
from smallctl.runs.tensorboard import RunLog

METRICS_WRITE_INTERVAL = 10.0
"""Seconds between rewrites of ``metrics.parquet`` between checkpoints."""


@dataclass(frozen=True)
class TrainResult:
    """How a training call ended.

    Attributes:
        run: The run folder.
        iterations: Iterations done in total (over every resume).
        env_steps: Env steps done in total.
        interrupted: Whether ``should_stop`` ended it early (a checkpoint was written).
        checkpoint: The newest checkpoint, or None if no iteration ran.
        last: The last iteration's metrics row, or None.
        evaluation: Means of the last evaluation's episodes, or None.
        config: The run's training config.
    """

    run: Path
    iterations: int
    env_steps: int
    interrupted: bool
    checkpoint: Path | None
    last: dict[str, Any] | None
    evaluation: dict[str, float] | None
    config: TrainConfig


def _run_config(config: TrainConfig, trainer: Trainer) -> dict[str, Any]:
    return {
        "smallctl_version": __version__,
        "code": training_code_fingerprint(),
        "train": config.as_dict(),
        **trainer.describe(),
    }


def start_training(
    config: TrainConfig,
    workspace: Workspace,
    *,
    run_dir: Path | None = None,
    cost_model: CostModel | None = None,
    should_stop: Callable[[], bool] = lambda: False,
    on_iteration: Callable[[dict[str, Any]], None] | None = None,
    console: Console | None = None,
) -> TrainResult:
    """Train a new run of ``config`` in a new run folder.

    The folder is ``run_dir`` if given (it must not exist yet; sweeps choose their runs'
    folders), else a new ``<env>__<algo>__s<seed>__<time>`` under ``workspace.runs``.
    ``cost_model`` replaces the one the workspace's language stages provide (tests pass a
    hand-built one); ``on_iteration`` gets every metrics row.
    """
    cost_model = cost_model or resolve_cost_model(config, workspace, console)
    trainer = Trainer(config, cost_model)
    described = _run_config(config, trainer)
    if run_dir is not None:
        run = RunFolder.create_at(run_dir, described)
    else:
        run = RunFolder.create(workspace.runs, config.env, config.algo, config.seed, described)
    return _train(trainer, run, [], [], should_stop, on_iteration)


def resume_training(
    run_path: Path,
    workspace: Workspace,
    *,
    steps: int | None = None,
    cost_model: CostModel | None = None,
    should_stop: Callable[[], bool] = lambda: False,
    on_iteration: Callable[[dict[str, Any]], None] | None = None,
    console: Console | None = None,
) -> TrainResult:
    """Continue the run in ``run_path`` from its newest checkpoint, to ``steps`` env steps in
    total if given (else to its configured total)."""
    run = RunFolder.open(run_path)
    saved = run.read_config()
    config = TrainConfig.from_dict(saved["train"])
    if steps is not None:
        config = replace(config, steps=steps)
    checkpoint = load_checkpoint(run.latest_checkpoint())
    cost_model = cost_model or resolve_cost_model(config, workspace, console)
    if cost_model_digest(cost_model) != saved["cost_model"]["digest"]:
        raise ConfigError(
            f"the {config.env}/{config.cost_variant} cost table changed since run {run.path.name} started",
            "start a new run, or restore the cost table the run was trained with",
        )
    trainer = Trainer(config, cost_model)
    trainer.load_state_dict(checkpoint)
    run.write_config(_run_config(config, trainer))
    done = trainer.iteration
    metrics = [row for row in run.read_rows(METRICS_FILE) if row["iteration"] <= done]
    evals = [row for row in run.read_rows(EVAL_FILE) if row["origin"] != "train" or row["iteration"] <= done]
    return _train(trainer, run, metrics, evals, should_stop, on_iteration)


def planned_steps(run_path: Path, steps: int | None = None) -> int:
    """The env steps a resume of ``run_path`` (to ``steps`` in total, if given) will have done at its end."""
    config = TrainConfig.from_dict(RunFolder.open(run_path).read_config()["train"])
    if steps is not None:
        config = replace(config, steps=steps)
    return config.iterations * config.batch_steps


def _train(
    trainer: Trainer,
    run: RunFolder,
    metrics: list[dict[str, Any]],
    evals: list[dict[str, Any]],
    should_stop: Callable[[], bool],
    on_iteration: Callable[[dict[str, Any]], None] | None,
) -> TrainResult:
    """Iterate until the configured total, evaluating, checkpointing and logging on the way."""
    config = trainer.config
    last_checkpoint = last_write = time.monotonic()
    checkpoint: Path | None = None
    evaluation: dict[str, float] | None = None
    interrupted = False

    def persist() -> Path:
        run.write_rows(METRICS_FILE, metrics)
        run.write_rows(EVAL_FILE, evals)
        log.flush()
        return save_checkpoint(run.checkpoints, trainer.iteration, trainer.state_dict(), config.keep_checkpoints)

    with RunLog(run.path, config.env, config.algo) as log:
        log.replay(metrics, evals)
        while trainer.iteration < config.iterations:
            row = trainer.train_iteration()
            metrics.append(row)
            log.write_metrics(row)
            final = trainer.iteration == config.iterations
            if trainer.iteration % config.eval_interval == 0 or final:
                results = trainer.evaluate()
                evals.extend(
                    {
                        "origin": "train",
                        "checkpoint": "",
                        "iteration": trainer.iteration,
                        "env_steps": trainer.env_steps,
                        "episode": k,
                        **r.as_row(),
                    }
                    for k, r in enumerate(results)
                )
                evaluation = summarize(results)
                log.write_evaluation(trainer.env_steps, evaluation)
            if on_iteration is not None:
                on_iteration(row)
            interrupted = should_stop()
            now = time.monotonic()
            if final or interrupted or now - last_checkpoint >= config.checkpoint_interval:
                checkpoint = persist()
                last_checkpoint = last_write = now
            elif now - last_write >= METRICS_WRITE_INTERVAL:
                run.write_rows(METRICS_FILE, metrics)
                last_write = now
            if interrupted:
                break
    return TrainResult(
        run=run.path,
        iterations=trainer.iteration,
        env_steps=trainer.env_steps,
        interrupted=interrupted,
        checkpoint=checkpoint,
        last=metrics[-1] if metrics else None,
        evaluation=evaluation,
        config=config,
    )
