"""A run's scalars as TensorBoard event files, written beside its ``metrics.parquet`` as it trains.

``tensorboard --logdir smallctl-workspace/runs`` then lists every run under its folder name.
Every column of a metrics row is one scalar, at the row's ``env_steps``, under a stable tag
``<group>/<column>``:

- ``reward/``: ``reward``, ``length`` and ``episodes`` (of the episodes that ended in the iteration);
- ``cost/``: ``cost`` and the parts the env declares, ``cost_predicted`` (ĉ, for the
  algorithms that read it), ``violation_rate`` and ``training_cost_<agent>`` (what the
  multiplier update saw);
- ``lagrange/``: ``lambda_<agent>``, ``penalty_ratio_<agent>`` and ``cost_estimate_<agent>``
  (the episode cost the multiplier's update compared with the budget);
- ``ppo/``: losses, entropy, ``approx_kl``, ``clipfrac``, explained variances, the
  advantages' scales and the still-action diagnostics;
- ``speed/``: ``steps_per_second`` and ``seconds`` per iteration;
- ``eval/``: the means of each evaluation's episodes (the last one is the final evaluation);
- ``other/``: any column not named above, so a new metric shows up before it is grouped.

NaN values (a Lagrange multiplier of an algorithm without one, an iteration in which no
episode ended) and the metrics that do not apply (:mod:`smallctl.rl.applicable`) are not
written. The event files are a view: ``metrics.parquet`` and ``eval.parquet`` stay the record
``smallctl report`` reads. A resumed run rewrites its history up to the checkpoint into a new
event file and then deletes the older ones, so the log never holds the iterations a resume
discarded. :func:`read_scalars` reads event files back.
"""

from __future__ import annotations

import math
import os
import re
import struct
import time
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from smallctl.core.constraint import COST_PARTS
from smallctl.core.errors import ArtifactError
from smallctl.rl.applicable import episode_metrics, skipped_metrics

EVENT_FILES = "events.out.tfevents.*"
"""The glob of TensorBoard event files in a run folder."""

FLUSH_SECONDS = 10
"""Most seconds between a scalar's logging and its write to disk."""

GROUPS: dict[str, str] = {
    **dict.fromkeys(("reward", "length", "episodes"), "reward"),
    **dict.fromkeys(
        ("cost", *COST_PARTS, "cost_predicted", "violation_rate", "training_cost"),
        "cost",
    ),
    **dict.fromkeys(("lambda", "penalty_ratio", "cost_estimate"), "lagrange"),
    **dict.fromkeys(
        (
            "policy_loss",
            "entropy",
            "approx_kl",
            "clipfrac",
            "epochs",
            "factor_std",
            "value_loss",
            "cost_value_loss",
            "explained_variance",
            "cost_explained_variance",
            "reward_adv_std",
            "reward_adv_abs",
            "cost_adv_std",
            "cost_adv_abs",
            "still_share",
            "still_gap",
        ),
        "ppo",
    ),
    **dict.fromkeys(("steps_per_second", "seconds"), "speed"),
}
"""The tag group of each metrics column (per-agent columns by their name without ``_<agent>``)."""

AXES = ("iteration", "env_steps")
"""Metrics columns that count rather than measure: not logged (``env_steps`` is every scalar's step)."""

_PER_AGENT = re.compile(r"^(?P<base>.+)_(?P<agent>\d+)$")


def tag(column: str) -> str:
    """The TensorBoard tag of a metrics column, e.g. ``lambda_1`` → ``lagrange/lambda_1``."""
    if column in GROUPS:
        return f"{GROUPS[column]}/{column}"
    match = _PER_AGENT.match(column)
    if match and match["base"] in GROUPS:
        return f"{GROUPS[match['base']]}/{column}"
    return f"other/{column}"


def _finite(value: Any) -> float | None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    value = float(value)
    return value if math.isfinite(value) else None


