"""The README's results table, made from the committed reports rather than typed by hand.

Each ``docs/results/<name>/report.md`` gives one row, read back from the lines
:mod:`smallctl.lab.report.markdown` writes: the sweep command (hence the ``make`` target), how
many runs of how many env steps, the runs' training time summed over them when the report
records it, and every claim's verdict. Each report's own header names the commit it was made at, so the
README names none. :func:`update_readme` replaces the text between :data:`BEGIN` and
:data:`END` in the README with the table; ``make results-table`` runs it::

    python -m smallctl.lab.report.readme_table [README.md] [docs/results]
"""

from __future__ import annotations

import re
import sys
from dataclasses import dataclass
from pathlib import Path

from smallctl.core.atomic import atomic_path
from smallctl.core.errors import ArtifactError
from smallctl.lab.report.markdown import TRAINING_TIME

BEGIN = "<!-- results-table: made by `make results-table` from docs/results/*/report.md; do not edit by hand -->"
END = "<!-- /results-table -->"

_SWEEP = re.compile(
    r"^- Sweep: `(?P<command>[^`]*)` \(commit `(?P<commit>[0-9a-f]+|unknown)(?P<dirty> \(with uncommitted changes\))?`"
)
_BUDGET = re.compile(r", budget `(?P<budget>\w+)`: (?P<steps>[\d,]+) env steps per run(?: \((?P<per_env>[^)]*)\))?")
_RUNS = re.compile(r"^Numbers come from (?P<runs>\d+) complete runs(?: of (?P<steps>[\d,–]+) env steps)?")
_TIME = re.compile(rf"^- {re.escape(TRAINING_TIME)} (?P<minutes>[\d.]+) min")
_CLAIM = re.compile(r"^### (?P<name>\w+): (?P<verdict>.+)$")
_SPEC = re.compile(r"\bsweep (?P<spec>\S+\.toml) --budget (?P<budget>\w+)")


@dataclass(frozen=True)
class ReportRow:
    """What the README says of one report.

    Attributes:
        folder: The report's folder, relative to the README.
        command: The sweep command it was made from.
        runs: Complete runs behind its numbers.
        steps: Env steps per run: one figure, or the fewest and most (from the runs, or from the
            budget line of a report that predates the runs' figure).
        minutes: The runs' training time summed over them, or None when the report does not record it.
        claims: Each claim's name and verdict, in report order.
    """

    folder: str
    command: str
    runs: int
    steps: tuple[int, ...]
    minutes: float | None
    claims: tuple[tuple[str, str], ...]

    @property
    def target(self) -> str:
        """The ``make`` target that reruns the report, when the command names an experiment file."""
        match = _SPEC.search(self.command)
        if match is None:
            return f"`{self.command}`"
        quick = " QUICK=1" if match["budget"] == "quick" else ""
        return f"`make repro-{Path(match['spec']).stem}{quick}`"


def read_report(path: Path, base: Path) -> ReportRow:
    """The row of ``report.md`` at ``path`` (its folder shown relative to ``base``)."""
    text = path.read_text(encoding="utf-8").splitlines()
    found: dict[str, re.Match[str]] = {}
    claims = []
    for line in text:
        for key, pattern in (("sweep", _SWEEP), ("runs", _RUNS), ("time", _TIME)):
            match = pattern.match(line)
            if match and key not in found:
                found[key] = match
        budget = _BUDGET.search(line)
        if budget and "budget" not in found:
            found["budget"] = budget
        claim = _CLAIM.match(line)
        if claim:
            claims.append((claim["name"], claim["verdict"]))
    missing = [k for k in ("sweep", "budget", "runs") if k not in found]
    if missing:
        raise ArtifactError(
            f"{path} lacks the report header's {', '.join(missing)} line", "rewrite it with 'smallctl report'"
        )
    return ReportRow(
        folder=path.parent.relative_to(base).as_posix(),
        command=found["sweep"]["command"],
        runs=int(found["runs"]["runs"]),
        steps=_run_steps(found["runs"]["steps"]) if found["runs"]["steps"] else _budget_steps(found["budget"]),
        minutes=float(found["time"]["minutes"]) if "time" in found else None,
        claims=tuple(claims),
    )


def _run_steps(figures: str) -> tuple[int, ...]:
    """``1,000,000`` or ``1,000,000–1,500,000`` as ``(1000000,)`` or ``(1000000, 1500000)``."""
    return tuple(int(figure.replace(",", "")) for figure in figures.split("–"))


def _budget_steps(budget: re.Match[str]) -> tuple[int, ...]:
    """The budget line's steps per run: ``(steps,)``, or the fewest and most over its per-env figures."""
    every = [budget["steps"]] + re.findall(r" ([\d,]+)(?:,|$)", budget["per_env"] or "")
    counts = sorted({int(figure.replace(",", "")) for figure in every})
    return (counts[0],) if len(counts) == 1 else (counts[0], counts[-1])


def short_steps(steps: int) -> str:
    """``400000`` as ``400k``, ``1500000`` as ``1.5M``."""
    if steps >= 1_000_000:
        return f"{steps / 1_000_000:g}M"
    return f"{steps / 1000:g}k" if steps >= 1000 else str(steps)


def render_table(rows: list[ReportRow]) -> str:
    """The Markdown table of ``rows``."""
    lines = [
        "| target | report | runs | training time, summed over runs | claims of the paper |",
        "|---|---|---|---|---|",
    ]
    for row in rows:
        minutes = "not recorded" if row.minutes is None else f"{row.minutes:.1f} min"
        claims = "; ".join(f"{name}: {verdict}" for name, verdict in row.claims) or "none testable"
        lines.append(
            f"| {row.target} | [`{row.folder}`]({row.folder}/report.md) | {row.runs} × "
            f"{'–'.join(short_steps(n) for n in row.steps)} steps "
            f"| {minutes} | {claims} |"
        )
    return "\n".join(lines)


def results_table(results: Path, base: Path) -> str:
    """The table of every ``report.md`` one level under ``results``, in folder-name order."""
    reports = sorted(Path(results).glob("*/report.md"))
    if not reports:
        raise ArtifactError(f"no reports under {results}", "run a reproduction first, e.g. make repro-grid QUICK=1")
    return render_table([read_report(p, base) for p in reports])


def update_readme(readme: Path, results: Path) -> bool:
    """Replace the table between :data:`BEGIN` and :data:`END` in ``readme``; True if it changed."""
    text = readme.read_text(encoding="utf-8")
    if BEGIN not in text or END not in text:
        raise ArtifactError(
            f"{readme} has no results-table markers", f"put the lines {BEGIN} and {END} where the table goes"
        )
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    new = f"{head}{BEGIN}\n{results_table(results, readme.parent)}\n{END}{tail}"
    if new == text:
        return False
    with atomic_path(readme) as tmp:
        tmp.write_text(new, encoding="utf-8")
    return True


def main(argv: list[str]) -> int:
    """Rewrite the README's table; print what was done."""
    readme = Path(argv[0]) if argv else Path("README.md")
    results = Path(argv[1]) if len(argv) > 1 else readme.parent / "docs" / "results"
    try:
        changed = update_readme(readme, results)
    except ArtifactError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    print(f"{readme}: results table {'rewritten' if changed else 'already up to date'}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
