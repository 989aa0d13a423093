"""The sweep's live progress table (rich): runs done, running, failed, env steps and the ETA."""

from __future__ import annotations

from rich.console import Group, RenderableType
from rich.table import Table

from smallctl.lab.sweep.scheduler import Snapshot
from smallctl.lab.sweep.state import COMPLETE, FAILED, INTERRUPTED, PENDING, RUNNING


def duration(seconds: float | None) -> str:
    """``1h02m``, ``3m05s`` or ``42s``; ``-`` for None."""
    if seconds is None:
        return "-"
    seconds = int(round(seconds))
    hours, rest = divmod(seconds, 3600)
    minutes, secs = divmod(rest, 60)
    return f"{hours}h{minutes:02d}m" if hours else f"{minutes}m{secs:02d}s" if minutes else f"{secs}s"


def compact(count: float) -> str:
    """``950``, ``16.8k``, ``1.2M``."""
    for size, suffix in ((1e9, "G"), (1e6, "M"), (1e3, "k")):
        if abs(count) >= size:
            return f"{count / size:.3g}{suffix}"
    return f"{count:.0f}"


def _number(value: float | None, digits: int = 2) -> str:
    return "-" if value is None else f"{value:,.{digits}f}"


def render(snapshot: Snapshot, title: str) -> RenderableType:
    """The progress of a sweep: one summary row (``stopped`` counts interrupted runs), then one row per running run."""
    counts = snapshot.counts
    heading = f"{title}, {duration(snapshot.elapsed)} elapsed" + (" [yellow](stopping)[/]" if snapshot.stopping else "")
    summary = Table(title=heading, title_justify="left")
    for column in ("runs", "done", "running", "pending", "stopped", "failed", "env steps", "ETA"):
        summary.add_column(column, justify="right")
    done_share = snapshot.env_steps / snapshot.total if snapshot.total else 0.0
    summary.add_row(
        str(sum(counts.values())),
        f"[green]{counts[COMPLETE]}[/]",
        str(counts[RUNNING]),
        str(counts[PENDING]),
        str(counts[INTERRUPTED]),
        f"[red]{counts[FAILED]}[/]" if counts[FAILED] else "0",
        f"{compact(snapshot.env_steps)}/{compact(snapshot.total)} {done_share:.0%}",
        duration(snapshot.eta),
    )
    if not snapshot.running:
        return summary
    running = Table(show_edge=False, box=None, pad_edge=False)
    for column, justify in (
        ("running run", "left"),
        ("attempt", "right"),
        ("env steps", "right"),
        ("steps/s", "right"),
        ("reward", "right"),
        ("cost", "right"),
    ):
        running.add_column(column, justify=justify, overflow="fold")  # type: ignore[arg-type]
    for run in snapshot.running:
        share = run.env_steps / run.total if run.total else 0.0
        running.add_row(
            run.key.rsplit("__", 1)[0],
            str(run.attempt),
            f"{compact(run.env_steps)} {share:.0%}",
            _number(run.steps_per_second, 0),
            _number(run.reward),
            _number(run.cost),
        )
    return Group(summary, running)
