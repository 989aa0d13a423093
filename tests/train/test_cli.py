"""``smallctl train`` and ``smallctl eval`` end to end, their errors, and Ctrl-C."""

import os
import signal
import subprocess
import sys
import time

import pytest

from smallctl.app import cli
from smallctl.rl.train.run import EVAL_FILE, METRICS_FILE, RunFolder

SPREAD = ["--env", "mpe2.simple_spread_v4:parallel_env", "--env-kwargs", '{"N": 2, "max_cycles": 10}']
SMALL = ["--num-envs", "2", "--rollout-steps", "100", "--minibatch-size", "64", "--torch-threads", "1"]


def run(argv, capsys):
    code = cli.main(argv)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_train_resume_and_eval_on_a_pettingzoo_env(tmp_path, capsys):
    ws = ["--workspace", str(tmp_path)]
    code, out, err = run([*ws, "train", *SPREAD, "--algo", "happo-lag", "--steps", "4e2", *SMALL], capsys)
    assert code == 0, err
    (run_dir,) = (tmp_path / "runs").iterdir()
    assert run_dir.name.startswith("mpe2.simple_spread_v4-parallel_env__happo-lag__s0__")
    folder = RunFolder(run_dir)
    assert len(folder.read_rows(METRICS_FILE)) == 2 and folder.latest_checkpoint().name == "ckpt-00000002.pt"
    config = folder.read_config()
    assert (
        config["train"]["steps"] == 400
        and config["train"]["gamma"] == 0.95
        and config["env"]["batched_form"] == "VectorEnv"
    )

    code, out, err = run([*ws, "train", "--resume", str(run_dir), "--steps", "600"], capsys)
    assert code == 0, err
    rows = folder.read_rows(METRICS_FILE)
    assert [r["iteration"] for r in rows] == [1, 2, 3] and {
        "approx_kl",
        "clipfrac",
        "explained_variance",
        "lambda_1",
    } <= rows[0].keys()

    gif = tmp_path / "episode.gif"
    code, out, err = run([*ws, "eval", str(run_dir), "--episodes", "3", "--gif", str(gif)], capsys)
    assert code == 0, err
    assert "violation rate" in out and "mean" in out and gif.stat().st_size > 0
    evaluated = [r for r in folder.read_rows(EVAL_FILE) if r["origin"] == "eval"]
    assert len(evaluated) == 3 and evaluated[0]["checkpoint"] == "ckpt-00000003.pt" and evaluated[0]["length"] == 10

    sampled_runs = []
    for _ in range(2):
        code, out, err = run([*ws, "eval", str(run_dir), "--episodes", "3", "--sample"], capsys)
        assert code == 0, err
        assert "sampled actions" in out
        sampled_runs.append([r["reward"] for r in folder.read_rows(EVAL_FILE) if r["origin"] == "eval-sampled"])
    assert len(sampled_runs[1]) == 3 and sampled_runs[0] == sampled_runs[1]  # seeded: the same episodes, replaced
    assert sampled_runs[0] != [r["reward"] for r in evaluated]
    assert [r["reward"] for r in folder.read_rows(EVAL_FILE) if r["origin"] == "eval"] == [
        r["reward"] for r in evaluated
    ]

    code, out, err = run([*ws, "eval", str(run_dir), "--episodes", "2", "--split", "train"], capsys)
    assert code == 0, err
    rows = folder.read_rows(EVAL_FILE)
    assert len([r for r in rows if r["origin"] == "eval:train"]) == 2
    assert [r["reward"] for r in rows if r["origin"] == "eval"] == [r["reward"] for r in evaluated]


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["train", "--algo", "ppo"], "unknown algorithm 'ppo'"),
        (["train", "--env", "no-such-env"], "unknown env id 'no-such-env'"),
        (["train", *SPREAD, "--algo", "small-mappo"], "learns from a language cost table"),
        (["train", "--steps", "1.5"], "is not a whole number"),
        (["train", "--env-kwargs", "{oops"], "--env-kwargs is not valid JSON"),
        (["train", "--resume", "nowhere"], "run folder nowhere not found"),
        (["eval", "nowhere"], "run folder nowhere not found"),
    ],
)
def test_user_errors_are_one_line(tmp_path, capsys, argv, expected):
    code, out, err = run(["--workspace", str(tmp_path), *argv], capsys)
    assert code == 2
    assert expected in err and len(err.strip().splitlines()) == 1


def test_resume_refuses_other_options_and_eval_refuses_a_corrupt_checkpoint(tmp_path, capsys):
    ws = ["--workspace", str(tmp_path)]
    assert run([*ws, "train", *SPREAD, "--algo", "mappo", "--steps", "200", *SMALL], capsys)[0] == 0
    (run_dir,) = (tmp_path / "runs").iterdir()
    code, _, err = run([*ws, "train", "--resume", str(run_dir), "--seed", "4"], capsys)
    assert code == 2 and "--seed cannot change a resumed run" in err
    bad = run_dir / "checkpoints" / "ckpt-00000009.pt"
    bad.write_bytes(b"not a checkpoint")
    code, _, err = run([*ws, "eval", str(run_dir)], capsys)
    assert code == 2 and "is corrupt" in err and len(err.strip().splitlines()) == 1


def test_ctrl_c_writes_a_checkpoint_and_exits_130(tmp_path):
    argv = [
        sys.executable,
        "-m",
        "smallctl",
        "--workspace",
        str(tmp_path),
        "train",
        *SPREAD,
        "--algo",
        "mappo",
        "--steps",
        "1e7",
        *SMALL,
    ]
    process = subprocess.Popen(
        argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env={**os.environ, "COLUMNS": "200"}
    )
    runs = tmp_path / "runs"
    deadline = time.monotonic() + 60
    while not (runs.is_dir() and any(runs.iterdir())) and time.monotonic() < deadline:
        time.sleep(0.2)
    time.sleep(1.0)
    process.send_signal(signal.SIGINT)
    out, err = process.communicate(timeout=60)
    assert process.returncode == 130, err
    (run_dir,) = runs.iterdir()
    checkpoint = RunFolder(run_dir).latest_checkpoint()
    assert f"interrupted: checkpoint {checkpoint} written" in out
    assert "Traceback" not in out + err
    assert len(RunFolder(run_dir).read_rows(METRICS_FILE)) == int(checkpoint.stem.split("-")[1])


def test_start_training_in_a_chosen_run_folder(tmp_path):
    from smallctl.core.errors import ConfigError
    from smallctl.core.workspace import Workspace
    from smallctl.rl.algos.config import TrainConfig
    from smallctl.runs.train import start_training

    config = TrainConfig(
        env=SPREAD[1], env_kwargs={"N": 2, "max_cycles": 10}, algo="mappo", steps=200, num_envs=2, minibatch_size=64
    )
    chosen = tmp_path / "sweeps" / "s" / "runs" / "k1"
    result = start_training(config, Workspace(tmp_path), run_dir=chosen)
    assert result.run == chosen and RunFolder.open(chosen).latest_checkpoint().name == "ckpt-00000001.pt"
    with pytest.raises(ConfigError, match="already exists"):
        start_training(config, Workspace(tmp_path), run_dir=chosen)
