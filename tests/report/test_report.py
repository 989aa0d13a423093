"""Figures, cost-model scores and report.md, from hand-written run, sweep and artifact folders."""

import json
import re
import subprocess

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from PIL import Image

from smallctl.core.artifacts import fingerprint, write_artifact
from smallctl.core.cost_model import COST_TABLE_SPEC, DESCRIPTIONS_SPEC, artifact_path
from smallctl.core.errors import ArtifactError
from smallctl.core.workspace import Workspace
from smallctl.lab.report.build import make_report
from smallctl.lab.report.costmodel import cost_model_scores
from smallctl.lab.report.figures import learning_curves, seed_band, smooth
from smallctl.lab.report.provenance import git_commit
from smallctl.lab.report.runs import collect, load_run


def test_smoothing_and_the_seed_band(make_run):
    assert np.allclose(smooth(np.array([0.0, 3.0, 6.0, 9.0]), share=0.75), [1.5, 3.0, 6.0, 7.5])
    low, high = (
        load_run(make_run("a", reward=0.0, curve_slope=1.0)),
        load_run(make_run("b", seed=1, reward=2.0, curve_slope=1.0)),
    )
    grid, mean, std = seed_band([low, high], "reward")
    assert grid[0] == 200 and grid[-1] == 2000  # the first and last iterations with a finished episode
    assert np.allclose(mean - smooth_of(low, grid), 1.0) and np.allclose(std, np.sqrt(2.0))


def smooth_of(run, grid):
    keep = ~np.isnan(run.curve["reward"])
    return np.interp(grid, run.curve["env_steps"][keep], smooth(run.curve["reward"][keep]))


def test_the_figure_has_a_reward_and_a_cost_row_per_panel(make_run, tmp_path):
    runs = collect(
        [
            make_run(f"{env}-{algo}", env=env, algo=algo)
            for env in ("grid-onepath", "grid-random")
            for algo in ("mappo", "small-mappo")
        ]
    )[0]
    path = learning_curves(runs, tmp_path / "curves.png", title="t")
    width, height = Image.open(path).size
    assert width > height > 0 and width == pytest.approx(2 * 4.2 * 110, rel=0.02)


def test_lagrangian_diagnostics_add_the_lambda_and_still_rows(make_run, tmp_path):
    plain = collect([make_run("mappo", algo="mappo")])[0]
    lagrangian = make_run("lag", algo="mappo-lag")
    metrics = pq.read_table(lagrangian / "metrics.parquet")
    iterations = metrics.num_rows
    for name, values in (
        ("lambda_0", np.linspace(0.1, 1.0, iterations)),
        ("lambda_1", np.linspace(0.3, 1.2, iterations)),
        ("still_share", np.full(iterations, 0.25)),
    ):
        metrics = metrics.append_column(name, pa.array(values))
    pq.write_table(metrics, lagrangian / "metrics.parquet")
    run = load_run(lagrangian)
    assert np.allclose(run.curve["lambda"], np.linspace(0.2, 1.1, iterations)) and np.allclose(
        run.curve["still_share"], 0.25
    )
    assert "lambda" not in plain[0].curve
    sizes = {}
    for name, runs in (("plain", plain), ("both", plain + collect([lagrangian])[0])):
        sizes[name] = Image.open(learning_curves(runs, tmp_path / f"{name}.png")).size
    assert sizes["both"][1] > 1.6 * sizes["plain"][1]  # two more rows: λ and the still share


def write_tables(workspace, env, variant, rows, observed=None):
    """A cost table: rows of (constraint_id, split, description_id, cost, gt_violation)."""
    config = {"test": True}
    table = pa.table(
        {
            "constraint_id": [r[0] for r in rows],
            "split": [r[1] for r in rows],
            "source": ["paper"] * len(rows),
            "style": ["plain"] * len(rows),
            "description_id": [r[2] for r in rows],
            "sim": [1.0] * len(rows),
            "v": [float(r[3] > 0) for r in rows],
            "p_yes": [None] * len(rows),
            "cost": [r[3] for r in rows],
            "gt_violation": [r[4] for r in rows],
        }
    )
    ids = sorted({r[2] for r in rows})
    descriptions = pa.table(
        {
            "description_id": ids,
            "text": [f"d{d}" for d in ids],
            "embedding": [[0.0]] * len(ids),
            "embedded_texts": [[f"d{d}"] for d in ids],
            "observed": [observed is None or d in observed for d in ids],
        }
    )
    for spec, data in ((COST_TABLE_SPEC, table), (DESCRIPTIONS_SPEC, descriptions)):
        write_artifact(artifact_path(workspace, env, variant, spec), data, spec, config, fingerprint(config))


