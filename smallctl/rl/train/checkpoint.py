"""Checkpoint files: full training state, written atomically, the newest K kept.

A checkpoint is a ``torch.save`` of plain containers, tensors and Python scalars only, so
it loads with ``torch.load(weights_only=True)``: nothing in it can run code. numpy arrays
are converted to tensors by :func:`to_safe` (and back by :func:`from_safe`); RNG states by
:func:`rng_states`.
"""

from __future__ import annotations

import os
import random
import re
from pathlib import Path
from typing import Any

import numpy as np
import torch

from smallctl.core.atomic import atomic_path
from smallctl.core.errors import ArtifactError

FORMAT = 5
"""Bumped when the checkpoint layout changes; other versions are refused (2: batched envs
save themselves with ``state_dict()``; 3: the learner holds the PID Lagrangian's state; 4: the
learner holds its input normalisers and the multipliers' Adam moments; 5: the rollout carry
holds a recurrent actor's hidden states, the learner its GRU)."""

_NAME = re.compile(r"^ckpt-(\d{8})\.pt$")


def checkpoint_name(iteration: int) -> str:
    """The file name of the checkpoint written after ``iteration`` iterations."""
    return f"ckpt-{iteration:08d}.pt"


def list_checkpoints(folder: Path) -> list[Path]:
    """The checkpoints in ``folder``, oldest first."""
    if not folder.is_dir():
        return []
    return sorted(p for p in folder.iterdir() if _NAME.match(p.name))


def save_checkpoint(folder: Path, iteration: int, state: dict[str, Any], keep: int) -> Path:
    """Write ``state`` as ``folder/ckpt-<iteration>.pt`` atomically; delete all but the newest ``keep``."""
    path = folder / checkpoint_name(iteration)
    with atomic_path(path) as temporary, open(temporary, "wb") as out:
        torch.save({"format": FORMAT, **state}, out)
        out.flush()
        os.fsync(out.fileno())
    for old in list_checkpoints(folder)[:-keep]:
        old.unlink(missing_ok=True)
    return path


def load_checkpoint(path: Path) -> dict[str, Any]:
    """Read a checkpoint with ``weights_only=True``; a missing or corrupt file is an ArtifactError."""
    if not path.is_file():
        raise ArtifactError(
            f"checkpoint {path} not found", "pass an existing file, or omit --checkpoint to use the newest"
        )
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as error:  # a truncated zip, a foreign pickle, garbage bytes
        raise ArtifactError(
            f"checkpoint {path} is corrupt or not a smallctl checkpoint ({error.__class__.__name__})",
            "delete it and use an earlier one with --checkpoint, or start a new run",
        ) from None
    if not isinstance(state, dict) or state.get("format") != FORMAT:
        found = state.get("format") if isinstance(state, dict) else None
        raise ArtifactError(
            f"checkpoint {path} has format {found}, this smallctl reads format {FORMAT} only",
            "it was written by another smallctl version; start a new run (or resume it with that version)",
        )
    return state


def to_safe(value: Any) -> Any:
    """``value`` with numpy arrays as tensors and numpy scalars as Python scalars, recursively."""
    if isinstance(value, np.ndarray):
        return torch.from_numpy(value.copy())
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        return {key: to_safe(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(to_safe(item) for item in value)
    return value


def from_safe(value: Any) -> Any:
    """The inverse of :func:`to_safe`: tensors back to numpy arrays, recursively."""
    if isinstance(value, torch.Tensor):
        return value.numpy()
    if isinstance(value, dict):
        return {key: from_safe(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(from_safe(item) for item in value)
    return value


def rng_states(generator: torch.Generator) -> dict[str, Any]:
    """The global torch, numpy and Python RNG states and the trainer's own generator."""
    kind, keys, position, has_gauss, cached = np.random.get_state()
    return {
        "torch": torch.get_rng_state(),
        "numpy": {
            "kind": kind,
            "keys": torch.from_numpy(keys.astype(np.int64)),
            "position": int(position),
            "has_gauss": int(has_gauss),
            "cached": float(cached),
        },
        "python": random.getstate(),
        "generator": generator.get_state(),
    }


def restore_rng_states(states: dict[str, Any], generator: torch.Generator) -> None:
    """Restore what :func:`rng_states` returned."""
    torch.set_rng_state(states["torch"])
    n = states["numpy"]
    np.random.set_state((n["kind"], n["keys"].numpy().astype(np.uint32), n["position"], n["has_gauss"], n["cached"]))
    version, internal, gauss = states["python"]
    random.setstate((version, tuple(internal), gauss))
    generator.set_state(states["generator"])
