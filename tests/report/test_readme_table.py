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


def test_a_row_from_a_rendered_report_with_its_sweep_time(make_run, tmp_path):
    sweep = tmp_path / "ws" / "sweeps" / "grid-quick"
    for algo in ("mappo", "small-mappo"):
        run = make_run(f"sweeps-{algo}", algo=algo, reward=5.0, cost=4.0 if algo == "mappo" else 1.0)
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
        12.6,
    )
    assert row.claims == (("cost", "held"), ("reward", "held"))  # 1.0 vs 4.0 = 0.25x the cost, the same reward

    readme = tmp_path / "README.md"
    readme.write_text(f"intro\n{BEGIN}\nold table\n{END}\nrest\n")
    assert update_readme(readme, results) and not update_readme(readme, results)
    text = readme.read_text()
    assert (
        "old table" not in text
        and "| `make repro-grid QUICK=1` | [`docs/results/grid`](docs/results/grid/report.md) | 2 × 2k "
        "steps | 12.6 min |"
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


def test_a_budget_with_per_env_steps_shows_its_range_and_reused_runs_are_said(make_run, tmp_path):
    sweep = tmp_path / "ws" / "sweeps" / "learners-quick"
    (sweep / "runs").mkdir(parents=True)
    make_run("one", algo="mappo", reward=5.0, cost=4.0).rename(sweep / "runs" / "mappo")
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
    (sweep / "sweep.json").write_text(json.dumps({"launch": launch, "runs": [{"key": "mappo", "status": "complete"}]}))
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
    row = read_report(tmp_path / "r" / "learners" / "report.md", tmp_path)
    assert row.steps == (400_000, 1_500_000) and "1 × 400k–1.5M steps" in results_table(tmp_path / "r", tmp_path)
