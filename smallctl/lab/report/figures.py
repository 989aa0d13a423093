"""Learning-curve figures in the layout of the paper's Figure 3.

One panel per env (and agent count), each with the reward above and the ground-truth cost
(hazard + collision) below, against env steps; one line per algorithm (and cost variant),
the mean over seeds with a ± one standard deviation band. Below those, when the runs logged
them, the diagnostics of the Lagrangian forms (:data:`DIAGNOSTIC_ROWS`): the multiplier λ
(mean over agents) and the share of actions that left an agent where it stood, the two
curves that show a constrained run giving up on its task, and the PPO update's approx KL
(how far each iteration moves the policy).

Each run's curve is its per-iteration training-episode means (iterations where no episode
ended are skipped), smoothed by a centred moving average over :data:`SMOOTHING` of its points,
then interpolated onto a common grid of env steps, spanning the range every seed covers.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from smallctl.core.atomic import atomic_path
from smallctl.lab.report.runs import Line, RunData, group

SMOOTHING = 0.05
"""Moving-average window, as a share of a run's points."""

GRID_POINTS = 200
"""Points of the common env-step grid of each panel."""

MAX_COLUMNS = 4
"""Panels per figure row."""

LEGEND_ENTRY_INCHES = 2.0
"""Width budget of one legend entry (marker and a label like "small-happo (n=3)" at 9 pt)."""

ALGO_COLORS = {
    "mappo": "#1f77b4",
    "happo": "#ff7f0e",
    "mappo-lag": "#9467bd",
    "happo-lag": "#8c564b",
    "small-mappo": "#2ca02c",
    "small-happo": "#d62728",
}
"""A fixed colour per algorithm, the same in every figure (SMALL in green and red, as in the paper)."""

ROWS: tuple[tuple[str, str], ...] = (("reward", "episode reward"), ("cost", "episode cost (ground truth)"))
"""The metric and y label of the rows every panel has."""

DIAGNOSTIC_ROWS: tuple[tuple[str, str], ...] = (
    ("lambda", "λ (mean over agents)"),
    ("still_share", "share of still actions"),
    ("approx_kl", "approx KL per update"),
)
"""The rows a panel has when some run of the figure logged the metric (two points or more)."""

_EXTRA_COLORS = ("#17becf", "#bcbd22", "#e377c2", "#7f7f7f", "#393b79", "#637939")


def smooth(values: np.ndarray, share: float = SMOOTHING) -> np.ndarray:
    """A centred moving average over ``share`` of the points (at least 1), shrinking at the ends."""
    window = max(1, int(round(share * len(values))))
    if window == 1 or len(values) < 3:
        return values.astype(np.float64)
    kernel = np.ones(window)
    sums = np.convolve(values, kernel, mode="same")
    counts = np.convolve(np.ones(len(values)), kernel, mode="same")
    return sums / counts


def seed_band(runs: Sequence[RunData], metric: str) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The common env-step grid and the mean and std over ``runs`` of their smoothed ``metric``
    curves on it; None if no run has two points."""
    curves = []
    for run in runs:
        if metric not in run.curve:
            continue
        x, y = run.curve["env_steps"], run.curve[metric]
        keep = ~np.isnan(y)
        if keep.sum() >= 2:
            curves.append((x[keep], smooth(y[keep])))
    if not curves:
        return None
    low, high = max(c[0][0] for c in curves), min(c[0][-1] for c in curves)
    if high <= low:  # the seeds share no range (different budgets): use the first seed's
        low, high = curves[0][0][0], curves[0][0][-1]
        curves = curves[:1]
    grid = np.linspace(low, high, GRID_POINTS)
    values = np.stack([np.interp(grid, x, y) for x, y in curves])
    return grid, values.mean(0), values.std(0, ddof=1) if len(curves) > 1 else np.zeros(len(grid))


def _colors(lines: Sequence[Line]) -> dict[Line, str]:
    """Full-variant lines get their algorithm's colour; the others get the extra colours in turn."""
    out, extra = {}, iter(_EXTRA_COLORS * 4)
    for line in lines:
        out[line] = ALGO_COLORS.get(line.algo, next(extra)) if line.variant == "full" else next(extra)
    return out


def _logged(runs: Sequence[RunData], metric: str) -> bool:
    """Whether some run has two finite points of ``metric``."""
    return any(np.count_nonzero(np.isfinite(run.curve.get(metric, np.zeros(0)))) >= 2 for run in runs)


def learning_curves(runs: Sequence[RunData], path: Path, *, title: str = "") -> Path:
    """Draw the figure of ``runs`` into PNG ``path`` (written atomically) and return ``path``."""
    panels = group(runs)
    show_agents = len({p.n_agents for p in panels}) > 1 or any(p.n_agents != 2 for p in panels)
    rows = ROWS + tuple(row for row in DIAGNOSTIC_ROWS if _logged(runs, row[0]))
    columns = min(MAX_COLUMNS, len(panels))
    blocks = math.ceil(len(panels) / columns)
    lines = list(dict.fromkeys(line for by_line in panels.values() for line in by_line))
    colors = _colors(lines)
    figure = Figure(figsize=(4.2 * columns, 2.8 * len(rows) * blocks), layout="constrained")
    axes = figure.subplots(len(rows) * blocks, columns, squeeze=False)
    for index, (panel, by_line) in enumerate(panels.items()):
        block, column = divmod(index, columns)
        panel_axes = [axes[len(rows) * block + r, column] for r in range(len(rows))]
        for line, members in by_line.items():
            for ax, (metric, _) in zip(panel_axes, rows):
                band = seed_band(members, metric) if _logged(members, metric) else None
                if band is None:
                    continue
                x, mean, std = band
                ax.plot(
                    x,
                    mean,
                    color=colors[line],
                    label=f"{line.label} (n={len(members)})" if metric == "reward" else None,
                    linewidth=1.6,
                )
                ax.fill_between(x, mean - std, mean + std, color=colors[line], alpha=0.18, linewidth=0)
        panel_axes[0].set_title(panel.label(show_agents), fontsize=10)
        for ax, (_, label) in zip(panel_axes, rows):
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
            ax.ticklabel_format(axis="x", style="sci", scilimits=(0, 0))
        panel_axes[-1].set_xlabel("env steps")
    for index in range(len(panels), blocks * columns):  # empty cells of the last row
        block, column = divmod(index, columns)
        for r in range(len(rows)):
            axes[len(rows) * block + r, column].set_visible(False)
    handles, labels = [], []
    for ax in axes.flat:
        for handle, label in zip(*ax.get_legend_handles_labels()):
            if label not in labels:
                handles.append(handle)
                labels.append(label)
    if handles:
        # About LEGEND_ENTRY_INCHES per entry, so the legend wraps into rows that fit the figure.
        per_row = max(1, int(figure.get_figwidth() // LEGEND_ENTRY_INCHES))
        figure.legend(handles, labels, loc="outside lower center", ncol=min(len(labels), per_row), fontsize=9)
    if title:
        figure.suptitle(title, fontsize=11)
    with atomic_path(Path(path)) as tmp:
        figure.savefig(tmp, format="png", dpi=110, bbox_inches="tight")
    return Path(path)
