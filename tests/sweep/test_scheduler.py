"""Scheduling, state and resume, with worker subprocesses running a stand-in trainer (fake_training.py).

The stand-in writes one checkpoint file per iteration, like the real trainer, so these tests
check what the sweep does with crashes, failures and stops; the real trainer is exercised by
test_end_to_end.py.
"""

import json
import os
import signal
import subprocess
import sys
import time

import pyarrow.parquet as pq
import pytest

from smallctl.core.errors import ConfigError
from smallctl.core.workspace import Workspace
from smallctl.lab.sweep.executors import LocalExecutor
from smallctl.lab.sweep.plan import plan_runs
from smallctl.lab.sweep.runner import run_sweep
from smallctl.lab.sweep.spec import spec_from_options
from smallctl.lab.sweep.state import SweepFolder, SweepState
from smallctl.lab.sweep.worker import WorkerTask

TRAIN = {"num_envs": 2, "rollout_steps": 100}  # 200 env steps per iteration


def small_spec(steps=800, seeds=(0, 1)):
    return spec_from_options(
        name="t", envs=["grid-onepath"], algos=["mappo", "happo"], seeds=list(seeds), steps=steps, train=TRAIN
    )


def sweep(tmp_path, target, spec=None, retries=0, should_stop=lambda: False, workers=2):
    events = []
    result = run_sweep(
        spec or small_spec(),
        Workspace(tmp_path),
        LocalExecutor(workers),
        retries=retries,
        target=target,
        should_stop=should_stop,
        on_event=events.append,
        prepare=lambda runs, workspace, console: None,
    )
    return result, events


def records(tmp_path):
    return SweepState.load(SweepFolder(tmp_path / "sweeps" / "t")).records


def attempts_file(tmp_path, part):
    (run,) = (tmp_path / "sweeps" / "t" / "runs").glob(f"*{part}*")
    return (run / "attempts.txt").read_text().split()


def test_a_sweep_runs_every_run_writes_its_summary_and_a_rerun_skips_them(tmp_path, fake_workers):
    result, events = sweep(tmp_path, fake_workers)
    assert result.counts["complete"] == 4 and not result.failures and not result.stopped
    state = json.loads((tmp_path / "sweeps" / "t" / "sweep.json").read_text())
    assert state["counts"]["complete"] == 4 and state["launch"]["executor"] == "2 local workers"
    assert 0 < state["launch"]["seconds"] < 600  # the invocation's wall time, for the report header
    assert state["launch"]["spec"]["axes"]["algos"] == ["mappo", "happo"]
    table = pq.read_table(tmp_path / "sweeps" / "t" / "sweep.parquet").to_pylist()
    assert sorted((r["algo"], r["seed"], r["status"], r["final_cost"]) for r in table) == [
        ("happo", 0, "complete", 1.0),
        ("happo", 1, "complete", 2.0),
        ("mappo", 0, "complete", 1.0),
        ("mappo", 1, "complete", 2.0),
    ]
    assert all(r["env_steps"] == 800 and r["attempts"] == 1 for r in table)
    assert sum("starting" in e for e in events) == 4

    result, events = sweep(tmp_path, fake_workers)
    assert result.counts["complete"] == 4 and events == []
    assert attempts_file(tmp_path, "mappo__full__n2__s1") == ["0"]


def test_a_killed_worker_fails_only_its_run_and_the_next_sweep_resumes_it_from_its_checkpoint(
    tmp_path, fake_workers, monkeypatch
):
    monkeypatch.setenv("FAKE_TRAIN_CRASH", f"happo__full__n2__s0:3:{tmp_path / 'crashed'}")
    result, _ = sweep(tmp_path, fake_workers)
    assert result.counts == {"pending": 0, "running": 0, "complete": 3, "interrupted": 0, "failed": 1}
    ((key, reason),) = result.failures
    assert "happo__full__n2__s0" in key and reason.startswith("the worker was killed by SIGKILL")

    result, events = sweep(tmp_path, fake_workers)
    assert result.counts["complete"] == 4 and not result.failures
    assert attempts_file(tmp_path, "happo__full__n2__s0") == ["0", "2"]  # resumed after its 2nd iteration's checkpoint
    record = records(tmp_path)[key]
    assert record.attempts == 2 and record.resumes == 1 and record.error is None and record.env_steps == 800
    assert any(e.startswith("resuming grid-onepath__happo__full__n2__s0") for e in events)


def test_retries_resume_a_failed_run_within_the_same_sweep(tmp_path, fake_workers, monkeypatch):
    monkeypatch.setenv("FAKE_TRAIN_CRASH", f"mappo__full__n2__s1:2:{tmp_path / 'crashed'}")
    result, events = sweep(tmp_path, fake_workers, retries=1)
    assert result.counts["complete"] == 4 and any("; retrying" in e for e in events)
    assert attempts_file(tmp_path, "mappo__full__n2__s1") == ["0", "1"]


