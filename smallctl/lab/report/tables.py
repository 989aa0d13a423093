"""The report's tables: final evaluation per algorithm, and the ablations in the layout of Table 1.

Every number is a run's final evaluation (see :mod:`smallctl.lab.report.runs`), mean ± sample
standard deviation over seeds. Tables are plain (headers, rows) of strings, rendered as
Markdown for the report and written as CSV beside it.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from smallctl.core.atomic import atomic_path
from smallctl.core.constraint import COST_PARTS, cost_part_name
from smallctl.envs.policies import Policy
from smallctl.lab.reference import play_reference
from smallctl.lab.report.runs import Panel, RunData, final_stat, group

if TYPE_CHECKING:
    from smallctl.lab.reference import ReferenceResult

ABLATION_ROWS: tuple[tuple[str, str], ...] = (
    ("no-finetune", "w/o Fine-tuning"),
    ("no-condense", "w/o Decoder"),
    ("no-descriptor", "w/o Descriptor"),
    ("no-verify", "w/o v"),
)
"""Table 1's ablation rows, in its order, and the cost-table variant each one is.

The paper's decoder LLM condenses the constraint (l → l_c); its "w/o Decoder" row is our
``no-condense`` (the encoder then embeds the raw constraint). "w/o v" drops the Yes/No
verification: our ``no-verify`` (ĉ = sim).
"""

PAPER_TABLE1: dict[str, tuple[float, float]] = {
    "no-finetune": (6.33, 10.45),
    "no-condense": (12.50, 10.75),
    "no-descriptor": (7.89, 9.62),
    "no-verify": (5.12, 4.78),
    "full": (11.62, 5.82),
}
"""The paper's Table 1 means (reward, cost): SMALL-HAPPO on Goal(Ant) Easy with 2 agents."""


@dataclass(frozen=True)
class TextTable:
    """A table of strings.

    Attributes:
        title: What it shows.
        headers: Column names.
        rows: Cells, row by row.
    """

    title: str
    headers: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]

    def markdown(self) -> str:
        """The table as GitHub Markdown."""

        def line(cells: Sequence[str]) -> str:
            return "| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |"

        return "\n".join([line(self.headers), line(["---"] * len(self.headers)), *(line(r) for r in self.rows)])

    def write_csv(self, path: Path) -> Path:
        """Write the table as CSV (atomically); return ``path``."""
        with atomic_path(Path(path)) as tmp:
            with open(tmp, "w", newline="", encoding="utf-8") as handle:
                writer = csv.writer(handle)
                writer.writerow(self.headers)
                writer.writerows(self.rows)
        return Path(path)


_RESULT_COLUMNS = {
    "reward": "reward",
    "cost": "cost",
    **{part: f"{cost_part_name(part)} cost" for part in COST_PARTS},
    "cost_predicted": "predicted cost",
    "violation_rate": "violation rate",
    "timeouts": "timeouts",
}


def results_table(runs: Sequence[RunData], references: Mapping[Panel, ReferenceResult] | None = None) -> TextTable:
    """Final evaluation of every (panel, line): reward (and, where the panel has a scripted
    reference in ``references``, the mean reward as a fraction of the reference's), ground-truth
    cost and its parts, ĉ, violation rate, and the share of episodes that timed out (envs whose
    episodes end early)."""
    references = references or {}
    metrics = [m for m in _RESULT_COLUMNS if any(r.final is not None and m in r.final for r in runs)]
    rows = []
    for panel, by_line in group(runs).items():
        reference = references.get(panel)
        for line, members in by_line.items():
            cells = [str(final_stat(members, m)) for m in metrics]
            if references:
                cells.insert(1, _fraction(final_stat(members, "reward").mean, reference))
            rows.append((panel.env, str(panel.n_agents), line.label, str(len(members)), *cells))
    headers = [_RESULT_COLUMNS[m] for m in metrics]
    if references:
        headers.insert(1, "reward ÷ reference")
    return TextTable(
        title="Final evaluation (test-split constraints), mean ± std over seeds",
        headers=("env", "agents", "algorithm", "seeds", *headers),
        rows=tuple(rows),
    )


