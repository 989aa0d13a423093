"""One captioned episode GIF per env of a report: what was forbidden, and when it was broken.

For every panel (env and agent count) the report plays one deterministic episode of one of its
runs and writes it as ``episode-<env>[-<n>agents].gif`` beside ``report.md``, with the caption
band of :mod:`smallctl.core.gif` (the constraint, the step, each agent's ground-truth and predicted
cost so far, the violating agent marked). The run shown is the first seed of the first
algorithm in :data:`SHOWN_FIRST` the panel has, at its newest checkpoint; the constraint is
the eval split's (test) constraint that forbids the most (hazards and collisions), so the
episode has the most to get wrong.

Nothing is built for a GIF: the cost table must be in the workspace already. A panel whose
run has no checkpoint, or whose table is missing or changed, gets no GIF and a one-line reason
instead, and the rest of the report is written as usual.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from smallctl.core.cost_model import CostModel, read_cost_model
from smallctl.core.errors import UserError
from smallctl.core.workspace import Workspace
from smallctl.envs.registry import env_spec
from smallctl.lab.report.runs import Panel, RunData, group
from smallctl.rl.train.environment import is_import_path
from smallctl.runs.evaluate import restore_run  # imports torch and the learners: only when GIFs are made

SHOWN_FIRST = ("small-happo", "small-mappo", "happo-lag", "mappo-lag", "happo", "mappo")
"""Which algorithm's run a panel's GIF shows, first choice first."""

GIF_ENV_OPTIONS = {"goal": {"render_size": 320, "max_steps": 400}}
"""Env options of the rendered episode per env family: a goal episode is drawn at 320 pixels
and cut after 400 of its 1000 steps (8 s), so that its GIF stays well under 1 MB (0.27 MB
measured for the goal-point-easy GIF of docs/results/learners)."""

EPISODE_SEED = 0
"""Reset seed of the rendered episode."""


@dataclass(frozen=True)
class EpisodeGif:
    """One panel's GIF, or why it has none.

    Attributes:
        panel: The env and agent count.
        run: The run shown.
        file: The GIF's file name beside report.md, or None if none was written.
        constraint_id: The episode's constraint ("" without a GIF).
        steps: The episode's length in steps (0 without a GIF).
        reason: Why there is no GIF ("" when there is one).
    """

    panel: Panel
    run: RunData
    file: str | None
    constraint_id: str = ""
    steps: int = 0
    reason: str = ""


def shown_run(runs: Sequence[RunData]) -> RunData:
    """The run a panel's GIF shows (see :data:`SHOWN_FIRST`): ``runs`` all belong to one panel."""
    rank = {algo: k for k, algo in enumerate(SHOWN_FIRST)}
    return min(runs, key=lambda r: (rank.get(r.line.algo, len(rank)), r.line.variant != "full", r.seed))


def most_forbidding_row(cost_model: CostModel, rows: np.ndarray) -> int:
    """Of the table ``rows``, the first whose constraint forbids the most (hazards plus collisions)."""

    def forbidden(row: int) -> int:
        constraint = cost_model.constraints[row]
        return len(constraint.forbids) + int(constraint.collisions)

    return max((int(r) for r in rows), key=lambda r: (forbidden(r), -r))


def _predicted_row(table: CostModel, workspace: Workspace, row: int) -> np.ndarray | None:
    """ĉ of constraint ``row`` per description, for the caption: from the run's table, or for an
    algorithm that never read ĉ, from the full table beside its embeddings if there is one."""
    if table.has_costs:
        return table.predicted_cost[row]
    try:
        full = read_cost_model(workspace, table.env_id, table.variant)
        return full.predicted_cost[full.row(table.constraint_ids[row])]
    except (UserError, KeyError):
        return None


def gif_name(panel: Panel) -> str:
    """``episode-<env>[-<n>agents].gif``, the env id made a plain file name."""
    agents = f"-{panel.n_agents}agents" if panel.n_agents != 2 else ""
    return f"episode-{panel.env.replace(':', '-').replace('.', '_')}{agents}.gif"


def render_panel_gif(run: RunData, workspace: Workspace, out: Path) -> EpisodeGif:
    """Play and write the GIF of ``run``'s panel into folder ``out`` (see the module docstring)."""

    panel, name = run.panel, gif_name(run.panel)
    try:
        restored = restore_run(run.path, workspace, build=False)
        table = restored.cost_model
        row = most_forbidding_row(table, restored.rows)
        family = "" if is_import_path(panel.env) else env_spec(panel.env).family
        steps = restored.render(
            out / name,
            row,
            EPISODE_SEED,
            predicted=_predicted_row(table, workspace, row),
            env_kwargs=GIF_ENV_OPTIONS.get(family, {}),
        )
    except UserError as error:
        return EpisodeGif(panel=panel, run=run, file=None, reason=error.message)
    return EpisodeGif(panel=panel, run=run, file=name, constraint_id=table.constraint_ids[row], steps=steps)


def episode_gifs(runs: Sequence[RunData], workspace: Workspace, out: Path) -> list[EpisodeGif]:
    """One :func:`render_panel_gif` per panel of ``runs``, in panel order."""
    return [
        render_panel_gif(shown_run([r for members in lines.values() for r in members]), workspace, out)
        for lines in group(runs).values()
    ]