def test_cost_model_f1_per_split_the_runs_use(make_run, tmp_path):
    workspace = Workspace(tmp_path / "ws")
    rows = [  # train: tp, fp, fn, tn -> precision 1/2, recall 1/2; test: 2 tp, 1 tn -> F1 1
        ("a", "train", 0, 0.9, True),
        ("a", "train", 1, 0.3, False),
        ("b", "train", 0, 0.0, True),
        ("b", "train", 1, 0.0, False),
        ("c", "test", 0, 0.5, True),
        ("c", "test", 1, 0.0, False),
        ("d", "test", 0, 0.2, True),
    ]
    write_tables(workspace, "grid-onepath", "full", rows)
    runs = collect(
        [
            make_run("m", algo="mappo"),
            make_run("s", algo="small-mappo"),
            make_run("v", algo="small-mappo", variant="no-verify"),
        ]
    )[0]
    scores = {(s.variant, s.split): s for s in cost_model_scores(runs, workspace)}
    train, test = scores[("full", "train")], scores[("full", "test")]
    assert train.role == "train" and train.algos == ("mappo", "small-mappo") and train.scores.f1 == pytest.approx(0.5)
    assert test.role == "eval" and test.scores.f1 == pytest.approx(1.0) and test.scores.pairs == 3
    missing = scores[("no-verify", "train")]
    assert missing.scores is None and "smallctl precompute" in missing.note
    # a missing table that no run reads (MAPPO's, the oracles') is left out, not listed as missing
    unread = collect(
        [make_run("o", algo="mappo-lag", variant="no-verify"), make_run("h", algo="happo", variant="no-verify")]
    )[0]
    assert cost_model_scores(unread, workspace) == []

    write_tables(workspace, "grid-onepath", "full", rows, observed={0})  # --no-descriptor: only observed ids count
    observed = {(s.variant, s.split): s for s in cost_model_scores(runs, workspace)}[("full", "train")]
    assert observed.scores.pairs == 2 and observed.scores.f1 == pytest.approx(2 / 3)  # description 0: one tp, one fn


def test_a_report_of_a_sweep_folder(make_run, tmp_path):
    sweep = tmp_path / "ws" / "sweeps" / "s"
    runs = {}
    for algo in ("mappo", "small-mappo"):
        for seed in (0, 1):
            key = f"grid-onepath__{algo}__full__n2__s{seed}__0123456789"
            runs[key] = make_run(
                f"../ws/sweeps/s/runs/{key}", algo=algo, seed=seed, reward=5.0, cost=8.0 if algo == "mappo" else 1.0
            )
    records = [{"key": k, "status": "complete", "error": None} for k in runs]
    records.append(
        {
            "key": "grid-onepath__happo__full__n2__s0__0123456789",
            "status": "failed",
            "error": "the worker was killed by SIGKILL",
        }
    )
    launch = {
        "command": "smallctl sweep experiments/grid.toml --budget quick",
        "commit": "abc123",
        "executor": "2 local workers",
        "spec": {
            "title": "Figure 3 (Grid)",
            "paper": "Figure 3",
            "budget": "quick",
            "steps": 2000,
            "note": "Quick budget: tiny.",
        },
    }
    (sweep / "sweep.json").write_text(json.dumps({"format": 1, "launch": launch, "runs": records}))
    result = make_report(
        [sweep], tmp_path / "out", Workspace(tmp_path / "elsewhere"), command="smallctl report S", commit="def456"
    )
    text = result.report.read_text()
    lines = text.splitlines()
    assert lines[0] == "# Figure 3 (Grid)"
    assert (
        lines[2] == "- Sweep: `smallctl sweep experiments/grid.toml --budget quick` (commit `abc123`, 2 local workers)"
    )
    assert lines[3] == "- Report: `smallctl report S` (commit `def456`)"
    assert lines[4] == "- Figure 3, budget `quick`: 2,000 env steps per run. Quick budget: tiny."
    assert "| SMALL's cost is well below MAPPO's and HAPPO's. | **held** |" in text
    assert "| s | grid-onepath__happo__full__n2__s0__0123456789 | failed | the worker was killed by SIGKILL |" in text
    assert "![Reward and ground-truth cost against env steps](curves.png)" in text
    assert "| reward ÷ reference |" in text and "*reward ÷ reference* is the mean reward over seeds" in text
    assert "| random policy's reward | random policy's cost |" in text
    assert {p.name for p in result.files} == {
        "curves.png",
        "results.csv",
        "reference.csv",
        "costmodel.csv",
        "report.md",
    } and result.runs == 4
    # the cost tables are looked up in the sweep's own workspace (which has none), not in the one passed
    assert f"{tmp_path / 'ws' / 'artifacts' / 'grid-onepath' / 'full' / 'cost_table.parquet'} is missing" in text


def test_a_report_needs_complete_runs(tmp_path):
    (tmp_path / "sweeps" / "s").mkdir(parents=True)
    (tmp_path / "sweeps" / "s" / "sweep.json").write_text(json.dumps({"format": 1, "launch": {}, "runs": []}))
    with pytest.raises(ArtifactError, match="no complete runs in"):
        make_report([tmp_path / "sweeps" / "s"], tmp_path / "out", Workspace(tmp_path), command="c", commit="x")


def test_the_commit_of_this_checkout():
    assert re.fullmatch(r"[0-9a-f]{40}( \(with uncommitted changes\))?|unknown \(not a git checkout\)", git_commit())


def test_a_changed_report_leaves_the_commit_clean_and_changed_code_does_not(tmp_path):
    def git(*args):
        subprocess.run(["git", "-C", str(tmp_path), *args], check=True, capture_output=True)

    (tmp_path / "docs" / "results" / "grid").mkdir(parents=True)
    (tmp_path / "pkg").mkdir()
    (tmp_path / "docs" / "results" / "grid" / "report.md").write_text("old")
    (tmp_path / "pkg" / "code.py").write_text("x = 1")
    git("init", "-q")
    git("add", ".")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "c")
    (tmp_path / "docs" / "results" / "grid" / "report.md").write_text("new")
    assert re.fullmatch(r"[0-9a-f]{40}", git_commit(tmp_path / "pkg"))
    (tmp_path / "pkg" / "code.py").write_text("x = 2")
    assert git_commit(tmp_path / "pkg").endswith(" (with uncommitted changes)")
    assert git_commit(tmp_path.parent / "no-such-checkout") == "unknown (not a git checkout)"