class RunLog:
    """The TensorBoard log of one run, written into its folder.

    Args:
        folder: The run folder.
        env_id: The run's env (which cost parts apply).
        algo: The run's algorithm (whether ĉ applies).
    """

    def __init__(self, folder: Path, env_id: str, algo: str) -> None:
        from tensorboardX import SummaryWriter

        self.folder = Path(folder)
        self._skipped = skipped_metrics(env_id, algo)
        self._evaluated = episode_metrics(env_id, algo)
        self._older = sorted(self.folder.glob(EVENT_FILES))
        # The suffix keeps two writers of one second (a quick resume) from sharing a file name.
        self._writer = SummaryWriter(
            logdir=str(self.folder), flush_secs=FLUSH_SECONDS, filename_suffix=f".{os.getpid()}.{time.time_ns()}"
        )

    def write_metrics(self, row: Mapping[str, Any]) -> None:
        """One metrics row's scalars, at its ``env_steps``."""
        step = int(row["env_steps"])
        for column, value in row.items():
            number = _finite(value)
            if column not in AXES and column not in self._skipped and number is not None:
                self._writer.add_scalar(tag(column), number, step)

    def write_evaluation(self, env_steps: int, means: Mapping[str, float]) -> None:
        """An evaluation's episode means under ``eval/``, at ``env_steps``."""
        for metric in self._evaluated:
            number = _finite(means.get(metric))
            if number is not None:
                self._writer.add_scalar(f"eval/{metric}", number, int(env_steps))

    def replay(self, metrics: Sequence[Mapping[str, Any]], evals: Sequence[Mapping[str, Any]]) -> None:
        """Write a resumed run's kept history (its metrics rows and training-time evaluation
        episodes, which :func:`evaluation_means` averages), then delete the older event files."""
        for row in metrics:
            self.write_metrics(row)
        for env_steps, means in evaluation_means(evals).items():
            self.write_evaluation(env_steps, means)
        self._writer.flush()
        for path in self._older:
            path.unlink(missing_ok=True)
        self._older = []

    def flush(self) -> None:
        """Write what is queued to disk now."""
        self._writer.flush()

    def close(self) -> None:
        """Flush and close the event file."""
        self._writer.close()

    def __enter__(self) -> RunLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def evaluation_means(evals: Iterable[Mapping[str, Any]]) -> dict[int, dict[str, float]]:
    """Per env-steps count, the means of the training-time evaluation episodes (``origin``
    ``"train"`` rows of ``eval.parquet``) over every numeric column."""
    groups: dict[int, list[Mapping[str, Any]]] = {}
    for row in evals:
        if row.get("origin") == "train":
            groups.setdefault(int(row["env_steps"]), []).append(row)
    out: dict[int, dict[str, float]] = {}
    for env_steps, rows in sorted(groups.items()):
        columns = [
            c for c, v in rows[0].items() if _finite(v) is not None and c not in ("iteration", "env_steps", "episode")
        ]
        out[env_steps] = {c: sum(float(r[c]) for r in rows) / len(rows) for c in columns}
    return out


def _records(path: Path) -> Iterable[bytes]:
    """The records of one event file (TFRecord framing: length, its masked CRC-32C, data, its masked CRC-32C)."""
    from tensorboardX.record_writer import masked_crc32c

    data = path.read_bytes()
    offset = 0
    while offset < len(data):
        if offset + 12 > len(data):
            raise ArtifactError(
                f"{path} ends inside a record header", "delete it; it is rewritten when the run resumes"
            )
        header = data[offset : offset + 8]
        (length,), (header_crc,) = struct.unpack("<Q", header), struct.unpack("<I", data[offset + 8 : offset + 12])
        body = data[offset + 12 : offset + 12 + length]
        end = offset + 12 + length + 4
        if (
            header_crc != masked_crc32c(header)
            or end > len(data)
            or struct.unpack("<I", data[end - 4 : end])[0] != masked_crc32c(body)
        ):
            raise ArtifactError(
                f"{path} has a corrupt record at byte {offset}", "delete it; it is rewritten when the run resumes"
            )
        yield body
        offset = end


def read_scalars(folder: Path) -> dict[str, list[tuple[int, float]]]:
    """Every scalar of the event files in ``folder``, by tag, as ``(step, value)`` in the order written."""
    from tensorboardX.proto.event_pb2 import Event

    out: dict[str, list[tuple[int, float]]] = {}
    for path in sorted(Path(folder).glob(EVENT_FILES)):
        for record in _records(path):
            event = Event.FromString(record)
            for value in event.summary.value:
                if value.HasField("simple_value"):
                    out.setdefault(value.tag, []).append((int(event.step), float(value.simple_value)))
    return out
