"""A run folder: ``runs/<env>__<algo>__s<seed>__<time>/``, self-describing and resumable.

It holds ``config.json`` (the resolved training config and what the run was built from),
``metrics.parquet`` (one row per iteration), ``eval.parquet`` (one row per evaluation
episode) and ``checkpoints/``. Parquet files are rewritten atomically (temporary file in the
same folder, then ``os.replace``).
"""

from __future__ import annotations

import json
import re
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from smallctl.core.atomic import atomic_path
from smallctl.core.errors import ArtifactError, ConfigError
from smallctl.rl.train.checkpoint import list_checkpoints

CONFIG_FILE = "config.json"
METRICS_FILE = "metrics.parquet"
EVAL_FILE = "eval.parquet"
CHECKPOINTS = "checkpoints"


def run_name(env_id: str, algo: str, seed: int, started: float) -> str:
    """``<env>__<algo>__s<seed>__<YYYYmmdd-HHMMSS>``, with characters unsafe in paths replaced."""
    env = re.sub(r"[^A-Za-z0-9_.-]+", "-", env_id)
    return f"{env}__{algo}__s{seed}__{time.strftime('%Y%m%d-%H%M%S', time.localtime(started))}"


@dataclass(frozen=True)
class RunFolder:
    """The files of one training run.

    Attributes:
        path: The run folder.
    """

    path: Path

    @classmethod
    def create(cls, runs: Path, env_id: str, algo: str, seed: int, config: dict[str, Any]) -> RunFolder:
        """Make a new run folder under ``runs``, named by :func:`run_name`, and write its ``config.json``."""
        runs.mkdir(parents=True, exist_ok=True)
        base = run_name(env_id, algo, seed, time.time())
        path, suffix = runs / base, 1
        while True:
            try:
                path.mkdir()
                break
            except FileExistsError:
                suffix += 1
                path = runs / f"{base}-{suffix}"
        return cls._start(path, config)

    @classmethod
    def create_at(cls, path: Path, config: dict[str, Any]) -> RunFolder:
        """Make the run folder ``path`` (which must not exist yet) and write its ``config.json``."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        try:
            path.mkdir()
        except FileExistsError:
            raise ConfigError(
                f"run folder {path} already exists", "resume it with --resume, or pick another folder"
            ) from None
        return cls._start(path, config)

    @classmethod
    def _start(cls, path: Path, config: dict[str, Any]) -> RunFolder:
        run = cls(path)
        run.checkpoints.mkdir()
        run.write_config(config)
        return run

    @classmethod
    def open(cls, path: Path) -> RunFolder:
        """An existing run folder; a one-line ArtifactError if it is not one."""
        path = Path(path)
        if not path.is_dir():
            raise ArtifactError(
                f"run folder {path} not found", "pass a folder under <workspace>/runs made by 'smallctl train'"
            )
        if not (path / CONFIG_FILE).is_file():
            raise ArtifactError(
                f"{path} has no {CONFIG_FILE}, so it is not a training run", "pass a folder made by 'smallctl train'"
            )
        return cls(path)

    @property
    def checkpoints(self) -> Path:
        """The checkpoint folder."""
        return self.path / CHECKPOINTS

    def latest_checkpoint(self) -> Path:
        """The newest checkpoint; an ArtifactError if there is none."""
        found = list_checkpoints(self.checkpoints)
        if not found:
            raise ArtifactError(f"run {self.path} has no checkpoint yet", "train it longer, or start a new run")
        return found[-1]

    def write_config(self, config: dict[str, Any]) -> None:
        """Write ``config.json`` atomically."""
        text = json.dumps(config, indent=2, sort_keys=True)
        with atomic_path(self.path / CONFIG_FILE) as tmp:
            tmp.write_text(text + "\n", encoding="utf-8")

    def read_config(self) -> dict[str, Any]:
        """``config.json`` as a dict; a corrupt file is an ArtifactError."""
        try:
            return json.loads((self.path / CONFIG_FILE).read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError) as error:
            raise ConfigError(
                f"{self.path / CONFIG_FILE} is unreadable ({error.__class__.__name__})", "start a new run"
            ) from None

    def write_rows(self, name: str, rows: Sequence[dict[str, Any]]) -> None:
        """Replace Parquet file ``name`` by ``rows`` (a list of flat dicts), atomically."""
        if rows:
            table = pa.Table.from_pylist(list(rows))
            with atomic_path(self.path / name) as tmp:
                pq.write_table(table, tmp)

    def read_rows(self, name: str) -> list[dict[str, Any]]:
        """The rows of Parquet file ``name`` (empty if it does not exist yet)."""
        path = self.path / name
        if not path.is_file():
            return []
        try:
            return pq.read_table(path).to_pylist()
        except (OSError, pa.ArrowInvalid) as error:
            raise ArtifactError(
                f"{path} is corrupt ({error.__class__.__name__})", "delete it; it is rewritten from the next checkpoint"
            ) from None
