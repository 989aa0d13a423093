"""``report.md``: the commands and commit that made it, the claims' verdicts, the figure and the tables."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from smallctl.lab.report.claims import Claim
from smallctl.lab.report.figures import SMOOTHING
from smallctl.lab.report.runs import SweepInfo
from smallctl.lab.report.tables import TextTable

if TYPE_CHECKING:
    from smallctl.lab.report.episodes import EpisodeGif


SWEEP_TIME = "Sweep time:"
"""What starts the header line giving a sweep's wall time."""
TRAINING_TIME = "Training time:"
"""What starts the header line giving the runs' training time, summed (read back by
:mod:`smallctl.lab.report.readme_table`)."""


@dataclass(frozen=True)
class ReportContent:
    """Everything ``report.md`` shows.

    Attributes:
        title: The heading.
        command: The ``smallctl report`` command line.
        commit: The git commit the report was made at.
        sweeps: The sweeps reported on (their commands, commits, notes and unfinished runs).
        runs: How many complete runs the numbers come from.
        steps: The env steps per run those runs were given: one figure, or the fewest and most.
        training_minutes: Their training iterations' wall time, summed over the runs.
        claims: The claims' tests.
        figure: File name of the learning-curve PNG (beside report.md), or None.
        results: The final-evaluation table.
        ablations: Tables in the layout of Table 1.
        cost_model: The cost-model accuracy table, or None.
        reference: The scripted reference's reward and cost per env, or None.
        untested: Names of claims these runs cannot test.
        episodes: One episode GIF per panel (or why there is none).
    """

    title: str
    command: str
    commit: str
    sweeps: Sequence[SweepInfo]
    runs: int
    steps: tuple[int, ...]
    training_minutes: float
    claims: Sequence[Claim]
    figure: str | None
    results: TextTable
    ablations: Sequence[TextTable] = ()
    cost_model: TextTable | None = None
    reference: TextTable | None = None
    untested: Sequence[str] = field(default_factory=tuple)
    episodes: Sequence[EpisodeGif] = ()


def _header(content: ReportContent) -> list[str]:
    out = [f"# {content.title}", ""]
    for sweep in content.sweeps:
        launch = sweep.launch
        out.append(
            f"- Sweep: `{launch.get('command', 'unknown')}` (commit `{launch.get('commit', 'unknown')}`, "
            f"{launch.get('executor', 'unknown executor')})"
        )
    out.append(f"- Report: `{content.command}` (commit `{content.commit}`)")
    for sweep in content.sweeps:
        spec = sweep.launch.get("spec", {})
        budget = f"budget `{spec.get('budget', '?')}`: {spec.get('steps', 0):,} env steps per run"
        own_steps = [
            f"{env} {own['steps']:,}" for env, own in spec.get("per_env", {}).items() if own.get("steps") is not None
        ]
        if own_steps:
            budget += f" ({', '.join(own_steps)})"
        out.append(
            f"- {spec.get('paper') or spec.get('name', sweep.path.name)}, {budget}"
            + (f". {spec['note']}" if spec.get("note") else "")
        )
        if "seconds" in sweep.launch:
            out.append(
                f"- {SWEEP_TIME} {sweep.launch['seconds'] / 60:.1f} min "
                f"({sweep.launch.get('executor', 'unknown executor')}; "
                "the sweep's last invocation that ran or reused runs, from its start to its last run's end, "
                "building missing cost tables included)"
            )
        reused = sweep.launch.get("reused") or {}
        if reused:
            sources = ", ".join(f"`{name}`" for name in sorted(set(reused.values())))
            out.append(
                f"- {len(reused)} of its runs were trained by sweep {sources} and copied in (the same config, "
                "hence the same "
                "run key); the sweep time leaves their training out"
            )
    out.append(
        f"- {TRAINING_TIME} {content.training_minutes:.1f} min, the wall time of every run's training iterations "
        "summed over the runs, whichever sweep or invocation trained them (evaluations and cost tables left out; "
        "divide by the workers for a sweep's time)"
    )
    steps = "–".join(f"{n:,}" for n in content.steps)
    out += [
        "",
        f"Numbers come from {content.runs} complete runs of {steps} env steps. Tables and claims use each run's "
        "final evaluation (the trainer's deterministic episodes on the test-split constraints, never trained on, "
        "after its last iteration), as mean ± sample std over seeds. Costs are ground-truth episode costs "
        "(the env's total: hazards, vases, collisions, as far as the episode's constraint forbids them).",
        "",
    ]
    return out