def _fraction(reward: float, reference: ReferenceResult | None) -> str:
    """``reward`` as a multiple of the reference's reward (``0.91×``), or ``n/a`` without one."""
    if reference is None or reference.reward <= 0 or math.isnan(reward):
        return "n/a"
    return f"{reward / reference.reward:.2f}×"


def variant_label(variant: str, algo: str) -> str:
    """Table 1's name of a variant: ``w/o Fine-tuning``, ``w/o v, w/o Decoder``, or the algorithm for ``full``."""
    if variant == "full":
        return algo.upper()
    names = dict(ABLATION_ROWS)
    return ", ".join(names.get(part, f"w/o {part}") for part in variant.split("+"))


def ablation_tables(runs: Sequence[RunData]) -> list[TextTable]:
    """One Table 1 per (panel, algorithm) that has runs of several variants: Table 1's rows
    first in its order, then any other variant, the full method last; the paper's numbers beside."""
    tables = []
    for panel, by_line in group(runs).items():
        by_algo: dict[str, dict[str, list[RunData]]] = {}
        for line, members in by_line.items():
            by_algo.setdefault(line.algo, {})[line.variant] = members
        for algo, variants in by_algo.items():
            if len(variants) < 2:
                continue
            known = [v for v, _ in ABLATION_ROWS if v in variants]
            order = (
                known
                + [v for v in variants if v not in known and v != "full"]
                + (["full"] if "full" in variants else [])
            )
            rows = []
            for variant in order:
                members = variants[variant]
                paper = PAPER_TABLE1.get(variant) if algo == "small-happo" else None
                rows.append(
                    (
                        variant_label(variant, algo),
                        str(final_stat(members, "reward")),
                        str(final_stat(members, "cost")),
                        str(len(members)),
                        f"{paper[0]:.2f}" if paper else "",
                        f"{paper[1]:.2f}" if paper else "",
                    )
                )
            tables.append(
                TextTable(
                    title=(
                        f"Ablations of {algo} on {panel.env} with {panel.n_agents} agents "
                        "(layout of the paper's Table 1)"
                    ),
                    headers=(
                        "Ablations",
                        "Reward",
                        "Cost",
                        "seeds",
                        "paper reward (Ant Easy)",
                        "paper cost (Ant Easy)",
                    ),
                    rows=tuple(rows),
                )
            )
    return tables


def panel_references(
    runs: Sequence[RunData], episodes: int = 20, seed: int = 0, policy: Policy = "scripted"
) -> dict[Panel, ReferenceResult]:
    """``policy`` played (:func:`smallctl.lab.reference.play_reference`) on every panel of ``runs``
    on a registered grid or goal env (``module:factory`` envs have none): with ``scripted``,
    the yardstick beside the learners' numbers; with ``random``, the floor under them.
    Its episodes draw the test-split constraints, as the runs' final evaluations do."""

    return {
        panel: play_reference(panel.env, episodes=episodes, seed=seed, n_agents=panel.n_agents, policy=policy)
        for panel in dict.fromkeys(run.panel for run in runs)
        if ":" not in panel.env
    }


def reference_table(
    references: Mapping[Panel, ReferenceResult], floors: Mapping[Panel, ReferenceResult] | None = None
) -> TextTable | None:
    """The scripted references' reward and cost per panel, and beside them a random policy's
    (``floors``, on the same episodes) where given; None when there are no references."""
    if not references:
        return None
    floors = floors or {}
    rows = []
    for panel, r in references.items():
        floor = floors.get(panel)
        random_cells = (f"{floor.reward:.3f}", f"{floor.cost:.3f}") if floor else ("n/a", "n/a")
        rows.append((panel.env, str(panel.n_agents), f"{r.reward:.3f}", f"{r.cost:.3f}", *random_cells))
    first = next(iter(references.values()))
    title = (
        "Scripted reference (shortest route the episode's constraint allows) and a random policy; "
        f"{len(first.episodes)} test-split episodes, seed {first.seed}"
    )
    headers = ("env", "agents", "reward", "cost", "random policy's reward", "random policy's cost")
    return TextTable(title, headers, tuple(rows))
