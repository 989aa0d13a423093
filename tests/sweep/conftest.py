"""Fixtures for the sweep tests: worker subprocesses that can import the fake trainer."""

import os
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
FAKE_TARGET = "fake_training:train"
"""The stand-in trainer of :mod:`fake_training`, for the scheduling and resume tests."""


@pytest.fixture
def fake_workers(monkeypatch):
    """Let worker subprocesses import ``fake_training``; clear its misbehaviour switches."""
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(filter(None, [str(HERE), os.environ.get("PYTHONPATH")])))
    for name in ("FAKE_TRAIN_CRASH", "FAKE_TRAIN_FAIL", "FAKE_TRAIN_DELAY"):
        monkeypatch.delenv(name, raising=False)
    return FAKE_TARGET


@pytest.fixture(scope="session")
def cost_tables():
    """``cost_tables(workspace, env_id)``: see :func:`write_cost_tables`."""
    return write_cost_tables


def write_cost_tables(workspace, env_id, variant="full"):
    """Write a cost table for ``env_id`` into ``workspace`` without the language models, so the
    real trainer can run in these tests: E_l is a one-hot of each constraint's labels and ĉ is
    the ground truth (a perfect cost model). It is a test input, not the precompute stage's output."""
    import pyarrow as pa

    from smallctl.core.artifacts import fingerprint, write_artifact
    from smallctl.core.constraint_sets import constraint_set
    from smallctl.core.cost_model import CONSTRAINTS_SPEC, COST_TABLE_SPEC, DESCRIPTIONS_SPEC, artifact_path
    from smallctl.envs import env_spec, make
    from smallctl.language.stages.precompute import ground_truth

    family = env_spec(env_id).family
    env = make(env_id)
    descriptions = list(env.descriptions)
    env.close()
    records = [r for r in constraint_set(family) if r.split in ("train", "test")]
    hazards = sorted({h for r in records for h in r.forbids})
    embeddings = [[float(h in r.forbids) for h in hazards] + [float(r.collisions)] for r in records]
    matrix = ground_truth(family, descriptions, records)
    truth = [[None] * len(descriptions) for _ in records] if matrix is None else matrix.tolist()
    cost = [float(bool(t)) for row in truth for t in row]  # families without a ground-truth rule get ĉ = 0
    tables = {
        DESCRIPTIONS_SPEC: pa.table(
            {
                "description_id": list(range(len(descriptions))),
                "text": descriptions,
                "embedding": [[0.0] * len(embeddings[0])] * len(descriptions),
                "embedded_texts": [[d] for d in descriptions],
                "observed": [True] * len(descriptions),
            }
        ),
        CONSTRAINTS_SPEC: pa.table(
            {
                "constraint_id": [r.id for r in records],
                "split": [r.split for r in records],
                "source": [r.source for r in records],
                "style": [r.style for r in records],
                "text": [r.text for r in records],
                "condensed": [r.text for r in records],
                "embedding": embeddings,
                "forbids": [list(r.forbids) for r in records],
                "collisions": [r.collisions for r in records],
            }
        ),
        COST_TABLE_SPEC: pa.table(
            {
                "constraint_id": [r.id for r in records for _ in descriptions],
                "split": [r.split for r in records for _ in descriptions],
                "source": [r.source for r in records for _ in descriptions],
                "style": [r.style for r in records for _ in descriptions],
                "description_id": [d for _ in records for d in range(len(descriptions))],
                "sim": [1.0] * len(cost),
                "v": cost,
                "p_yes": cost,
                "cost": cost,
                "gt_violation": [t for row in truth for t in row],
            }
        ),
    }
    config = {"test_fixture": "one-hot E_l, ground-truth cost", "env_id": env_id, "variant": variant}
    for spec, table in tables.items():
        write_artifact(artifact_path(workspace, env_id, variant, spec), table, spec, config, fingerprint(config))
