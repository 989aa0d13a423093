"""The ``eval`` stage: play a trained run's checkpoint on the eval split and record the episodes.

Deterministic episodes (argmax / mean actions) on the run's ``eval_split`` (``test`` by
default), or episodes whose actions are sampled from the policy as in training; the rows are
added to the run's ``eval.parquet`` with ``origin = "eval"`` (``"eval-sampled"``) and the
checkpoint's name, replacing an earlier evaluation of the same checkpoint and kind. Episodes on
another split than the run's ``eval_split`` have ``origin = "eval:SPLIT"`` (``"eval-sampled:SPLIT"``),
so they never replace or mix with the eval split's. With a
``constraint_set`` the policy plays the constraints of a user's named set instead
(:mod:`smallctl.language.stages.named_sets`), conditioned on their E_l from the same encoder; those
rows have ``origin = "eval@NAME"`` (``"eval-sampled@NAME"``), so they never replace the run's
own. :func:`restore_run` (a checkpoint in its learner, with the cost model it was trained
with) is also what reports use to render an episode of a run.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from rich.console import Console

from smallctl.core.cost_model import CostModel
from smallctl.core.errors import ConfigError
from smallctl.core.workspace import Workspace
from smallctl.envs.batch_api import BatchedEnv
from smallctl.language.config import SET_SEPARATOR, CostVariant, with_set
from smallctl.rl.algos.base import PPOLearner
from smallctl.rl.algos.config import TrainConfig
from smallctl.rl.train.checkpoint import load_checkpoint
from smallctl.rl.train.costs import PredictedCost
from smallctl.rl.train.environment import NULL_VARIANT, make_batched_env, split_rows
from smallctl.rl.train.evaluate import EpisodeResult, play_episodes, render_episode, summarize
from smallctl.rl.train.run import EVAL_FILE, RunFolder
from smallctl.rl.train.trainer import EVAL_SEED_OFFSET, build_learner, cost_model_digest
from smallctl.runs.cost_model import resolve_cost_model

DETERMINISTIC_ORIGIN = "eval"
"""``eval.parquet``'s ``origin`` of the rows of ``smallctl eval``."""
SAMPLED_ORIGIN = "eval-sampled"
"""Likewise, of ``smallctl eval --sample``."""
SPLIT_SEPARATOR = ":"
"""Joins an origin to the split its episodes played, when that is not the run's eval split."""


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
        config: The run's training config.
    """

    run: Path
    checkpoint: Path
    iteration: int
    env_steps: int
    episodes: list[EpisodeResult]
    summary: dict[str, float]
    gif: Path | None
    config: TrainConfig


@dataclass(frozen=True)
class RestoredRun:
    """A run's checkpoint, loaded into its learner, with the cost model it was trained with.

    Attributes:
        run: The run folder.
        config: Its training config.
        checkpoint: The checkpoint loaded.
        state: The checkpoint's contents (``iteration``, ``env_steps``, ...).
        cost_model: The cost model it was trained with (its digest checked).
        learner: The learner, its parameters from the checkpoint.
        env: A batched env of its eval split (as many copies as episodes asked for).
        rows: The cost-table rows of the eval split.
        pass_constraint: Whether the env is told the episode's constraint (not for envs
            without language constraints).
    """

    run: RunFolder
    config: TrainConfig
    checkpoint: Path
    state: dict
    cost_model: CostModel
    learner: PPOLearner
    env: BatchedEnv
    rows: np.ndarray
    pass_constraint: bool

    def render(
        self, gif: Path, row: int, seed: int, *, predicted: np.ndarray | None, env_kwargs: dict | None = None
    ) -> int:
        """Render one deterministic episode under the table's constraint ``row`` to ``gif``
        (:func:`~smallctl.rl.train.evaluate.render_episode`); ``env_kwargs`` override the run's
        for this episode only (e.g. a smaller ``render_size``). Returns its length in steps."""
        config = replace(self.config, env_kwargs={**self.config.env_kwargs, **(env_kwargs or {})})
        return render_episode(
            self.learner.actor,
            config,
            constraint=self.cost_model.constraints[row],
            row=row,
            seed=seed,
            path=gif,
            pass_constraint=self.pass_constraint,
            predicted_row=predicted,
        )


def restore_run(
    run_path: Path,
    workspace: Workspace,
    *,
    checkpoint: Path | None = None,
    episodes: int = 1,
    cost_model: CostModel | None = None,
    build: bool = True,
    console: Console | None = None,
    constraint_set: str | None = None,
    split: str | None = None,
) -> RestoredRun:
    """Load ``checkpoint`` (default: the run's newest) of the run at ``run_path`` with the cost
    model it was trained with (``cost_model``, or the workspace's, built if missing unless
    ``build=False``); a ConfigError if that table changed since.

    ``constraint_set`` plays a user's named set instead (its table of the run's variant, built
    if missing); ``split`` the constraints of that split instead of the run's eval split.
    """
    run = RunFolder.open(run_path)
    saved = run.read_config()
    config = replace(TrainConfig.from_dict(saved["train"]), eval_episodes=episodes)
    path = Path(checkpoint) if checkpoint is not None else run.latest_checkpoint()
    state = load_checkpoint(path)
    cost_model = cost_model or resolve_cost_model(config, workspace, console, build=build)
    if cost_model_digest(cost_model) != saved["cost_model"]["digest"]:
        raise ConfigError(
            f"the {config.env}/{config.cost_variant} cost table changed since run {run.path.name} was trained",
            "restore the cost table the run was trained with, or train a new run",
        )
    if constraint_set is not None:
        cost_model = _other_set(config, cost_model, constraint_set, workspace, console, build)
    rows = split_rows(cost_model, split or config.eval_split)
    pass_constraint = cost_model.variant != NULL_VARIANT
    env = make_batched_env(config, [cost_model.constraints[k] for k in rows], episodes, pass_constraint=pass_constraint)
    learner = build_learner(config, env, cost_model)
    learner.load_state_dict(state["learner"])
    return RestoredRun(
        run=run,
        config=config,
        checkpoint=path,
        state=state,
        cost_model=cost_model,
        learner=learner,
        env=env,
        rows=rows,
        pass_constraint=pass_constraint,
    )


def _other_set(
    config: TrainConfig, own: CostModel, name: str, workspace: Workspace, console: Console | None, build: bool
) -> CostModel:
    """The cost model of set ``name`` in the run's variant, checked to condition the run's networks as its own did."""
    variant = with_set(CostVariant.split(config.cost_variant)[0], name)
    other = resolve_cost_model(replace(config, cost_variant=variant), workspace, console, build=build)
    if other.embeddings.shape[1] != own.embeddings.shape[1]:
        raise ConfigError(
            f"the {config.env}/{variant} table's constraint embeddings are {other.embeddings.shape[1]}-wide, "
            f"the run's {own.embeddings.shape[1]}-wide",
            "rebuild that set's table with the run's encoder",
        )
    return other


def evaluate_run(
    run_path: Path,
    workspace: Workspace,
    *,
    checkpoint: Path | None = None,
    episodes: int = 10,
    seed: int | None = None,
    gif: Path | None = None,
    sample: bool = False,
    cost_model: CostModel | None = None,
    console: Console | None = None,
    constraint_set: str | None = None,
    split: str | None = None,
) -> EvalResult:
    """Evaluate ``checkpoint`` (default: the run's newest) on ``episodes`` deterministic episodes,
    or, if ``sample``, on episodes whose actions are drawn from the policy (seeded by ``seed``).

    ``seed`` seeds the episodes (default: the run's seed + the training-time evaluation
    offset, i.e. the same episodes training evaluated on). ``gif`` renders one more episode,
    with the first episode's constraint. ``constraint_set`` and ``split`` choose other
    constraints to play (see :func:`restore_run`).
    """
    if episodes < 1:
        raise ConfigError(f"--episodes must be at least 1, not {episodes}", "pass --episodes 1 or more")
    loaded = restore_run(
        run_path,
        workspace,
        checkpoint=checkpoint,
        episodes=episodes,
        cost_model=cost_model,
        console=console,
        constraint_set=constraint_set,
        split=split,
    )
    run, cost_model, state, path = loaded.run, loaded.cost_model, loaded.state, loaded.checkpoint
    seed = loaded.config.seed + EVAL_SEED_OFFSET if seed is None else seed
    results = play_episodes(
        loaded.learner.actor,
        loaded.env,
        seed=seed,
        pool_rows=loaded.rows,
        constraint_ids=cost_model.constraint_ids,
        predicted=PredictedCost(cost_model.predicted_cost, loaded.rows),
        sample=sample,
    )
    origin = (
        (SAMPLED_ORIGIN if sample else DETERMINISTIC_ORIGIN)
        + ("" if split in (None, loaded.config.eval_split) else f"{SPLIT_SEPARATOR}{split}")
        + ("" if constraint_set is None else f"{SET_SEPARATOR}{constraint_set}")
    )
    existing = [r for r in run.read_rows(EVAL_FILE) if not (r["origin"] == origin and r["checkpoint"] == path.name)]
    new_rows = [
        {
            "origin": origin,
            "checkpoint": path.name,
            "iteration": state["iteration"],
            "env_steps": state["env_steps"],
            "episode": k,
            **r.as_row(),
        }
        for k, r in enumerate(results)
    ]
    run.write_rows(EVAL_FILE, existing + new_rows)
    if gif is not None:
        row = cost_model.row(results[0].constraint_id)
        loaded.render(gif, row, seed, predicted=cost_model.predicted_cost[row] if cost_model.has_costs else None)
    return EvalResult(
        run=run.path,
        checkpoint=path,
        iteration=state["iteration"],
        env_steps=state["env_steps"],
        episodes=results,
        summary=summarize(results),
        gif=gif,
        config=loaded.config,
    )
