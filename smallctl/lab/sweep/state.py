"""A sweep's folder and its state: which runs are complete, running, interrupted or failed, and why.

``workspace/sweeps/<name>/`` holds:

- ``sweep.json``: the spec, how the sweep was launched (command, commit, executor), and one
  record per run: status, attempts, the last failure's reason, env steps, wall time and the
  final evaluation. Rewritten atomically after every change, by the sweep process only.
- ``sweep.parquet``: the same records as a flat table, one row per run.
- ``runs/<key>/``: the run folders (ordinary ``smallctl train`` run folders).
- ``tasks/<key>.json``, ``progress/<key>.json``, ``logs/<key>.log``: what each run's worker
  was asked to do, its live progress, and its output (every attempt appended).

The run folders are the ground truth: a run is complete when its newest checkpoint is that of
its last planned iteration (:func:`checkpoint_iteration`), whatever ``sweep.json`` says, so a
lost or stale state file never reruns a finished run.
"""

from __future__ import annotations

import fcntl
import json
import re
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from smallctl.core.atomic import atomic_path
from smallctl.core.errors import ArtifactError, ConfigError
from smallctl.core.workspace import Workspace
from smallctl.lab.sweep.plan import PlannedRun

PENDING = "pending"
RUNNING = "running"
COMPLETE = "complete"
INTERRUPTED = "interrupted"
FAILED = "failed"
STATUSES: tuple[str, ...] = (PENDING, RUNNING, COMPLETE, INTERRUPTED, FAILED)
"""Every status a run can have."""

STATE_FILE = "sweep.json"
TABLE_FILE = "sweep.parquet"
STATE_FORMAT = 1
"""Bumped when ``sweep.json``'s layout changes."""

_CHECKPOINT = re.compile(r"^ckpt-(\d+)\.pt$")


@dataclass(frozen=True)
class SweepFolder:
    """The files of one sweep.

    Attributes:
        path: ``workspace/sweeps/<name>``.
    """

    path: Path

    @classmethod
    def of(cls, workspace: Workspace, name: str) -> SweepFolder:
        """The folder of sweep ``name`` in ``workspace`` (not created)."""
        return cls(workspace.root / "sweeps" / name)

    @property
    def state_file(self) -> Path:
        """``sweep.json``."""
        return self.path / STATE_FILE

    @property
    def table_file(self) -> Path:
        """``sweep.parquet``."""
        return self.path / TABLE_FILE

    def run_dir(self, key: str) -> Path:
        """The run folder of run ``key``."""
        return self.path / "runs" / key

    def task_file(self, key: str) -> Path:
        """What the worker of run ``key`` is asked to do."""
        return self.path / "tasks" / f"{key}.json"

    def progress_file(self, key: str) -> Path:
        """The live progress the worker of run ``key`` writes."""
        return self.path / "progress" / f"{key}.json"

    def log_file(self, key: str) -> Path:
        """The output of every attempt of run ``key``."""
        return self.path / "logs" / f"{key}.log"

    def ensure(self) -> SweepFolder:
        """Create the folder and its subfolders; return self."""
        for sub in ("runs", "tasks", "progress", "logs"):
            (self.path / sub).mkdir(parents=True, exist_ok=True)
        return self

    @contextmanager
    def lock(self) -> Iterator[None]:
        """Hold an exclusive lock on the sweep while it runs; a second sweep of it is a ConfigError."""
        self.path.mkdir(parents=True, exist_ok=True)
        with open(self.path / ".lock", "w") as handle:
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                raise ConfigError(
                    f"sweep {self.path} is already running in another process",
                    "wait for it to finish, or pass --name to start a separate sweep",
                ) from None
            try:
                yield
            finally:
                fcntl.flock(handle, fcntl.LOCK_UN)


def checkpoint_iteration(run_dir: Path) -> int | None:
    """The iteration of the newest checkpoint in ``run_dir/checkpoints``, or None if there is none."""
    folder = run_dir / "checkpoints"
    if not folder.is_dir():
        return None
    found = [int(m.group(1)) for p in folder.iterdir() if (m := _CHECKPOINT.match(p.name))]
    return max(found) if found else None


def is_complete(run: PlannedRun, run_dir: Path) -> bool:
    """Whether ``run_dir`` holds the checkpoint of ``run``'s last planned iteration."""
    done = checkpoint_iteration(run_dir)
    return done is not None and done >= run.config.iterations


