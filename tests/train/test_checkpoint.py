"""Checkpoint files: weights-only loading, atomic writes, the newest K kept, corrupt files refused."""

import numpy as np
import pytest
import torch

from smallctl.core.errors import ArtifactError
from smallctl.rl.train.checkpoint import (
    list_checkpoints,
    load_checkpoint,
    restore_rng_states,
    rng_states,
    save_checkpoint,
    to_safe,
)


def test_keeps_the_newest_k_and_leaves_no_temporary_files(tmp_path):
    for iteration in range(1, 6):
        save_checkpoint(tmp_path, iteration, {"iteration": iteration, "w": torch.ones(3) * iteration}, keep=2)
    assert [p.name for p in list_checkpoints(tmp_path)] == ["ckpt-00000004.pt", "ckpt-00000005.pt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ckpt-00000004.pt", "ckpt-00000005.pt"]
    assert torch.equal(load_checkpoint(tmp_path / "ckpt-00000005.pt")["w"], torch.full((3,), 5.0))


def test_a_failed_write_keeps_the_previous_checkpoint(tmp_path):
    save_checkpoint(tmp_path, 1, {"value": 1}, keep=3)

    class Unpicklable:
        def __reduce__(self):
            raise RuntimeError("boom")

    with pytest.raises(RuntimeError, match="boom"):
        save_checkpoint(tmp_path, 2, {"value": Unpicklable()}, keep=3)
    assert [p.name for p in tmp_path.iterdir()] == ["ckpt-00000001.pt"]
    assert load_checkpoint(tmp_path / "ckpt-00000001.pt")["value"] == 1


def test_corrupt_missing_and_foreign_files_are_artifact_errors(tmp_path):
    bad = tmp_path / "ckpt-00000001.pt"
    bad.write_bytes(b"\x00garbage")
    with pytest.raises(ArtifactError, match="is corrupt"):
        load_checkpoint(bad)
    with pytest.raises(ArtifactError, match="not found"):
        load_checkpoint(tmp_path / "nope.pt")
    foreign = tmp_path / "foreign.pt"
    torch.save({"format": 99}, foreign)
    with pytest.raises(ArtifactError, match="has format 99, this smallctl reads format"):
        load_checkpoint(foreign)
    older = tmp_path / "older.pt"
    torch.save(
        {"format": 3, "iteration": 1}, older
    )  # written before the input normalisers and the multipliers' Adam moments
    with pytest.raises(ArtifactError, match="has format 3") as refused:
        load_checkpoint(older)
    assert "start a new run" in str(refused.value)
    arbitrary = tmp_path / "code.pt"
    torch.save({"format": 1, "obj": np.random.default_rng(0)}, arbitrary)  # a pickled object weights_only refuses
    with pytest.raises(ArtifactError, match="is corrupt or not a smallctl checkpoint"):
        load_checkpoint(arbitrary)


def test_rng_states_round_trip_through_a_weights_only_checkpoint(tmp_path):
    generator = torch.Generator().manual_seed(5)
    np.random.seed(1)
    torch.manual_seed(2)
    save_checkpoint(tmp_path, 1, {"rng": rng_states(generator), "array": to_safe(np.arange(4))}, keep=1)
    expected = (torch.rand(3), np.random.rand(3), torch.randint(10, (3,), generator=generator))
    state = load_checkpoint(tmp_path / "ckpt-00000001.pt")
    restore_rng_states(state["rng"], generator)
    again = (torch.rand(3), np.random.rand(3), torch.randint(10, (3,), generator=generator))
    assert (
        torch.equal(expected[0], again[0])
        and np.array_equal(expected[1], again[1])
        and torch.equal(expected[2], again[2])
    )
    assert torch.equal(state["array"], torch.arange(4))
