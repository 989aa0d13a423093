"""Reading what a report is made of: run folders, sweep folders, and mean ± std over seeds.

A run is grouped by *panel* (env and agent count: one panel per env in the figures) and by
*line* (algorithm and cost-table variant: one line per algorithm). Its seeds are aggregated.

Two kinds of numbers come from a run:

- its **learning curve**, from ``metrics.parquet``: per iteration, the mean reward and
  ground-truth cost (the env's total: hazards, vases, collisions) of the training episodes
  that ended in it;
- its **final evaluation**, from ``eval.parquet``: the means of the deterministic episodes the
  trainer played on the ``eval_split`` (``test``: constraints never trained on) after its last
  iteration. Tables and claims use these.
"""

from __future__ import annotations

import json
import math
import re
import warnings
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq

from smallctl.core.constraint import COST_PARTS
from smallctl.core.errors import ArtifactError
from smallctl.envs.registry import env_spec

CURVE_COLUMNS: tuple[str, ...] = (
    "reward",
    "cost",
    *COST_PARTS,
    "cost_predicted",
    "still_share",
    "approx_kl",
    "clipfrac",
)
PER_AGENT_CURVES: tuple[str, ...] = ("lambda", "penalty_ratio", "training_cost")
"""Diagnostics logged once per agent (``lambda_0``, ``lambda_1``, ...): a run's curve holds
their mean over agents under the bare name (NaN for runs without multipliers)."""
FINAL_METRICS: tuple[str, ...] = ("reward", "cost", *COST_PARTS, "cost_predicted", "violation_rate", "length")
"""The final-evaluation means of a run (those its ``eval.parquet`` has), and ``timeouts`` where
its episodes can end before the step limit (:func:`ends_early`)."""


def ends_early(env: str) -> bool:
    """Whether ``env``'s episodes end when the team is done (grid: every agent at its goal), so
    that an episode reaching the step limit is a timeout. Goal episodes always run to the limit
    (a reached goal respawns), so they have no timeouts; ``module:factory`` envs are assumed to
    end early."""
    return True if ":" in env else env_spec(env).family == "grid"


def total_cost(values: dict[str, Any]) -> Any:
    """The ground-truth cost of a metrics or episode row: its ``cost`` column, or, in runs
    written before that column existed, the sum of the parts it has."""
    if "cost" in values:
        return values["cost"]
    return sum(values[part] for part in COST_PARTS if part in values)


@dataclass(frozen=True)
class Panel:
    """One env (and agent count): one panel of the figures.

    Attributes:
        env: Env id.
        n_agents: Agent count.
    """

    env: str
    n_agents: int

    def label(self, show_agents: bool) -> str:
        """``env`` or ``env, 4 agents``."""
        return f"{self.env}, {self.n_agents} agents" if show_agents else self.env


@dataclass(frozen=True)
class Line:
    """One algorithm (and cost-table variant): one line of the figures.

    Attributes:
        algo: Algorithm.
        variant: Cost-table variant.
    """

    algo: str
    variant: str

    @property
    def label(self) -> str:
        """``algo`` or ``algo [variant]``."""
        return self.algo if self.variant == "full" else f"{self.algo} [{self.variant}]"


@dataclass(frozen=True)
class RunData:
    """One run folder, read.

    Attributes:
        path: The run folder.
        panel: Its env and agent count.
        line: Its algorithm and variant.
        seed: Its seed.
        config: Its resolved training config (``config.json``'s ``train``).
        curve: Per-iteration columns: ``env_steps`` and those of :data:`CURVE_COLUMNS` the
            run logged, ``cost`` always (NaN in iterations where no training episode ended),
            and the mean over agents of each of :data:`PER_AGENT_CURVES` it logged.
        final: Its final evaluation's means (:data:`FINAL_METRICS`, with ``timeouts`` when its
            env's episodes can end early and its ``config.json`` records the step limit), or
            None if it has none.
        final_episodes: Episodes behind ``final``.
        training_seconds: Wall time of its training iterations, summed (``metrics.parquet``'s
            ``seconds``; evaluations left out, 0 for runs that did not log it). A resumed
            run's iterations count once.
    """

    path: Path
    panel: Panel
    line: Line
    seed: int
    config: dict[str, Any]
    curve: dict[str, np.ndarray]
    final: dict[str, float] | None
    final_episodes: int
    training_seconds: float = 0.0


def read_rows(path: Path) -> list[dict[str, Any]]:
    """The rows of Parquet file ``path`` (empty if it does not exist)."""
    if not path.is_file():
        return []
    try:
        return pq.read_table(path).to_pylist()
    except OSError as error:
        raise ArtifactError(
            f"{path} is unreadable ({error.__class__.__name__})", "rerun or resume the run that wrote it"
        ) from None


def final_evaluation(
    eval_rows: Sequence[dict[str, Any]], max_steps: int | None = None
) -> tuple[dict[str, float] | None, int]:
    """The means of the training-time evaluation at the last evaluated iteration, and its episode
    count; with ``max_steps``, also ``timeouts``: the share of those episodes that lasted
    ``max_steps`` steps."""
    rows = [r for r in eval_rows if r.get("origin") == "train"]
    if not rows:
        return None, 0
    last = max(r["iteration"] for r in rows)
    episodes = [r for r in rows if r["iteration"] == last]
    means = {name: float(np.mean([r[name] for r in episodes])) for name in FINAL_METRICS if name in episodes[0]}
    means["cost"] = float(total_cost(means))
    if max_steps is not None and "length" in episodes[0]:
        means["timeouts"] = float(np.mean([r["length"] >= max_steps for r in episodes]))
    return means, len(episodes)


