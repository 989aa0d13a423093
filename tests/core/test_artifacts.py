"""The artifact store: metadata, fingerprints, skipping, atomic writes, corrupt-file detection."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from smallctl.core import artifacts
from smallctl.core.artifacts import (
    ArtifactSpec,
    fingerprint,
    read_artifact,
    run_stage,
    stored_fingerprint,
    write_artifact,
)
from smallctl.core.errors import ArtifactError

SPEC = ArtifactSpec(name="numbers", stage="count", schema_version=2, columns=("x",), made_by="smallctl count")
CONFIG = {"n": 3, "name": "demo", "nested": {"b": [1, 2], "a": 0.5}}


def table(n: int = 3) -> pa.Table:
    return pa.table({"x": list(range(n))})


def test_metadata_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "numbers.parquet"
    write_artifact(path, table(), SPEC, CONFIG, fingerprint(CONFIG))
    artifact = read_artifact(path, SPEC)
    assert artifact.table.column("x").to_pylist() == [0, 1, 2]
    assert artifact.config == CONFIG
    assert artifact.fingerprint == fingerprint(CONFIG) == stored_fingerprint(path)
    meta = pq.read_schema(path).metadata
    assert meta[b"smallctl.stage"] == b"count"
    assert meta[b"smallctl.schema_version"] == b"2"
    assert meta[b"smallctl.version"]


def test_fingerprint_depends_on_config_and_inputs_not_key_order() -> None:
    reordered = {"nested": {"a": 0.5, "b": [1, 2]}, "name": "demo", "n": 3}
    assert fingerprint(CONFIG) == fingerprint(reordered)
    assert fingerprint(CONFIG) != fingerprint({**CONFIG, "n": 4})
    assert fingerprint(CONFIG, ["abc"]) != fingerprint(CONFIG, ["abd"])


def test_fingerprint_is_stable_across_processes() -> None:
    code = f"from smallctl.core.artifacts import fingerprint; print(fingerprint({CONFIG!r}, ['in1']))"
    outputs = {
        subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, check=True, env={"PYTHONHASHSEED": seed}
        ).stdout.strip()
        for seed in ("1", "2")
    }
    assert outputs == {fingerprint(CONFIG, ["in1"])}


def test_run_stage_skips_when_up_to_date_and_force_recomputes(tmp_path: Path) -> None:
    path = tmp_path / "numbers.parquet"
    calls = []

    def compute() -> pa.Table:
        calls.append(1)
        return table(len(calls))

    _, computed = run_stage(path, SPEC, CONFIG, ["in"], compute)
    assert computed and len(calls) == 1
    artifact, computed = run_stage(path, SPEC, CONFIG, ["in"], compute)
    assert not computed and len(calls) == 1 and artifact.table.num_rows == 1
    _, computed = run_stage(path, SPEC, {**CONFIG, "n": 9}, ["in"], compute)
    assert computed and len(calls) == 2
    _, computed = run_stage(path, SPEC, {**CONFIG, "n": 9}, ["changed input"], compute)
    assert computed and len(calls) == 3
    artifact, computed = run_stage(path, SPEC, {**CONFIG, "n": 9}, ["changed input"], compute, force=True)
    assert computed and len(calls) == 4 and artifact.table.num_rows == 4


def test_a_failed_write_keeps_the_old_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "numbers.parquet"
    write_artifact(path, table(3), SPEC, CONFIG, "old")

    def half_write(data: pa.Table, sink: object) -> None:
        sink.write(b"PAR1 half a file")  # type: ignore[attr-defined]
        raise RuntimeError("disk full")

    monkeypatch.setattr(artifacts.pq, "write_table", half_write)
    with pytest.raises(RuntimeError):
        write_artifact(path, table(5), SPEC, CONFIG, "new")
    monkeypatch.undo()
    assert read_artifact(path, SPEC).table.num_rows == 3
    assert sorted(p.name for p in tmp_path.iterdir()) == ["numbers.parquet"]


def test_a_killed_write_keeps_the_old_file(tmp_path: Path) -> None:
    path = tmp_path / "numbers.parquet"
    write_artifact(path, table(3), SPEC, CONFIG, "old")
    script = textwrap.dedent(f"""
        import os, signal
        import pyarrow as pa
        from smallctl.core import artifacts
        SPEC = artifacts.ArtifactSpec(
            name="numbers", stage="count", schema_version=2, columns=("x",), made_by="smallctl count"
        )
        CONFIG = {CONFIG!r}
        def die_mid_write(data, sink):
            sink.write(b"PAR1 half a file")
            sink.flush()
            os.kill(os.getpid(), signal.SIGKILL)
        artifacts.pq.write_table = die_mid_write
        artifacts.write_artifact({str(path)!r}, pa.table({{"x": list(range(9))}}), SPEC, CONFIG, "new")
    """)
    result = subprocess.run([sys.executable, "-c", script])
    assert result.returncode == -9
    artifact = read_artifact(path, SPEC)
    assert artifact.table.num_rows == 3 and artifact.fingerprint == "old"


@pytest.mark.parametrize("damage", ["truncate", "garbage", "empty"])
def test_corrupt_files_are_named_with_the_command_that_makes_them(tmp_path: Path, damage: str) -> None:
    path = tmp_path / "numbers.parquet"
    write_artifact(path, table(), SPEC, CONFIG, "fp")
    data = path.read_bytes()
    path.write_bytes({"truncate": data[: len(data) // 2], "garbage": b"not parquet at all" * 10, "empty": b""}[damage])
    with pytest.raises(ArtifactError) as error:
        read_artifact(path, SPEC)
    assert str(path) in str(error.value) and "smallctl count" in str(error.value)
    assert stored_fingerprint(path) is None


def test_missing_outdated_and_incomplete_artifacts_are_refused(tmp_path: Path) -> None:
    path = tmp_path / "numbers.parquet"
    with pytest.raises(ArtifactError, match="missing.*smallctl count"):
        read_artifact(path, SPEC)
    old = ArtifactSpec(name="numbers", stage="count", schema_version=1, columns=("x",), made_by="smallctl count")
    write_artifact(path, table(), old, CONFIG, "fp")
    with pytest.raises(ArtifactError, match="schema version 1"):
        read_artifact(path, SPEC)
    wider = ArtifactSpec(name="numbers", stage="count", schema_version=1, columns=("x", "y"), made_by="smallctl count")
    with pytest.raises(ArtifactError, match="lacks columns y"):
        read_artifact(path, wider)
    pq.write_table(table(), path)
    with pytest.raises(ArtifactError, match="not a smallctl artifact"):
        read_artifact(path, SPEC)


def test_run_stage_rebuilds_an_outdated_artifact_with_the_same_fingerprint(tmp_path: Path) -> None:
    path = tmp_path / "numbers.parquet"
    old = ArtifactSpec(name="numbers", stage="count", schema_version=1, columns=("x",), made_by="smallctl count")
    write_artifact(path, table(1), old, CONFIG, fingerprint(CONFIG))
    artifact, computed = run_stage(path, SPEC, CONFIG, [], lambda: table(2))
    assert computed and artifact.table.num_rows == 2
