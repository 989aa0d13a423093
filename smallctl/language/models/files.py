"""Model folders on disk: atomic writes, content fingerprints and loading on first use.

A model folder smallctl writes (the converted SmolLM2 decoder, the labeler, the verifier, a
fine-tuned encoder) is built in a temporary sibling folder and moved into place with
``os.replace`` by :func:`atomic_directory`, so a process killed mid-write leaves either the
old folder or the new one, never a half-written one. The folder then holds a manifest,
:data:`MANIFEST`, recording its fingerprint, so reloading it does not re-hash the weights.

A fingerprint (:func:`folder_fingerprint`) identifies a folder's contents; it goes into model
ids, hence into memo keys, so new weights never reuse answers cached for the old ones.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any, Generic, TypeVar

T = TypeVar("T")

MANIFEST = "smallctl-model.json"
"""The manifest file smallctl writes into every model folder it makes."""

_PARTIAL = ".partial-"
_FULL_HASH_LIMIT = 512 * 1024 * 1024
_SAMPLE = 1024 * 1024


def _file_digest(path: Path) -> str:
    """SHA-256 of a file; for files over 512 MiB, of its size and three 1 MiB samples.

    Sampling keeps a user's multi-GB checkpoint cheap to identify; every folder smallctl
    writes itself is small enough to be hashed in full.
    """
    size = path.stat().st_size
    digest = hashlib.sha256(str(size).encode())
    with path.open("rb") as handle:
        if size <= _FULL_HASH_LIMIT:
            while chunk := handle.read(1 << 22):
                digest.update(chunk)
        else:
            for offset in (0, size // 2, size - _SAMPLE):
                handle.seek(offset)
                digest.update(handle.read(_SAMPLE))
    return digest.hexdigest()


def compute_fingerprint(folder: Path) -> str:
    """A SHA-256 over every file in ``folder`` (relative path + content digest), manifest excluded."""
    folder = Path(folder)
    digest = hashlib.sha256()
    for path in sorted(p for p in folder.rglob("*") if p.is_file() and p.name != MANIFEST):
        digest.update(path.relative_to(folder).as_posix().encode())
        digest.update(_file_digest(path).encode())
    return digest.hexdigest()


def read_manifest(folder: Path) -> dict[str, Any] | None:
    """The manifest of a folder smallctl wrote, or None if it has none (or an unreadable one)."""
    try:
        manifest = json.loads((Path(folder) / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return manifest if isinstance(manifest, dict) and isinstance(manifest.get("fingerprint"), str) else None


def folder_fingerprint(folder: Path) -> str:
    """The fingerprint of a model folder: from its manifest if smallctl wrote it, else computed."""
    manifest = read_manifest(folder)
    return manifest["fingerprint"] if manifest else compute_fingerprint(folder)


def write_manifest(folder: Path, info: Mapping[str, Any]) -> str:
    """Fingerprint ``folder``, write its manifest (``info`` plus the fingerprint), return the fingerprint."""
    fingerprint = compute_fingerprint(folder)
    manifest = {**info, "fingerprint": fingerprint}
    (Path(folder) / MANIFEST).write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n", encoding="utf-8")
    return fingerprint


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_stale_partials(parent: Path, name: str) -> None:
    """Delete temporary folders for ``name`` left in ``parent`` by processes that died mid-write."""
    for path in Path(parent).glob(f"{_PARTIAL}{name}-*"):
        pid = path.name[len(_PARTIAL) + len(name) + 1 :].split("-", 1)[0]
        if pid.isdigit() and not _pid_alive(int(pid)):
            shutil.rmtree(path, ignore_errors=True)


@contextlib.contextmanager
def atomic_directory(final: Path) -> Iterator[Path]:
    """Build a folder at a temporary path, then move it to ``final`` in one step.

    Yields the temporary folder (a sibling of ``final``, named after the writing process).
    If the block raises, the temporary folder is deleted and ``final`` is untouched. On
    success an existing ``final`` is first moved aside and deleted after the new folder is in
    place; a process killed between those two renames leaves no ``final`` (it is then rebuilt),
    never a partial one. Temporary folders of dead processes are swept on the next write.
    """
    final = Path(final)
    final.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_partials(final.parent, final.name)
    temporary = Path(tempfile.mkdtemp(prefix=f"{_PARTIAL}{final.name}-{os.getpid()}-", dir=final.parent))
    temporary.chmod(0o755)
    try:
        yield temporary
        old = None
        if final.exists():
            old = Path(tempfile.mkdtemp(prefix=f"{_PARTIAL}{final.name}-{os.getpid()}-old-", dir=final.parent))
            os.replace(final, old / final.name)
        os.replace(temporary, final)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    finally:
        if temporary.exists():
            shutil.rmtree(temporary, ignore_errors=True)


class Lazy(Generic[T]):
    """A value made on first use: a model's weights, loaded only when some answer is not memoised.

    A rerun whose every answer is in the memo then never pays for importing and loading the
    model (seconds to tens of seconds on 2 cores).
    """

    def __init__(self, make: Callable[[], T]) -> None:
        self._make = make
        self._value: T | None = None

    @property
    def loaded(self) -> bool:
        """Whether the value has been made."""
        return self._value is not None

    def get(self) -> T:
        """The value, made now if it was not yet."""
        if self._value is None:
            self._value = self._make()
        return self._value