def _claims(content: ReportContent) -> list[str]:
    out = ["## The paper's claims", ""]
    if not content.claims:
        return out + ["These runs test none of the paper's claims.", ""]
    verdicts = TextTable(
        "", ("claim", "verdict", "rule"), tuple((c.statement, f"**{c.verdict}**", c.rule) for c in content.claims)
    )
    out += [verdicts.markdown(), ""]
    for claim in content.claims:
        rows = tuple(
            (c.where, f"{c.subject} vs {c.reference}", c.numbers, "yes" if c.held else "no", c.limits)
            for c in claim.comparisons
        )
        columns = ("where", "compared", "numbers", "holds", "what limits it")
        out += [f"### {claim.name}: {claim.verdict}", "", TextTable("", columns, rows).markdown(), ""]
    if content.untested:
        out += [f"Not testable from these runs: {', '.join(content.untested)}.", ""]
    return out


def _episodes(content: ReportContent) -> list[str]:
    if not content.episodes:
        return []
    out = [
        "## One episode per env",
        "",
        "A deterministic episode of one run per env, at its newest checkpoint, under the test constraint that forbids "
        "the most. The band under each frame gives the constraint, the step and each agent's ground-truth and "
        "predicted cost so far; a red border and a red line mark the agent that violates the constraint on that frame.",
        "",
    ]
    for episode in content.episodes:
        run, label = episode.run, episode.panel.label(episode.panel.n_agents != 2)
        if episode.file is None:
            out += [f"- {label}: no GIF ({episode.reason}).", ""]
            continue
        out += [
            f"{label}: {run.line.label}, seed {run.seed}, constraint `{episode.constraint_id}`, {episode.steps} steps.",
            "",
            f"![{label}: one episode of {run.line.label}]({episode.file})",
            "",
        ]
    return out


def _unfinished(content: ReportContent) -> list[str]:
    rows = [(s.path.name, r) for s in content.sweeps for r in s.not_complete()]
    if not rows:
        return []
    table = TextTable(
        "",
        ("sweep", "run", "status", "reason"),
        tuple((sweep, r["key"], r["status"], r.get("error") or "") for sweep, r in rows),
    )
    return ["## Runs left out (not complete)", "", table.markdown(), ""]


def _results_caption(results: TextTable) -> list[str]:
    """What the final-evaluation table's less obvious columns mean, for those it has, and why a table
    of runs has no timeouts column (only goal envs' runs lack them)."""
    notes = []
    if "reward ÷ reference" in results.headers:
        notes.append(
            "*reward ÷ reference* is the mean reward over seeds divided by the scripted reference's on the same "
            "env (table below)."
        )
    if "timeouts" in results.headers:
        notes.append(
            "*timeouts* is the share of the deterministic test episodes that reach the env's step limit before "
            "every agent is done; it is n/a on envs whose episodes always run to the limit (goal)."
        )
    elif results.rows:
        notes.append(
            "There is no *timeouts* column: these envs' episodes always run to the step limit (a reached goal "
            "respawns), so no episode times out."
        )
    return [" ".join(notes), ""] if notes else []


def render_report(content: ReportContent) -> str:
    """The Markdown text of ``report.md``."""
    out = _header(content) + _claims(content)
    if content.figure:
        out += [
            "## Learning curves",
            "",
            f"![Reward and ground-truth cost against env steps]({content.figure})",
            "",
            f"Training episodes' reward and cost per iteration, smoothed by a moving average over {SMOOTHING:.0%} "
            "of each "
            "run's points; lines are means over seeds, bands ± one standard deviation.",
            "",
        ]
    out += [f"## {content.results.title}", "", content.results.markdown(), "", *_results_caption(content.results)]
    if content.reference is not None:
        out += [f"## {content.reference.title}", "", content.reference.markdown(), ""]
    for table in content.ablations:
        out += [f"## {table.title}", "", table.markdown(), ""]
    if content.cost_model is not None:
        out += [f"## {content.cost_model.title}", "", content.cost_model.markdown(), ""]
    out += _episodes(content)
    out += _unfinished(content)
    return "\n".join(out).rstrip() + "\n"
