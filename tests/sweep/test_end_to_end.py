"""``smallctl sweep`` and ``smallctl report`` end to end with the real trainer (mappo on
grid-onepath, two tiny runs)."""

import json
import shutil
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from smallctl.app import cli
from smallctl.core.errors import ConfigError
from smallctl.core.workspace import Workspace
from smallctl.lab.sweep.executors import import_ray

GRID = [
    "--env",
    "grid-onepath",
    "--algo",
    "mappo",
    "--seed",
    "0",
    "--seed",
    "1",
    "--steps",
    "2400",
    "--train",
    "num_envs=8",
    "--train",
    "eval_episodes=2",
]


def run(argv, capsys):
    code = cli.main(argv)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_a_real_sweep_then_its_report(tmp_path, capsys, cost_tables):
    cost_tables(Workspace(tmp_path), "grid-onepath")
    ws = ["--workspace", str(tmp_path)]
    code, out, err = run([*ws, "sweep", "--name", "tiny", *GRID, "--workers", "2"], capsys)
    assert code == 0, out + err
    folder = tmp_path / "sweeps" / "tiny"
    state = json.loads((folder / "sweep.json").read_text())
    assert state["counts"]["complete"] == 2 and "--name tiny" in state["launch"]["command"]
    for record in state["runs"]:
        run_dir = folder / "runs" / record["key"]
        metrics = pq.read_table(run_dir / "metrics.parquet").to_pylist()
        assert [m["iteration"] for m in metrics] == [1, 2, 3] and metrics[-1]["env_steps"] == 2400
        assert json.loads((run_dir / "config.json").read_text())["train"]["seed"] == record["seed"]
        assert set(record["final"]) >= {"reward", "cost", "violation_rate"}

    code, out, err = run([*ws, "sweep", "--name", "tiny", *GRID], capsys)  # everything complete: nothing runs
    assert code == 0 and "starting" not in out and "2 complete" in out
    assert (
        json.loads((folder / "sweep.json").read_text())["launch"] == state["launch"]
    )  # the time of the sweep that trained them

    # Another sweep with the same runs copies them in instead of training them again.
    code, out, err = run([*ws, "sweep", "--name", "again", *GRID], capsys)
    said = " ".join(out.split())
    assert code == 0 and "starting" not in said and "2 complete" in said, out + err
    assert all(f"reused {r['key']}: complete in sweep tiny" in said for r in state["runs"])
    assert sorted(p.name for p in (tmp_path / "sweeps" / "again" / "runs").iterdir()) == sorted(
        r["key"] for r in state["runs"]
    )
    assert json.loads((tmp_path / "sweeps" / "again" / "sweep.json").read_text())["launch"]["reused"] == {
        r["key"]: "tiny" for r in state["runs"]
    }

    # A later invocation that trains a run of its own still says which runs were copied in.
    code, out, err = run([*ws, "sweep", "--name", "again", *GRID, "--seed", "2"], capsys)
    assert code == 0 and "starting" in out, out + err
    assert json.loads((tmp_path / "sweeps" / "again" / "sweep.json").read_text())["launch"]["reused"] == {
        r["key"]: "tiny" for r in state["runs"]
    }

    # A stale copy is never reused: a third sweep passes over the tampered run of "again" and copies it from "tiny".
    tampered = tmp_path / "sweeps" / "again" / "runs" / state["runs"][0]["key"]
    (tampered / "config.json").write_text(
        json.dumps({**json.loads((tampered / "config.json").read_text()), "code": "other code"})
    )
    code, out, err = run([*ws, "sweep", "--name", "third", *GRID], capsys)
    said = " ".join(out.split())
    assert code == 0 and "starting" not in said and "rerun" not in said, out + err
    assert json.loads((tmp_path / "sweeps" / "third" / "sweep.json").read_text())["launch"]["reused"] == {
        state["runs"][0]["key"]: "tiny",
        state["runs"][1]["key"]: "again",
    }

    # A stale run whose fresh copy another sweep has is set aside and replaced by that copy, not trained again.
    code, out, err = run([*ws, "sweep", "--name", "again", *GRID], capsys)
    said = " ".join(out.split())
    assert code == 0 and "starting" not in said, out + err
    assert f"replaced {tampered.name}: the training code changed since it was trained" in said
    assert f"reused {tampered.name}: complete in sweep" in said
    assert (tampered.parent / f"{tampered.name}.stale-1").is_dir() and (tampered / "config.json").is_file()

    # With no fresh copy elsewhere, a run trained by other code, and one trained on another cost table, are rerun
    # afresh; the old folders stay aside.
    for other in ("again", "third"):
        shutil.rmtree(tmp_path / "sweeps" / other)
    first, second = (folder / "runs" / r["key"] for r in state["runs"])
    for run_dir, field, value in ((first, "code", "other code"), (second, "cost_model", {"digest": "another table"})):
        saved = json.loads((run_dir / "config.json").read_text())
        (run_dir / "config.json").write_text(json.dumps({**saved, field: value}))
    code, out, err = run([*ws, "sweep", "--name", "tiny", *GRID], capsys)
    assert code == 0, out + err
    said = " ".join(out.split())  # rich wraps long lines
    assert f"rerun {first.name}: the training code changed since it was trained" in said
    assert f"rerun {second.name}: its grid-onepath/full cost table changed" in said
    assert (first.parent / f"{first.name}.stale-1" / "config.json").is_file() and (first / "config.json").is_file()
    assert json.loads((folder / "sweep.json").read_text())["counts"]["complete"] == 2
    code, out, err = run([*ws, "sweep", "--name", "tiny", *GRID], capsys)  # the reruns are up to date
    assert code == 0 and "rerun" not in out and "starting" not in out

    code, out, err = run([*ws, "report", str(folder), "--out", str(tmp_path / "out")], capsys)
    assert code == 0, err
    report = (tmp_path / "out" / "report.md").read_text()
    assert (
        report.startswith("# sweep tiny\n")
        and "- Sweep: `smallctl --workspace" in report
        and "- Report: `smallctl --workspace" in report
    )
    assert (
        "(curves.png)" in report
        and "| grid-onepath | 2 | mappo | 2 |" in report
        and "| grid-onepath | full | test (eval) | mappo | 1.000 |" in report
    )
    assert (tmp_path / "out" / "curves.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    from smallctl.lab.reference import play_reference

    yardstick = play_reference("grid-onepath", episodes=20, seed=0, n_agents=2)  # beside the learners, as computed
    assert (
        "## Scripted reference" in report
        and f"| grid-onepath | 2 | {yardstick.reward:.3f} | {yardstick.cost:.3f} |" in report
    )
    assert (tmp_path / "out" / "reference.csv").is_file()


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["sweep", "experiments/grid.toml", "--env", "grid-onepath"], "--env cannot be combined with a spec file"),
        (
            ["sweep", "--env", "grid-onepath", "--algo", "mappo"],
            "a sweep needs a spec file, or --name, --env, --algo and --steps",
        ),
        (["sweep", "nowhere.toml"], "sweep spec nowhere.toml not found"),
        (
            ["sweep", "--name", "x", "--env", "grid-onepath", "--algo", "mappo", "--steps", "1e3", "--budget", "full"],
            "--budget chooses a table of a spec file",
        ),
        (
            ["sweep", "--name", "x", "--env", "grid-onepath", "--algo", "mappo", "--steps", "1e3", "--train", "gamma"],
            "--train 'gamma' is not KEY=VALUE",
        ),
        (
            [
                "sweep",
                "--name",
                "x",
                "--env",
                "grid-onepath",
                "--algo",
                "mappo",
                "--steps",
                "1e3",
                "--train",
                "gamma=2",
            ],
            "--gamma must be in (0, 1]",
        ),
        (["report", "nowhere"], "nowhere is neither a run folder nor a sweep folder"),
    ],
)
def test_cli_errors_are_one_line(tmp_path, capsys, monkeypatch, argv, expected):
    monkeypatch.chdir(Path(__file__).resolve().parents[2])
    code, out, err = run(["--workspace", str(tmp_path), *argv], capsys)
    assert code == 2 and expected in err and len(err.strip().splitlines()) == 1, err


def test_ray_missing_is_a_one_line_error_with_the_install_command(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # makes 'import ray' fail
    code, out, err = run(["--workspace", str(tmp_path), "sweep", "--name", "x", *GRID, "--ray"], capsys)
    assert code == 2 and "--ray needs the 'ray' package, which is not installed" in err and "pip install" in err
    with pytest.raises(ConfigError) as caught:
        import_ray()
    assert caught.value.hint == "pip install 'smallctl[ray]'"


def test_dry_run_lists_the_plan_and_writes_nothing(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(Path(__file__).resolve().parents[2])
    code, out, err = run(
        ["--workspace", str(tmp_path / "ws"), "sweep", "experiments/ablation.toml", "--dry-run"], capsys
    )
    assert code == 0, err
    assert "15 runs, 15,000,000 env steps" in out and out.count("pending") == 15 and not (tmp_path / "ws").exists()
