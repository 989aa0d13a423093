"""Stage outputs as Parquet files that describe themselves.

Every artifact carries, in its Parquet key-value metadata, the stage that wrote it, its
schema version, the smallctl version, the resolved config (JSON) and a fingerprint: a stable
hash of that config and of the fingerprints of the stage's inputs. A stage whose output
already holds the fingerprint it would write is skipped (:func:`run_stage`).

Writes are atomic: the table goes to a temporary file in the same folder, which then replaces
the target with ``os.replace``, so a crash leaves either the old file or the new one.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq
from rich.console import Console

from smallctl import __version__
from smallctl.core.atomic import atomic_path
from smallctl.core.errors import ArtifactError
from smallctl.core.hashing import canonical_json, stable_hash

_PREFIX = "smallctl."


@dataclass(frozen=True)
class ArtifactSpec:
    """What an artifact must look like, checked by :func:`read_artifact`.

    Attributes:
        name: The artifact's name, e.g. ``"cost_table"``.
        stage: The stage that writes it, e.g. ``"precompute"``.
        schema_version: Bumped whenever the columns or their meaning change; a file with
            another version is refused as outdated.
        columns: Columns the file must have (it may have more).
        made_by: The command that makes it, quoted in errors, e.g.
            ``"smallctl precompute --env grid-onepath"``.
    """

    name: str
    stage: str
    schema_version: int
    columns: tuple[str, ...]
    made_by: str


@dataclass(frozen=True)
class Artifact:
    """An artifact read from disk.

    Attributes:
        path: Where it was read from.
        table: Its data.
        config: The resolved config of the stage run that wrote it.
        fingerprint: The fingerprint it was written with.
    """

    path: Path
    table: pa.Table
    config: dict[str, Any]
    fingerprint: str


def fingerprint(config: Mapping[str, Any], inputs: Sequence[str] = ()) -> str:
    """A stable hash of a stage's resolved ``config`` and its inputs' fingerprints."""
    return stable_hash(dict(config), list(inputs))


def write_artifact(
    path: Path, table: pa.Table, spec: ArtifactSpec, config: Mapping[str, Any], fingerprint: str
) -> None:
    """Write ``table`` to ``path`` with its metadata, atomically."""
    missing = [c for c in spec.columns if c not in table.column_names]
    if missing:
        raise ValueError(f"{spec.name} table lacks columns {missing}")
    metadata = dict(table.schema.metadata or {})
    metadata.update(
        {
            f"{_PREFIX}artifact".encode(): spec.name.encode(),
            f"{_PREFIX}stage".encode(): spec.stage.encode(),
            f"{_PREFIX}schema_version".encode(): str(spec.schema_version).encode(),
            f"{_PREFIX}version".encode(): __version__.encode(),
            f"{_PREFIX}config".encode(): canonical_json(dict(config)).encode(),
            f"{_PREFIX}fingerprint".encode(): fingerprint.encode(),
        }
    )
    with atomic_path(path) as temporary, open(temporary, "wb") as sink:
        pq.write_table(table.replace_schema_metadata(metadata), sink)
        sink.flush()
        os.fsync(sink.fileno())


def _metadata(path: Path, spec: ArtifactSpec | None) -> dict[str, str]:
    """The smallctl metadata of ``path``; raises ArtifactError if it is missing or unreadable."""
    made_by = f"run '{spec.made_by}' to make it" if spec else "rerun the stage that makes it"
    if not path.is_file():
        raise ArtifactError(f"artifact {path} is missing", made_by)
    try:
        raw = pq.read_schema(path).metadata or {}
    except (pa.ArrowException, OSError) as error:
        raise ArtifactError(
            f"artifact {path} is corrupt ({error.__class__.__name__})", f"delete it and {made_by}"
        ) from error
    found = {k.decode()[len(_PREFIX) :]: v.decode() for k, v in raw.items() if k.startswith(_PREFIX.encode())}
    if "fingerprint" not in found:
        raise ArtifactError(f"{path} is not a smallctl artifact (no metadata)", f"delete it and {made_by}")
    return found


def stored_fingerprint(path: Path) -> str | None:
    """The fingerprint stored in ``path``, or None if it is missing, corrupt or foreign."""
    try:
        return _metadata(Path(path), None)["fingerprint"]
    except ArtifactError:
        return None


def read_artifact(path: Path, spec: ArtifactSpec) -> Artifact:
    """Read ``path``, checking it is a ``spec`` artifact of the current schema with its columns.

    A missing, corrupt, foreign or outdated file raises ArtifactError naming the file and
    the command that makes it.
    """
    path = Path(path)
    meta = _metadata(path, spec)
    fix = f"run '{spec.made_by} --force' to rebuild it"
    if meta.get("artifact") != spec.name:
        raise ArtifactError(f"{path} holds a {meta.get('artifact')!r} artifact, not {spec.name!r}", fix)
    if meta.get("schema_version") != str(spec.schema_version):
        raise ArtifactError(
            f"{path} has schema version {meta.get('schema_version')}, this smallctl reads {spec.schema_version}", fix
        )
    try:
        table = pq.read_table(path)
    except (pa.ArrowException, OSError) as error:
        raise ArtifactError(f"artifact {path} is corrupt ({error.__class__.__name__})", fix) from error
    missing = [c for c in spec.columns if c not in table.column_names]
    if missing:
        raise ArtifactError(f"{path} lacks columns {', '.join(missing)}", fix)
    return Artifact(path=path, table=table, config=json.loads(meta["config"]), fingerprint=meta["fingerprint"])


def run_stage(
    path: Path,
    spec: ArtifactSpec,
    config: Mapping[str, Any],
    inputs: Sequence[str],
    compute: Callable[[], pa.Table],
    *,
    force: bool = False,
    console: Console | None = None,
) -> tuple[Artifact, bool]:
    """Make the ``spec`` artifact at ``path`` unless it is up to date.

    The artifact is up to date when its stored fingerprint equals the fingerprint of
    ``config`` and ``inputs``; then it is read and returned with ``False``. Otherwise (or with
    ``force``) ``compute()`` builds the table, which is written atomically and returned with
    ``True``.
    """
    path = Path(path)
    expected = fingerprint(config, inputs)
    if not force and stored_fingerprint(path) == expected:
        try:
            artifact = read_artifact(path, spec)
        except ArtifactError as error:
            if console is not None:
                console.print(f"[yellow]rebuilding {spec.name}[/]: {error}")
        else:
            if console is not None:
                console.print(f"[green]{spec.name} is up to date[/] ({path}); --force recomputes it")
            return artifact, False
    table = compute()
    write_artifact(path, table, spec, config, expected)
    return read_artifact(path, spec), True
