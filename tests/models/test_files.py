"""Atomic model-folder writes and content fingerprints."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from smallctl.language.models.files import (
    MANIFEST,
    atomic_directory,
    compute_fingerprint,
    folder_fingerprint,
    write_manifest,
)

_WRITER = """
import sys, time
from pathlib import Path
from smallctl.language.models.files import atomic_directory
with atomic_directory(Path(sys.argv[1])) as folder:
    (folder / "weights.bin").write_bytes(b"x" * 1000)
    (Path(sys.argv[1]).parent / "ready").write_text("1")
    time.sleep(60)
"""


def test_a_killed_writer_leaves_no_folder_and_its_leftovers_are_swept(tmp_path):
    final = tmp_path / "model"
    child = subprocess.Popen([sys.executable, "-c", _WRITER, str(final)])
    try:
        deadline = time.monotonic() + 30
        while not (tmp_path / "ready").exists():
            assert time.monotonic() < deadline, "the writer never started"
            assert child.poll() is None, "the writer died"
            time.sleep(0.05)
        os.kill(child.pid, signal.SIGKILL)
        child.wait(timeout=10)
    finally:
        if child.poll() is None:
            child.kill()
    assert not final.exists()
    leftovers = [p for p in tmp_path.iterdir() if p.name.startswith(".partial-model-")]
    assert len(leftovers) == 1
    with atomic_directory(final) as folder:
        (folder / "weights.bin").write_bytes(b"y")
    assert (final / "weights.bin").read_bytes() == b"y"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".partial-")]


def test_an_error_mid_write_keeps_the_old_folder(tmp_path):
    final = tmp_path / "model"
    with atomic_directory(final) as folder:
        (folder / "weights.bin").write_bytes(b"old")
    with pytest.raises(RuntimeError):
        with atomic_directory(final) as folder:
            (folder / "weights.bin").write_bytes(b"half")
            raise RuntimeError("killed")
    assert (final / "weights.bin").read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model"]


def test_a_second_write_replaces_the_folder(tmp_path):
    final = tmp_path / "model"
    for content in (b"one", b"two"):
        with atomic_directory(final) as folder:
            (folder / "weights.bin").write_bytes(content)
    assert (final / "weights.bin").read_bytes() == b"two"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model"]


def test_fingerprint_follows_content_and_is_kept_in_the_manifest(tmp_path):
    (tmp_path / "a.bin").write_bytes(b"abc")
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "b.json").write_text("{}")
    first = compute_fingerprint(tmp_path)
    assert compute_fingerprint(tmp_path) == first
    assert write_manifest(tmp_path, {"name": "x"}) == first
    assert (tmp_path / MANIFEST).is_file() and folder_fingerprint(tmp_path) == first
    (tmp_path / "a.bin").write_bytes(b"abd")
    assert compute_fingerprint(tmp_path) != first
