"""What a stage run hands back: the artifact it made or read, and whether this run computed it."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Generic, TypeVar

A = TypeVar("A")
"""The type of a stage's artifact: an :class:`~smallctl.core.artifacts.Artifact`, or a typed
bundle of the artifacts a stage writes together."""


@dataclass(frozen=True)
class StageResult(Generic[A]):
    """What one stage run made.

    Attributes:
        artifact: The stage's artifact (or bundle of artifacts).
        computed: False when it was up to date and read back instead.
    """

    artifact: A
    computed: bool
