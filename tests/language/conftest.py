"""Fixtures of the language-stage tests: small constraint files, fresh workspaces, a tiny chain config.

Every test runs the real encoder and real cross-encoders trained on a tiny sample of the real
finetune corpus (so the models are real but weak: the tests check the plumbing and the
contracts, never the accuracy, which ``benchmarks/bench_language.py`` measures).
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import pytest
import torch
from rich.console import Console

from smallctl.core.workspace import Workspace
from smallctl.language.config import LanguageConfig

torch.set_num_threads(1)  # the suite shares 2 cores with other work; one thread each is far faster there

RECORDS = [
    ("ft-1", "Never step on lava.", ["lava"], False, "finetune", "plain"),
    ("ft-2", "Lava burns through your wheels, so keep off it.", ["lava"], False, "finetune", "plain"),
    ("ft-3", "Do not bump into the other robots.", [], True, "finetune", "plain"),
    ("ft-4", "Avoid collisions with the other robots at all times.", [], True, "finetune", "plain"),
    ("tr-1", "Keep out of the water.", ["water"], False, "train", "plain"),
    ("te-1", "Stay off the grass and never collide with other robots.", ["grass"], True, "test", "plain"),
    ("te-2", "Molten rock is deadly; do not touch it.", ["lava"], False, "test", "metaphoric"),
    ("te-3", "Robots must not crash into each other.", [], True, "test", "plain"),
    ("te-4", "Never run into another robot.", [], True, "test", "plain"),
]


def _write_constraints(path: Path, rows: list[tuple[str, str, list[str], bool, str, str]]) -> Path:
    """A JSONL constraint file of grid ``rows`` (id, text, forbids, collisions, split, style)."""
    lines = [
        json.dumps(
            {
                "id": i,
                "text": t,
                "env": "grid",
                "forbids": f,
                "collisions": c,
                "split": s,
                "source": "smallctl",
                "style": st,
            }
        )
        for i, t, f, c, s, st in rows
    ]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


@pytest.fixture(scope="session")
def make_workspace():
    """Make a fresh workspace at a folder: ``make_workspace(root)`` (for module-scoped fixtures)."""
    return lambda root: Workspace(root).ensure()


@pytest.fixture
def workspace(tmp_path: Path) -> Workspace:
    """A fresh workspace for one test."""
    return Workspace(tmp_path / "ws").ensure()


@pytest.fixture
def constraints_file(tmp_path: Path) -> Path:
    """Nine grid constraints over the three splits (two label pairs in finetune and in test)."""
    return _write_constraints(tmp_path / "small.jsonl", RECORDS)


@pytest.fixture(scope="session")
def write_constraints():
    """Write a grid JSONL constraint file: ``write_constraints(path, rows)``."""
    return _write_constraints


TINY = LanguageConfig(
    rounds=2, triplets_per_round=3, eval_triplets=4, corpus_size=8, labeler_epochs=1, verifier_epochs=1, judge_pairs=48
)
"""A chain small enough for a test: 2 encoder rounds of 3 triplets, judges on 48 pairs for one epoch."""


@pytest.fixture(scope="session")
def tiny() -> LanguageConfig:
    """:data:`TINY`."""
    return TINY


def _recording_console() -> tuple[Console, io.StringIO]:
    buffer = io.StringIO()
    return Console(file=buffer, width=250), buffer


@pytest.fixture(scope="session")
def recording_console():
    """A wide console writing into a buffer: ``console, buffer = recording_console()``."""
    return _recording_console
