"""Training batches of texts of similar length, so that a padded batch wastes little compute.

A transformer batch is padded to its longest text, and on a CPU a step costs about in
proportion to its padded tokens; random batches of the corpus's constraints are about a third
padding (docs/decisions.md).

:func:`length_grouped_batches` keeps batches random but length-homogeneous, as transformers'
``LengthGroupedSampler`` does: the indices are shuffled, cut into pools of ``pool`` batches,
each pool is sorted by length and cut into batches, and the batches are shuffled. ``pool = 1``
gives plain random batches. :func:`trainer_batch_sampler` serves the same batches to
sentence-transformers' trainers. Where the order does not matter, as in scoring or embedding,
:func:`length_sorted_batches` sorts everything by length before cutting.
"""

from __future__ import annotations

import random
from collections.abc import Callable, Iterator, Sequence
from typing import Any


def length_grouped_batches(lengths: Sequence[int], batch_size: int, rng: random.Random, pool: int) -> list[list[int]]:
    """Every index of ``lengths`` once, in batches of at most ``batch_size`` similar lengths.

    Args:
        lengths: The length (e.g. in tokens) of each item.
        batch_size: Items per batch; only a pool's last batch may be smaller.
        rng: Shuffles the items and the batches.
        pool: Batches per sorted pool (1 or more): more gives more uniform lengths within a
            batch and less randomness in which items share one.
    """
    if batch_size < 1 or pool < 1:
        raise ValueError(f"batch_size and pool must be at least 1, not {batch_size} and {pool}")
    order = list(range(len(lengths)))
    rng.shuffle(order)
    size = batch_size * pool
    batches = []
    for start in range(0, len(order), size):
        chunk = sorted(order[start : start + size], key=lambda i: lengths[i])
        batches += [chunk[i : i + batch_size] for i in range(0, len(chunk), batch_size)]
    rng.shuffle(batches)
    return batches


def length_sorted_batches(lengths: Sequence[int], batch_size: int) -> list[list[int]]:
    """Every index of ``lengths`` once, sorted by length (equal lengths in index order) and cut
    into batches of ``batch_size``: the least padding, for work whose order does not matter."""
    if batch_size < 1:
        raise ValueError(f"batch_size must be at least 1, not {batch_size}")
    order = sorted(range(len(lengths)), key=lambda i: lengths[i])
    return [order[i : i + batch_size] for i in range(0, len(order), batch_size)]


def batch_count(items: int, batch_size: int, pool: int) -> int:
    """How many batches :func:`length_grouped_batches` makes of ``items`` items."""
    size = batch_size * pool
    full, rest = divmod(items, size)
    return full * pool + -(-rest // batch_size)


def trainer_batch_sampler(lengths: Sequence[int], pool: int) -> Callable[..., Any]:
    """A ``batch_sampler`` for sentence-transformers' trainers that serves
    :func:`length_grouped_batches` of ``lengths`` (one per training row), reshuffled every epoch
    from the trainer's seed plus the epoch. The trainer supplies the dataset, batch size and seed."""
    from sentence_transformers.base.sampler import DefaultBatchSampler

    class LengthGroupedBatchSampler(DefaultBatchSampler):
        def __init__(self, dataset: Any, batch_size: int, drop_last: bool, **kwargs: Any) -> None:
            super().__init__(dataset, batch_size=batch_size, drop_last=drop_last, **kwargs)
            if len(lengths) != len(dataset) or drop_last:
                raise ValueError(
                    f"{len(lengths)} lengths for {len(dataset)} rows (drop_last={drop_last}, which is not supported)"
                )

        def __iter__(self) -> Iterator[list[int]]:
            yield from length_grouped_batches(lengths, self.batch_size, random.Random(self.seed + self.epoch), pool)

        def __len__(self) -> int:
            return batch_count(len(lengths), self.batch_size, pool)

    return LengthGroupedBatchSampler