def test_a_run_that_raises_is_reported_with_its_error_line(tmp_path, fake_workers, monkeypatch):
    monkeypatch.setenv("FAKE_TRAIN_FAIL", "happo")
    result, _ = sweep(tmp_path, fake_workers)
    assert result.counts["failed"] == 2 and result.counts["complete"] == 2
    assert {reason for _, reason in result.failures} == {"the fake trainer was told to fail (unset FAKE_TRAIN_FAIL)"}
    log = next((tmp_path / "sweeps" / "t" / "logs").glob("*happo__full__n2__s0*")).read_text()
    assert "error: the fake trainer was told to fail" in log


def test_a_stop_request_checkpoints_running_runs_and_the_next_sweep_finishes_them(tmp_path, fake_workers, monkeypatch):
    monkeypatch.setenv("FAKE_TRAIN_DELAY", "0.05")
    spec = small_spec(steps=200 * 40)
    progress = tmp_path / "sweeps" / "t" / "progress"

    def started():  # stop once some worker has trained at least one iteration
        return (
            any(json.loads(p.read_text() or "{}").get("env_steps", 0) > 0 for p in progress.glob("*.json"))
            if progress.is_dir()
            else False
        )

    result, _ = sweep(tmp_path, fake_workers, spec=spec, should_stop=started)
    assert result.stopped and result.counts["interrupted"] == 2 and result.counts["pending"] == 2
    interrupted = [k for k, r in records(tmp_path).items() if r.status == "interrupted"]
    assert all(records(tmp_path)[k].error == "stopped on request after writing a checkpoint" for k in interrupted)

    monkeypatch.setenv("FAKE_TRAIN_DELAY", "0")
    result, _ = sweep(tmp_path, fake_workers, spec=spec)
    assert result.counts["complete"] == 4
    part = interrupted[0].rsplit("__", 1)[0]
    starts = attempts_file(tmp_path, part)
    assert len(starts) == 2 and starts[0] == "0" and int(starts[1]) > 0


def test_a_lost_state_file_is_rebuilt_from_the_run_folders(tmp_path, fake_workers):
    sweep(tmp_path, fake_workers)
    (tmp_path / "sweeps" / "t" / "sweep.json").unlink()
    result, events = sweep(tmp_path, fake_workers)
    assert result.counts["complete"] == 4 and events == []


def test_a_sweep_already_running_is_refused(tmp_path, fake_workers):
    folder = SweepFolder(tmp_path / "sweeps" / "t")
    with folder.lock():
        with pytest.raises(ConfigError, match="is already running in another process"):
            sweep(tmp_path, fake_workers)


def test_a_worker_whose_parent_dies_checkpoints_and_exits(tmp_path, fake_workers, monkeypatch):
    """The sweep (or a Ray worker) killed with SIGKILL must not leave its workers training on, orphaned."""
    monkeypatch.setenv("FAKE_TRAIN_DELAY", "0.05")
    folder = SweepFolder(tmp_path / "sweeps" / "t").ensure()
    planned = plan_runs(small_spec(steps=200 * 400))[0]
    task = WorkerTask(
        key=planned.key,
        workspace=str(tmp_path),
        run_dir=str(folder.run_dir(planned.key)),
        train=planned.config.as_dict(),
        progress=str(folder.progress_file(planned.key)),
        target=fake_workers,
    )
    task.write(folder.task_file(planned.key))
    parent = (
        "import sys, time; from pathlib import Path; from smallctl.lab.sweep.executors import spawn_worker;"
        f"p = spawn_worker(Path({str(folder.task_file(planned.key))!r}), "
        f"Path({str(folder.log_file(planned.key))!r}), 1);"
        "print(p.pid, flush=True); time.sleep(60)"
    )
    spawner = subprocess.Popen([sys.executable, "-c", parent], stdout=subprocess.PIPE, text=True)
    worker_pid = int(spawner.stdout.readline())
    deadline = time.monotonic() + 30
    while (
        not folder.progress_file(planned.key).is_file()
        or json.loads(folder.progress_file(planned.key).read_text())["env_steps"] == 0
    ):
        assert time.monotonic() < deadline, "the worker never reported progress"
        time.sleep(0.05)
    spawner.send_signal(signal.SIGKILL)
    spawner.wait()
    while True:
        progress = json.loads(folder.progress_file(planned.key).read_text())
        if progress["state"] != "running":
            break
        assert time.monotonic() < deadline, "the orphaned worker kept training"
        time.sleep(0.05)
    assert progress["state"] == "interrupted" and 0 < progress["env_steps"] < 200 * 400
    while alive(worker_pid):  # it exits right after its progress file says so
        assert time.monotonic() < deadline, "the orphaned worker did not exit"
        time.sleep(0.05)


def alive(pid):
    """Whether ``pid`` runs (a zombie waiting to be reaped has exited)."""
    try:
        os.kill(pid, 0)
        with open(f"/proc/{pid}/stat") as stat:
            return stat.read().rsplit(")", 1)[1].split()[0] != "Z"
    except (ProcessLookupError, FileNotFoundError):
        return False
