"""The README's results table: read back from reports, and in step with the committed ones."""

import json
from pathlib import Path

import pytest

from smallctl.core.errors import ArtifactError
from smallctl.core.workspace import Workspace
from smallctl.lab.report.build import make_report
from smallctl.lab.report.readme_table import BEGIN, END, read_report, results_table, short_steps, update_readme

REPO = Path(__file__).resolve().parents[2]


def test_the_committed_readme_table_is_the_one_the_committed_reports_make():
    readme = (REPO / "README.md").read_text(encoding="utf-8")
    between = readme.split(BEGIN, 1)[1].split(END, 1)[0].strip()
    assert between == results_table(REPO / "docs" / "results", REPO), "run 'make results-table' and commit README.md"


def test_a_row_from_a_rendered_report_with_its_training_time(make_run, tmp_path):
    sweep = tmp_path / "ws" / "sweeps" / "grid-quick"
    for algo in ("mappo", "small-mappo"):
        run = make_run(
            f"sweeps-{algo}", algo=algo, reward=5.0, cost=4.0 if algo == "mappo" else 1.0, iteration_seconds=9.45
        )
        (sweep / "runs").mkdir(parents=True, exist_ok=True)
        run.rename(sweep / "runs" / algo)
    launch = {
        "command": "smallctl sweep experiments/grid.toml --budget quick --workers 2",
        "commit": "0123456789abcdef",
        "executor": "2 local workers",
        "seconds": 754.0,
        "spec": {"budget": "quick", "steps": 2000, "paper": "Figure 3"},
    }
    (sweep / "sweep.json").write_text(
        json.dumps(
            {"launch": launch, "runs": [{"key": algo, "status": "complete"} for algo in ("mappo", "small-mappo")]}
        )
    )
    results = tmp_path / "docs" / "results"
    make_report(
        [sweep], results / "grid", Workspace(tmp_path / "ws"), command="smallctl report", commit="abc", gifs=False
    )

    row = read_report(results / "grid" / "report.md", tmp_path)
    assert (row.target, row.runs, row.steps, row.minutes) == (
        "`make repro-grid QUICK=1`",
        2,
        (2000,),
        6.3,  # 2 runs x 20 iterations x 9.45 s; the sweep's own 754 s is not the runs' sum
    )
    assert row.claims == (("cost", "held"), ("reward", "held"))  # 1.0 vs 4.0 = 0.25x the cost, the same reward

    readme = tmp_path / "README.md"
    readme.write_text(f"intro\n{BEGIN}\nold table\n{END}\nrest\n")
    assert update_readme(readme, results) and not update_readme(readme, results)
    text = readme.read_text()
    assert (
        "old table" not in text
        and "| `make repro-grid QUICK=1` | [`docs/results/grid`](docs/results/grid/report.md) | 2 × 2k "
        "steps | 6.3 min |"
        in text
    )
    assert text.startswith("intro\n") and text.endswith(f"{END}\nrest\n")


def test_a_readme_without_markers_or_a_report_without_its_header_is_a_clear_error(tmp_path):
    (tmp_path / "README.md").write_text("no markers\n")
    (tmp_path / "r" / "x").mkdir(parents=True)
    (tmp_path / "r" / "x" / "report.md").write_text("# a report\n")
    with pytest.raises(ArtifactError, match="no results-table markers"):
        update_readme(tmp_path / "README.md", tmp_path / "r")
    with pytest.raises(ArtifactError, match="lacks the report header's sweep, budget, runs line"):
        results_table(tmp_path / "r", tmp_path)


@pytest.mark.parametrize(
    ("steps", "text"), [(400_000, "400k"), (1_500_000, "1.5M"), (80_000, "80k"), (10_000_000, "10M"), (500, "500")]
)
def test_short_steps(steps, text):
    assert short_steps(steps) == text


def test_runs_of_different_lengths_show_their_range_and_reused_runs_are_said(make_run, tmp_path):
    sweep = tmp_path / "ws" / "sweeps" / "learners-quick"
    (sweep / "runs").mkdir(parents=True)
    make_run("one", algo="mappo", reward=5.0, cost=4.0, iterations=10).rename(sweep / "runs" / "mappo")
    make_run("two", algo="mappo", seed=1, reward=5.0, cost=4.0, iterations=15).rename(sweep / "runs" / "mappo-1")
    per_env = {
        "grid-random": {"steps": 1_000_000, "train": {}},
        "goal-point-easy": {"steps": 1_500_000, "train": {"gamma": 0.99}},
    }
    launch = {
        "command": "smallctl sweep experiments/learners.toml --budget quick --workers 2",
        "commit": "0123456789abcdef",
        "spec": {"budget": "quick", "steps": 400_000, "per_env": per_env},
        "reused": {"mappo": "grid-quick"},
    }
    records = [{"key": key, "status": "complete"} for key in ("mappo", "mappo-1")]
    (sweep / "sweep.json").write_text(json.dumps({"launch": launch, "runs": records}))
    make_report(
        [sweep],
        tmp_path / "r" / "learners",
        Workspace(tmp_path / "ws"),
        command="smallctl report",
        commit="abc",
        gifs=False,
    )
    report = (tmp_path / "r" / "learners" / "report.md").read_text()
    assert "400,000 env steps per run (grid-random 1,000,000, goal-point-easy 1,500,000)" in report
    assert "- 1 of its runs were trained by sweep `grid-quick` and copied in" in report
    assert "Numbers come from 2 complete runs of 1,000–1,500 env steps." in report
    row = read_report(tmp_path / "r" / "learners" / "report.md", tmp_path)
    # the runs' own budgets (10 and 15 iterations of 100 steps), not the spec's default 400k
    assert row.steps == (1_000, 1_500) and "2 × 1k–1.5k steps | 0.2 min" in results_table(tmp_path / "r", tmp_path)


def test_a_report_that_predates_the_runs_figures_falls_back_to_its_budget_line(tmp_path):
    report = tmp_path / "r" / "old" / "report.md"
    report.parent.mkdir(parents=True)
    report.write_text(
        "- Sweep: `smallctl sweep experiments/goal.toml --budget quick --workers 2` (commit `0123abc`, 2 workers)\n"
        "- Figure 3, budget `quick`: 1,000,000 env steps per run (goal-ant-easy 2,000,000). A note.\n"
        "- Sweep time: 85.8 min (2 local workers)\n\n"
        "Numbers come from 39 complete runs. Tables and claims use each run's final evaluation.\n"
    )
    row = read_report(report, tmp_path)
    assert (row.runs, row.steps, row.minutes) == (39, (1_000_000, 2_000_000), None)
    assert "39 × 1M–2M steps | not recorded |" in results_table(tmp_path / "r", tmp_path)
