"""Compute-once memoisation of expensive results (model answers, embeddings) across runs.

A :class:`Memo` wraps a ``diskcache.Cache`` (SQLite-backed, so it is safe for several
processes at once, and a write killed half-way is rolled back rather than left corrupt).
Keys are stable hashes of their parts, e.g. ``(model_id, prompt_version, prompt)``.

A damaged cache heals itself. It only holds derived answers, so losing it costs only time:
when SQLite reports its file as damaged (:func:`is_damage`: "database disk image is malformed"
or "file is not a database"), on opening or on any later read or write, the folder is moved
aside to ``<name>.corrupt-<UTC time>/`` (never deleted), one note on stderr says so, and a
fresh empty cache takes its place. Any other SQLite error (a locked database, a full disk, no
permission) is raised as it is.

Several processes may meet the same damage at once. The move is made under an exclusive lock
on ``.<name>.lock`` beside the folder, and only once SQLite's own ``PRAGMA quick_check``
confirms that the cache now at the path is damaged: a process that lost the race finds the
fresh cache there, leaves it alone and uses it (one that finds the folder gone mid-open waits
for the lock and opens the fresh one). A healthy cache is never moved.
"""

from __future__ import annotations

import fcntl
import sqlite3
from collections.abc import Callable, Iterator
from contextlib import closing, contextmanager
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, TypeVar

import diskcache
from diskcache.core import DBNAME
from rich.console import Console
from rich.markup import escape

from smallctl.core.errors import UserError
from smallctl.core.hashing import stable_hash

T = TypeVar("T")

DAMAGE_CODES = frozenset({sqlite3.SQLITE_CORRUPT, sqlite3.SQLITE_NOTADB})
"""SQLite's primary result codes for a file whose content is not a readable database."""


class Memo:
    """A persistent map from key parts to computed values."""

    def __init__(self, directory: Path) -> None:
        """Open (creating if needed) the cache stored in ``directory``; a damaged one is replaced."""
        self.directory = Path(directory)
        self._cache = self._open()

    @staticmethod
    def key(*parts: Any) -> str:
        """The stable key for ``parts`` (JSON-representable values)."""
        return stable_hash(*parts)

    def get(self, parts: tuple[Any, ...]) -> Any | None:
        """The value stored for ``parts``, or None if there is none."""
        key = self.key(*parts)
        return self._call(lambda cache: cache.get(key))

    def __contains__(self, parts: tuple[Any, ...]) -> bool:
        key = self.key(*parts)
        return self._call(lambda cache: key in cache)

    def get_or_compute(self, parts: tuple[Any, ...], compute: Callable[[], T]) -> T:
        """The value stored for ``parts``; if absent, ``compute()`` it, store it, return it."""
        key = self.key(*parts)
        missing = _Missing
        value = self._call(lambda cache: cache.get(key, default=missing))
        if value is missing:
            value = compute()
            self._call(lambda cache: cache.set(key, value))
        return value

    def __len__(self) -> int:
        return self._call(len)

    def close(self) -> None:
        """Close the underlying SQLite connection."""
        self._cache.close()

    def __enter__(self) -> Memo:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _open(self) -> diskcache.Cache:
        """The cache in ``directory``, replaced by a fresh one if SQLite finds it damaged."""
        try:
            return diskcache.Cache(str(self.directory))
        except sqlite3.DatabaseError as error:
            if not self._recoverable(error):
                raise
            return self._heal(error)

    def _call(self, operation: Callable[[diskcache.Cache], T]) -> T:
        """``operation(cache)``; if it finds the cache damaged, heal it and run it once more."""
        try:
            return operation(self._cache)
        except sqlite3.DatabaseError as error:
            if not self._recoverable(error):
                raise
            self._cache.close()
            self._cache = self._heal(error)
            return operation(self._cache)

    def _recoverable(self, error: sqlite3.DatabaseError) -> bool:
        """Whether ``error`` is damage, or the folder vanishing while another process moves it aside."""
        vanished = _code(error) == sqlite3.SQLITE_CANTOPEN and not self.directory.is_dir()
        return is_damage(error) or vanished

    def _heal(self, error: sqlite3.DatabaseError) -> diskcache.Cache:
        """Move the cache aside if ``error`` is damage and it is still there, note it, and open a fresh one.

        Everything happens under the lock, so of several processes that met the same damage
        exactly one moves it; the others find a healthy cache at the path and open that.
        """
        with _locked(self.directory.with_name(f".{self.directory.name}.lock")):
            if is_damage(error) and quick_check(self.directory / DBNAME) is not None:
                aside = _move_aside(self.directory, error)
                _note(
                    f"the memo cache {self.directory} was damaged ({error}); moved it to {aside} and started a "
                    "fresh one"
                )
            return diskcache.Cache(str(self.directory))


def is_damage(error: sqlite3.DatabaseError) -> bool:
    """Whether SQLite raised ``error`` because its file's content is not a readable database.

    True for SQLITE_CORRUPT ("database disk image is malformed", also a truncated file) and
    SQLITE_NOTADB ("file is not a database"); False for every other SQLite error, e.g.
    "database is locked", "disk I/O error" or "unable to open database file".
    """
    return _code(error) in DAMAGE_CODES


def _code(error: sqlite3.Error) -> int | None:
    """SQLite's primary result code behind ``error``, or None if it did not come from SQLite."""
    code = getattr(error, "sqlite_errorcode", None)
    return None if code is None else code & 0xFF


def quick_check(database: Path) -> str | None:
    """What SQLite's ``PRAGMA quick_check`` finds wrong with ``database``, or None if it is sound.

    A missing file is sound (there is nothing to move), and so is an empty one (SQLite reads
    it as an empty database). The file is opened read-write but never created. Errors other
    than damage (e.g. the database stays locked for a minute) are raised.
    """
    if not database.exists():
        return None
    try:
        with closing(sqlite3.connect(f"{database.absolute().as_uri()}?mode=rw", uri=True, timeout=60)) as connection:
            rows = connection.execute("PRAGMA quick_check").fetchall()
    except sqlite3.DatabaseError as error:
        if not is_damage(error):
            raise
        return str(error)
    return None if rows == [("ok",)] else "; ".join(str(row[0]) for row in rows)


@contextmanager
def _locked(path: Path) -> Iterator[None]:
    """Hold an exclusive ``flock`` on the file ``path`` (created if missing) for the block."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def _move_aside(directory: Path, error: sqlite3.DatabaseError) -> Path:
    """Rename ``directory`` to a new ``<name>.corrupt-<UTC time>[-N]`` beside it; return that path."""
    stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
    aside = directory.with_name(f"{directory.name}.corrupt-{stamp}")
    number = 1
    while aside.exists():  # under the lock, so no other process can take the name meanwhile
        number += 1
        aside = directory.with_name(f"{directory.name}.corrupt-{stamp}-{number}")
    try:
        directory.rename(aside)
    except OSError as os_error:
        raise UserError(
            f"the memo cache {directory} is damaged ({error}) and could not be moved aside: "
            f"{os_error.strerror or os_error}",
            f"move or delete {directory} by hand; it only holds answers smallctl can recompute",
        ) from error
    return aside


def _note(message: str) -> None:
    """Print ``message`` on stderr as one ``note:`` line."""
    Console(stderr=True, highlight=False, soft_wrap=True).print(f"[yellow]note[/]: {escape(message)}")


class _Missing:
    """Sentinel for "no stored value" (None is a storable value)."""
