"""What a stage run hands back: the artifact it made or read, and whether this run computed it."""

from __future__ import annotations

from dataclasses import dataclass

from smallctl.core.artifacts import Artifact


@dataclass(frozen=True)
class StageResult:
    """What one stage run made.

    Attributes:
        artifact: The stage's artifact.
        computed: False when it was up to date and read back instead.
    """

    artifact: Artifact
    computed: bool
