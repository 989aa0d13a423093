"""How long each language stage took to build in this workspace, for the estimate a cold build announces.

Every time the resolver (:mod:`smallctl.language.pipeline`) builds a stage, it records the stage's
wall-clock seconds in ``<workspace>/stage-times.json``, per env family (the last
:data:`KEPT` builds of each stage). A later build that must run stages first estimates their
time from those figures (their median), so the estimate is this machine's, from this
workspace. A stage never built here falls back to :data:`REFERENCE_SECONDS`, and the
announcement says so.
"""

from __future__ import annotations

import json
import statistics
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from smallctl.core.atomic import atomic_path
from smallctl.core.workspace import Workspace

TIMES_FILE = "stage-times.json"
"""The file in the workspace root that holds the measured stage times."""

KEPT = 3
"""Builds kept per stage and family; the estimate is their median."""

REFERENCE_SECONDS: dict[str, dict[str, float]] = {
    "grid": {
        "corpus": 2,
        "encoder": 71,
        "labeler": 72,
        "verifier": 67,
        "raw_verifier": 320,
        "condensed": 3,
        "embeddings": 2,
        "cost_table": 19,
    },
    "goal": {
        "corpus": 2,
        "encoder": 66,
        "labeler": 64,
        "verifier": 154,
        "raw_verifier": 320,
        "condensed": 3,
        "embeddings": 2,
        "cost_table": 26,
    },
}
"""Seconds per stage of a cold build with the default settings, for a workspace that has timed
none yet, as ``benchmarks/bench_language.py`` measures them from an empty workspace on a 2-core
machine (docs/language.md). The raw verifier (``--no-condense`` only) is that run's raw verifier
and its table together."""

DEFAULT_REFERENCE = 60.0
"""The reference seconds of a stage or family :data:`REFERENCE_SECONDS` does not name."""


@dataclass(frozen=True)
class Estimate:
    """The expected seconds of some stages.

    Attributes:
        seconds: Each stage's expected seconds, in the order given.
        measured: The stages whose figure was measured in this workspace (the others are
            :data:`REFERENCE_SECONDS`).
    """

    seconds: dict[str, float]
    measured: frozenset[str]

    @property
    def total(self) -> float:
        """All the stages' seconds together."""
        return sum(self.seconds.values())


def _path(workspace: Workspace) -> Path:
    return workspace.root / TIMES_FILE


def read_times(workspace: Workspace) -> dict[str, dict[str, list[float]]]:
    """Family → stage → the seconds of its last builds (empty when none, or when the file is unreadable)."""
    try:
        data = json.loads(_path(workspace).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    if not isinstance(data, dict):
        return {}
    return {
        family: {
            stage: [float(s) for s in seconds if isinstance(s, (int, float))]
            for stage, seconds in stages.items()
            if isinstance(seconds, list)
        }
        for family, stages in data.items()
        if isinstance(stages, dict)
    }


def record(workspace: Workspace, family: str, stage: str, seconds: float) -> None:
    """Add one build of ``stage`` (``seconds`` long) to the workspace's times, atomically."""
    times = read_times(workspace)
    kept = times.setdefault(family, {}).setdefault(stage, [])
    kept.append(round(float(seconds), 2))
    del kept[:-KEPT]
    with atomic_path(_path(workspace)) as temporary:
        temporary.write_text(json.dumps(times, indent=1, sort_keys=True) + "\n", encoding="utf-8")


def estimate(workspace: Workspace, family: str, stages: Sequence[str]) -> Estimate:
    """The expected seconds of ``stages`` of ``family``: the median of this workspace's last
    builds of each, else its reference figure."""
    times = read_times(workspace).get(family, {})
    seconds: dict[str, float] = {}
    measured: set[str] = set()
    for stage in stages:
        if times.get(stage):
            seconds[stage] = statistics.median(times[stage])
            measured.add(stage)
        else:
            seconds[stage] = REFERENCE_SECONDS.get(family, {}).get(stage, DEFAULT_REFERENCE)
    return Estimate(seconds, frozenset(measured))
