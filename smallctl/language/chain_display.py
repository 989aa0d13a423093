"""What a build of the language chain shows: one announcement with a time estimate, one progress bar per stage.

When the resolver (:mod:`smallctl.language.pipeline`) must build stages that are missing, it first
prints, e.g.::

    building the grid language chain first (encoder, labeler, verifier, condensed forms,
    embeddings, cost table): about 4 minutes on this machine (measured in this workspace);
    later runs reuse it

with the estimate of :mod:`smallctl.language.stage_times` (saying when it is a reference machine's
figure instead), and then shows a rich progress bar for each stage while it runs: driven by
the stage's own progress (training steps, Yes/No answers) where it reports one, else a
pulsing bar with the elapsed time against the stage's estimate.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TaskID, TextColumn, TimeElapsedColumn

from smallctl.language.stage_times import Estimate

LABELS: dict[str, str] = {
    "corpus": "finetune corpus",
    "encoder": "encoder",
    "labeler": "labeler",
    "verifier": "verifier",
    "raw_verifier": "raw verifier",
    "condensed": "condensed forms",
    "embeddings": "embeddings",
    "cost_table": "cost table",
}
"""How the announcement and the bars name each stage."""


def _steps(done: int, total: int, loss: float) -> tuple[int, int, str]:
    return done, total, f"loss {loss:.4f}"


PROGRESS_ARGUMENTS: dict[str, Callable[..., tuple[int, int, str]]] = {
    "encoder": lambda what, done, total, loss: _steps(done, total, loss),
    "labeler": _steps,
    "verifier": _steps,
    "raw_verifier": _steps,
    "cost_table": lambda what, done, total: (done, total, f"{what} answers"),
}
"""Per stage that reports progress: its callback's arguments as (done, total, a note)."""


def duration(seconds: float) -> str:
    """``"about 40 seconds"``, ``"about 1 minute"``, ``"about 4 minutes"``."""
    if seconds < 90:
        return f"about {max(10, round(seconds / 10) * 10):.0f} seconds"
    minutes = round(seconds / 60)
    return f"about {minutes} minute{'s' if minutes != 1 else ''}"


def announcement(family: str, estimate: Estimate) -> str:
    """The line said before building the stages of ``estimate`` (their names, the time, and
    where the figure comes from)."""
    names = stage_list(list(estimate.seconds))
    if estimate.measured == frozenset(estimate.seconds):
        source = "on this machine (measured in this workspace)"
    elif not estimate.measured:
        source = (
            "on a 2-core machine like the reference one (no stage has been built in this workspace yet, "
            "so this is that machine's cold build; later estimates use this machine's)"
        )
    else:
        source = (
            f"({len(estimate.measured)} of the {len(estimate.seconds)} stages measured in this workspace, "
            "the others from a 2-core reference machine's cold build)"
        )
    return (
        f"building the {family} language chain first ({names}): {duration(estimate.total)} {source}; "
        "later runs reuse it"
    )


class ChainDisplay:
    """The progress bars of one chain build; does nothing without a console.

    Args:
        console: Where to show them, or None.
    """

    def __init__(self, console: Console | None) -> None:
        self._progress = (
            None
            if console is None
            else Progress(
                TextColumn("[bold]{task.description}"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("{task.fields[note]}"),
                TimeElapsedColumn(),
                console=console,
                transient=True,
            )
        )
        self._tasks: dict[str, TaskID] = {}
        self._totals: dict[str, int] = {}

    def __enter__(self) -> ChainDisplay:
        if self._progress is not None:
            self._progress.start()
        return self

    def __exit__(self, *exc: object) -> None:
        if self._progress is not None:
            self._progress.stop()

    def start(
        self, stage: str, where: str, expected: float | None, passthrough: Callable[..., None] | None
    ) -> Callable[..., None] | None:
        """Show the bar of ``stage`` of ``where`` (an env family or env id), with its expected
        seconds if known; return the progress callback to give the stage (which also calls
        ``passthrough``, the caller's own), or ``passthrough`` without a console."""
        if self._progress is None:
            return passthrough
        note = f"expected {duration(expected)}" if expected is not None else ""
        task = self._progress.add_task(f"{where} {LABELS.get(stage, stage)}", total=None, note=note)
        self._tasks[stage] = task
        progress, unpack, totals = self._progress, PROGRESS_ARGUMENTS.get(stage), self._totals

        def report(*args: Any) -> None:
            if unpack is not None:
                done, total, text = unpack(*args)
                totals[stage] = total
                progress.update(task, completed=done, total=total, note=text)
            if passthrough is not None:
                passthrough(*args)

        return report

    def finish(self, stage: str) -> None:
        """Mark ``stage``'s bar complete."""
        if self._progress is not None and stage in self._tasks:
            total = self._totals.get(stage, 1)
            self._progress.update(self._tasks[stage], total=total, completed=total)


def stage_list(names: Sequence[str]) -> str:
    """The stages' display names, joined by commas."""
    return ", ".join(LABELS.get(name, name) for name in names)
