"""Stable hashes of JSON-like values and of smallctl's own training code, the same in every
process and on every machine."""

from __future__ import annotations

import functools
import hashlib
import json
from pathlib import Path
from typing import Any


def canonical_json(value: Any) -> str:
    """``value`` as JSON with sorted keys and no whitespace; tuples become lists.

    Raises TypeError for values JSON cannot represent, so a key never silently depends on
    an object's ``repr`` (which may hold a memory address).
    """
    return json.dumps(value, sort_keys=True, separators=(",", ":"), ensure_ascii=False, allow_nan=False)


def stable_hash(*parts: Any) -> str:
    """The SHA-256 hex digest of the canonical JSON of ``parts``."""
    return hashlib.sha256(canonical_json(list(parts)).encode("utf-8")).hexdigest()


TRAINING_CODE = ("rl", "envs", "core/cost_model.py")
"""The parts of the package a training run's result depends on, besides its config and cost table."""


@functools.lru_cache(maxsize=1)
def training_code_fingerprint() -> str:
    """SHA-256 over the path and bytes of every ``.py`` file of :data:`TRAINING_CODE`.

    A run folder records it, so a sweep can tell a run trained by other code (a changed learner,
    env or trainer) from one it may keep.
    """
    package = Path(__file__).resolve().parents[1]
    files = sorted(
        f
        for part in TRAINING_CODE
        for f in ([package / part] if part.endswith(".py") else (package / part).rglob("*.py"))
    )
    digest = hashlib.sha256()
    for path in files:
        digest.update(path.relative_to(package).as_posix().encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()
