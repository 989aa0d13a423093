"""Compute-once memoisation of expensive results (model answers, embeddings) across runs.

A :class:`Memo` wraps a ``diskcache.Cache`` (SQLite-backed, so it is safe for several
processes at once, and a write killed half-way is rolled back rather than left corrupt).
Keys are stable hashes of their parts, e.g. ``(model_id, prompt_version, prompt)``.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import diskcache

from smallctl.hashing import stable_hash

T = TypeVar("T")


class Memo:
    """A persistent map from key parts to computed values."""

    def __init__(self, directory: Path) -> None:
        """Open (creating if needed) the cache stored in ``directory``."""
        self.directory = Path(directory)
        self._cache = diskcache.Cache(str(self.directory))

    @staticmethod
    def key(*parts: Any) -> str:
        """The stable key for ``parts`` (JSON-representable values)."""
        return stable_hash(*parts)

    def get(self, parts: tuple[Any, ...]) -> Any | None:
        """The value stored for ``parts``, or None if there is none."""
        return self._cache.get(self.key(*parts))

    def __contains__(self, parts: tuple[Any, ...]) -> bool:
        return self.key(*parts) in self._cache

    def get_or_compute(self, parts: tuple[Any, ...], compute: Callable[[], T]) -> T:
        """The value stored for ``parts``; if absent, ``compute()`` it, store it, return it."""
        key = self.key(*parts)
        missing = _Missing
        value = self._cache.get(key, default=missing)
        if value is missing:
            value = compute()
            self._cache.set(key, value)
        return value

    def __len__(self) -> int:
        return len(self._cache)

    def close(self) -> None:
        """Close the underlying SQLite connection."""
        self._cache.close()

    def __enter__(self) -> Memo:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class _Missing:
    """Sentinel for "no stored value" (None is a storable value)."""

