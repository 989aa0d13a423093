"""The Ray executor on a real local Ray instance (ray.init(num_cpus=2)): real runs, and a killed worker."""

import shutil
import tempfile

import pyarrow.parquet as pq
import pytest

from smallctl.core.workspace import Workspace
from smallctl.lab.sweep.runner import prepare_cost_tables, run_sweep
from smallctl.lab.sweep.spec import spec_from_options

pytest.importorskip(
    "ray",
    reason="the optional 'ray' package is not installed (pip install 'smallctl[ray]'), so the Ray executor cannot be "
    "tested",
)

from smallctl.lab.sweep.executors import RayExecutor  # noqa: E402


@pytest.fixture
def ray_temp_dir(monkeypatch):
    """A short temporary folder for Ray's session files (its socket paths must stay under ~100 characters)."""
    folder = tempfile.mkdtemp(prefix="ray-", dir="/tmp")
    monkeypatch.setenv("RAY_TMPDIR", folder)
    yield folder
    shutil.rmtree(folder, ignore_errors=True)


def test_a_tiny_sweep_on_a_local_ray_instance(tmp_path, cost_tables, fake_workers, monkeypatch, ray_temp_dir):
    workspace = Workspace(tmp_path)
    cost_tables(workspace, "grid-onepath")
    # Ray workers take their environment from ray.init, so the fake trainer's switch is set first.
    monkeypatch.setenv("FAKE_TRAIN_CRASH", f"happo__full__n2__s0:2:{tmp_path / 'crashed'}")
    executor = RayExecutor(None, num_cpus=2, cpus_per_run=1)
    try:
        assert (
            executor.capacity == 2 and executor.description == "Ray tasks on a local Ray instance (2 CPUs, 1 per run)"
        )
        real = spec_from_options(
            name="ray-real",
            envs=["grid-onepath"],
            algos=["mappo"],
            seeds=[0, 1],
            steps=1600,
            train={"num_envs": 8, "eval_episodes": 2},
        )
        result = run_sweep(real, workspace, executor, prepare=prepare_cost_tables)
        assert result.counts["complete"] == 2 and not result.failures
        for run_dir in (tmp_path / "sweeps" / "ray-real" / "runs").iterdir():
            assert pq.read_table(run_dir / "metrics.parquet").column("env_steps").to_pylist() == [800, 1600]

        crashing = spec_from_options(
            name="ray-crash",
            envs=["grid-onepath"],
            algos=["mappo", "happo"],
            seeds=[0],
            steps=800,
            train={"num_envs": 2},
        )
        run = dict(target=fake_workers, prepare=lambda runs, workspace, console: None)
        result = run_sweep(crashing, workspace, executor, **run)
        assert result.counts["complete"] == 1 and result.counts["failed"] == 1
        assert result.failures[0][1].startswith("the worker was killed by SIGKILL")
        result = run_sweep(crashing, workspace, executor, **run)
        assert result.counts["complete"] == 2
        (crashed,) = (tmp_path / "sweeps" / "ray-crash" / "runs").glob("*happo*")
        assert (crashed / "attempts.txt").read_text().split() == ["0", "1"]
    finally:
        executor.close()