@dataclass
class RunRecord:
    """What the sweep knows about one run.

    Attributes:
        key: The run's key.
        status: One of :data:`STATUSES`.
        attempts: Attempts started so far (over every sweep invocation).
        resumes: How many of those attempts resumed from a checkpoint.
        error: Why the last attempt failed or stopped, or None.
        env_steps: Env steps done by the last attempt's end (from its progress file).
        seconds: Wall time of all attempts together.
        final: The final evaluation's means (reward, costs, ...), once complete.
    """

    key: str
    status: str = PENDING
    attempts: int = 0
    resumes: int = 0
    error: str | None = None
    env_steps: int = 0
    seconds: float = 0.0
    final: dict[str, float] | None = None

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> RunRecord:
        known = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in values.items() if k in known})


@dataclass
class SweepState:
    """A sweep's records and how it was launched.

    Attributes:
        launch: The spec, command, commit and executor of the latest invocation.
        records: One record per run key.
    """

    launch: dict[str, Any] = field(default_factory=dict)
    records: dict[str, RunRecord] = field(default_factory=dict)

    @classmethod
    def load(cls, folder: SweepFolder) -> SweepState:
        """The state in ``folder/sweep.json``; empty if there is none yet."""
        path = folder.state_file
        if not path.is_file():
            return cls()
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError) as error:
            raise ArtifactError(
                f"{path} is unreadable ({error.__class__.__name__})",
                "delete it: the run folders hold the truth and the next sweep rebuilds it",
            ) from None
        if data.get("format") != STATE_FORMAT:
            raise ArtifactError(
                f"{path} was written by another smallctl version",
                "delete it; the next sweep rebuilds it from the run folders",
            )
        return cls(
            launch=data.get("launch", {}), records={r["key"]: RunRecord.from_dict(r) for r in data.get("runs", [])}
        )

    def reconcile(self, folder: SweepFolder, runs: Sequence[PlannedRun]) -> None:
        """Bring the records of ``runs`` in line with their run folders (see the module docstring).

        Records of runs no longer planned are dropped (their folders stay).
        """
        records: dict[str, RunRecord] = {}
        for run in runs:
            record = self.records.get(run.key) or RunRecord(run.key)
            run_dir = folder.run_dir(run.key)
            if is_complete(run, run_dir):
                record.status, record.error = COMPLETE, None
            elif record.status == RUNNING:
                record.status, record.error = INTERRUPTED, "the sweep process stopped while this run was running"
            elif record.status == COMPLETE:  # its folder lost the final checkpoint since
                record.status = INTERRUPTED if checkpoint_iteration(run_dir) is not None else PENDING
            records[run.key] = record
        self.records = records

    def counts(self) -> dict[str, int]:
        """How many runs have each status."""
        out = dict.fromkeys(STATUSES, 0)
        for record in self.records.values():
            out[record.status] += 1
        return out

    def rows(self, runs: Sequence[PlannedRun], folder: SweepFolder) -> list[dict[str, Any]]:
        """One flat row per planned run: its axes, run folder (relative to the sweep folder), record
        and final evaluation."""
        out = []
        for run in runs:
            record = self.records[run.key]
            row: dict[str, Any] = {
                "key": run.key,
                "env": run.env,
                "algo": run.algo,
                "variant": run.variant,
                "n_agents": run.n_agents,
                "seed": run.seed,
                "steps": run.config.steps,
                "run_dir": str(folder.run_dir(run.key).relative_to(folder.path)),
            }
            row.update({k: v for k, v in asdict(record).items() if k not in ("key", "final")})
            row.update({f"final_{k}": v for k, v in (record.final or {}).items()})
            out.append(row)
        return out

    def save(self, folder: SweepFolder, runs: Sequence[PlannedRun]) -> None:
        """Write ``sweep.json`` and ``sweep.parquet`` atomically."""
        rows = self.rows(runs, folder)
        data = {
            "format": STATE_FORMAT,
            "launch": self.launch,
            "counts": self.counts(),
            "runs": [{**row, "final": self.records[row["key"]].final} for row in rows],
        }
        with atomic_path(folder.state_file) as tmp:
            tmp.write_text(json.dumps(data, indent=2, sort_keys=True, default=str) + "\n", encoding="utf-8")
        if rows:
            columns = list(dict.fromkeys(k for row in rows for k in row))  # final_* columns appear once a run completes
            table = pa.Table.from_pylist([{k: row.get(k) for k in columns} for row in rows])
            with atomic_path(folder.table_file) as tmp:
                pq.write_table(table, tmp)
