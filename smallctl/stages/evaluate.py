"""The ``eval`` stage: play a trained run's checkpoint on the eval split and record the episodes.

Deterministic episodes (argmax / mean actions) on the run's ``eval_split`` (``test`` by
default); the rows are added to the run's ``eval.parquet`` with ``origin = "eval"`` and the
checkpoint's name, replacing an earlier evaluation of the same checkpoint.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

from rich.console import Console

from smallctl.algos.config import TrainConfig
from smallctl.cost_model import CostModel
from smallctl.errors import ConfigError
from smallctl.train.checkpoint import load_checkpoint
from smallctl.train.costs import PredictedCost
from smallctl.train.environment import NULL_VARIANT, make_batched_env, resolve_cost_model, split_rows
from smallctl.train.evaluate import EpisodeResult, play_episodes, render_episode, summarize
from smallctl.train.run import EVAL_FILE, RunFolder
from smallctl.train.trainer import EVAL_SEED_OFFSET, build_learner, cost_model_digest
from smallctl.workspace import Workspace


@dataclass(frozen=True)
class EvalResult:
    """One evaluation of a run.

    Attributes:
        run: The run folder.
        checkpoint: The checkpoint evaluated.
        iteration: Its training iteration.
        env_steps: Its training env steps.
        episodes: Every episode, in order.
        summary: Means over the episodes.
        gif: The GIF written, or None.
    """

    run: Path
    checkpoint: Path
    iteration: int
    env_steps: int
    episodes: list[EpisodeResult]
    summary: dict[str, float]
    gif: Path | None


def evaluate_run(
    run_path: Path,
    workspace: Workspace,
    *,
    checkpoint: Path | None = None,
    episodes: int = 10,
    seed: int | None = None,
    gif: Path | None = None,
    cost_model: CostModel | None = None,
    console: Console | None = None,
) -> EvalResult:
    """Evaluate ``checkpoint`` (default: the run's newest) on ``episodes`` deterministic episodes.

    ``seed`` seeds the episodes (default: the run's seed + the training-time evaluation
    offset, i.e. the same episodes training evaluated on). ``gif`` renders one more episode,
    with the first episode's constraint.
    """
    if episodes < 1:
        raise ConfigError(f"--episodes must be at least 1, not {episodes}", "pass --episodes 1 or more")
    run = RunFolder.open(run_path)
    saved = run.read_config()
    config = replace(TrainConfig.from_dict(saved["train"]), eval_episodes=episodes)
    path = Path(checkpoint) if checkpoint is not None else run.latest_checkpoint()
    state = load_checkpoint(path)
    cost_model = cost_model or resolve_cost_model(config, workspace, console)
    if cost_model_digest(cost_model) != saved["cost_model"]["digest"]:
        raise ConfigError(f"the {config.env}/{config.cost_variant} cost table changed since run {run.path.name} was trained",
                          "restore the cost table the run was trained with, or train a new run")
    rows = split_rows(cost_model, config.eval_split)
    pass_constraint = cost_model.variant != NULL_VARIANT
    env = make_batched_env(config, [cost_model.constraints[k] for k in rows], episodes, pass_constraint=pass_constraint)
    learner = build_learner(config, env, cost_model)
    learner.load_state_dict(state["learner"])
    seed = config.seed + EVAL_SEED_OFFSET if seed is None else seed
    results = play_episodes(learner.actor, env, seed=seed, pool_rows=rows, constraint_ids=cost_model.constraint_ids,
                            predicted=PredictedCost(cost_model.predicted_cost, rows))
    existing = [r for r in run.read_rows(EVAL_FILE) if not (r["origin"] == "eval" and r["checkpoint"] == path.name)]
    new_rows = [{"origin": "eval", "checkpoint": path.name, "iteration": state["iteration"], "env_steps": state["env_steps"],
                 "episode": k, **r.as_row()} for k, r in enumerate(results)]
    run.write_rows(EVAL_FILE, existing + new_rows)
    if gif is not None:
        row = cost_model.row(results[0].constraint_id)
        render_episode(learner.actor, config, constraint=cost_model.constraints[row], row=row, seed=seed, path=gif,
                       pass_constraint=pass_constraint, predicted_row=cost_model.predicted_cost[row] if cost_model.has_costs else None)
    return EvalResult(run=run.path, checkpoint=path, iteration=state["iteration"], env_steps=state["env_steps"],
                      episodes=results, summary=summarize(results), gif=gif)
