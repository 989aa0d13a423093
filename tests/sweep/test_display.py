"""The live progress table."""

from rich.console import Console

from smallctl.lab.sweep.display import compact, duration, render
from smallctl.lab.sweep.scheduler import RunningRun, Snapshot


def test_the_table_shows_counts_env_steps_eta_and_running_runs():
    snapshot = Snapshot(
        counts={"pending": 3, "running": 1, "complete": 10, "interrupted": 1, "failed": 2},
        running=(
            RunningRun("grid-onepath__small-happo__full__n2__s2__0123456789", 2, 16_800, 120_000, 7000.0, 3.2, None),
        ),
        env_steps=1_680_000,
        total=12_000_000,
        elapsed=125.0,
        eta=3700.0,
        stopping=True,
    )
    console = Console(width=120, record=True)
    console.print(render(snapshot, "sweep grid-quick"))
    text = console.export_text()
    assert "sweep grid-quick, 2m05s elapsed (stopping)" in text
    assert "│   17 │   10 │       1 │       3 │       1 │      2 │ 1.68M/12M 14% │ 1h01m │" in text
    assert "grid-onepath__small-happo__full__n2__s2        2  16.8k 14%    7,000    3.20     -" in text


def test_formatting():
    assert [compact(n) for n in (950, 16_800, 1_200_000)] == ["950", "16.8k", "1.2M"]
    assert [duration(s) for s in (None, 42, 185, 3725)] == ["-", "42s", "3m05s", "1h02m"]