def load_run(path: Path) -> RunData:
    """Read run folder ``path``; a folder without ``config.json`` is an ArtifactError."""
    path = Path(path)
    try:
        described = json.loads((path / "config.json").read_text(encoding="utf-8"))
        config = described["train"]
    except (OSError, json.JSONDecodeError, KeyError):
        raise ArtifactError(
            f"{path} is not a training run (no readable config.json)",
            "pass run folders made by 'smallctl train' or sweep folders",
        ) from None
    metrics = read_rows(path / "metrics.parquet")
    curve = {"env_steps": np.array([r["env_steps"] for r in metrics], dtype=np.float64)}
    for name in CURVE_COLUMNS:
        if not metrics or name in metrics[0]:
            curve[name] = np.array([r[name] for r in metrics], dtype=np.float64)
    curve["cost"] = total_cost(curve) if metrics else np.zeros(0)
    for name in PER_AGENT_CURVES:
        columns = sorted(k for k in (metrics[0] if metrics else {}) if re.fullmatch(rf"{name}_\d+", k))
        if columns:
            values = np.array([[r[k] for k in columns] for r in metrics], dtype=np.float64)
            with np.errstate(all="ignore"), warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN rows (no multipliers) stay NaN
                curve[name] = np.nanmean(values, axis=1)
    max_steps = described.get("env", {}).get("max_steps") if ends_early(config["env"]) else None
    final, episodes = final_evaluation(read_rows(path / "eval.parquet"), max_steps)
    return RunData(
        path=path,
        panel=Panel(config["env"], int(config["n_agents"])),
        line=Line(config["algo"], config.get("cost_variant", "full")),
        seed=int(config["seed"]),
        config=config,
        curve=curve,
        final=final,
        final_episodes=episodes,
        training_seconds=float(sum({r["iteration"]: r.get("seconds") or 0.0 for r in metrics}.values())),
    )


@dataclass(frozen=True)
class SweepInfo:
    """A sweep folder's ``sweep.json``, as a report needs it.

    Attributes:
        path: The sweep folder.
        launch: The spec, command, commit and executor of its latest invocation.
        runs: Its run records (key, axes, status, error, run_dir, ...).
    """

    path: Path
    launch: dict[str, Any]
    runs: list[dict[str, Any]] = field(default_factory=list)

    @property
    def workspace(self) -> Path:
        """The workspace the sweep lives in (``<workspace>/sweeps/<name>``)."""
        return self.path.parent.parent

    def not_complete(self) -> list[dict[str, Any]]:
        """The records of runs that are not complete."""
        return [r for r in self.runs if r["status"] != "complete"]


def read_sweep(path: Path) -> SweepInfo:
    """Read ``path/sweep.json``."""
    try:
        data = json.loads((Path(path) / "sweep.json").read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as error:
        raise ArtifactError(
            f"{path}/sweep.json is unreadable ({error.__class__.__name__})", "rerun the sweep to rewrite it"
        ) from None
    return SweepInfo(path=Path(path), launch=data.get("launch", {}), runs=list(data.get("runs", [])))


def collect(paths: Iterable[Path]) -> tuple[list[RunData], list[SweepInfo]]:
    """The complete runs of every sweep folder and every run folder in ``paths`` (each once)."""
    runs: dict[Path, RunData] = {}
    sweeps: list[SweepInfo] = []
    for path in map(Path, paths):
        if (path / "sweep.json").is_file():
            sweep = read_sweep(path)
            sweeps.append(sweep)
            folders = [path / "runs" / r["key"] for r in sweep.runs if r["status"] == "complete"]
        elif (path / "config.json").is_file():
            folders = [path]
        else:
            raise ArtifactError(
                f"{path} is neither a run folder nor a sweep folder",
                "pass folders holding config.json (runs) or sweep.json (sweeps), e.g. "
                "smallctl-workspace/sweeps/grid-quick",
            )
        for folder in folders:
            runs.setdefault(folder.resolve(), load_run(folder))
    return list(runs.values()), sweeps


@dataclass(frozen=True)
class Stat:
    """Mean ± sample standard deviation over seeds.

    Attributes:
        mean: Mean over seeds.
        std: Sample standard deviation over seeds (0 for one seed).
        n: Number of seeds.
    """

    mean: float
    std: float
    n: int

    @classmethod
    def of(cls, values: Sequence[float]) -> Stat:
        values = [v for v in values if not math.isnan(v)]
        if not values:
            return cls(math.nan, math.nan, 0)
        return cls(float(np.mean(values)), float(np.std(values, ddof=1)) if len(values) > 1 else 0.0, len(values))

    def __str__(self) -> str:
        return "n/a" if self.n == 0 else f"{self.mean:.2f} ± {self.std:.2f}"


def group(runs: Sequence[RunData]) -> dict[Panel, dict[Line, list[RunData]]]:
    """The runs by panel, then by line, in first-seen order (seeds sorted)."""
    out: dict[Panel, dict[Line, list[RunData]]] = {}
    for run in runs:
        out.setdefault(run.panel, {}).setdefault(run.line, []).append(run)
    for lines in out.values():
        for members in lines.values():
            members.sort(key=lambda r: r.seed)
    return out


def final_stat(runs: Sequence[RunData], metric: str) -> Stat:
    """``metric`` of the runs' final evaluations, mean ± std over the runs (seeds) that logged it."""
    return Stat.of([r.final[metric] for r in runs if r.final is not None and metric in r.final])
