"""Length-grouped training batches: every item once, little padding, seeded."""

from __future__ import annotations

import random

import pytest

from smallctl.language.models.batching import (
    batch_count,
    length_grouped_batches,
    length_sorted_batches,
    trainer_batch_sampler,
)


def _lengths(n: int = 1000) -> list[int]:
    rng = random.Random(1)
    return [rng.randint(5, 50) for _ in range(n)]


@pytest.mark.parametrize("n, batch_size, pool", [(1000, 32, 8), (1000, 32, 1), (7, 3, 2), (0, 4, 4), (64, 32, 2)])
def test_every_item_comes_once_in_as_many_batches_as_counted(n: int, batch_size: int, pool: int) -> None:
    batches = length_grouped_batches(_lengths(n), batch_size, random.Random(0), pool)
    assert sorted(i for batch in batches for i in batch) == list(range(n))
    assert all(1 <= len(batch) <= batch_size for batch in batches)
    assert len(batches) == batch_count(n, batch_size, pool)


def padded_share(lengths: list[int], batches: list[list[int]]) -> float:
    """Padded tokens over real tokens when each batch is padded to its longest item (1.0: none)."""
    return sum(max(lengths[i] for i in batch) * len(batch) for batch in batches if batch) / sum(lengths)


def test_pools_cut_the_padding_and_one_batch_pools_are_random_batches() -> None:
    lengths = _lengths()
    grouped = padded_share(lengths, length_grouped_batches(lengths, 32, random.Random(0), 8))
    plain = padded_share(lengths, length_grouped_batches(lengths, 32, random.Random(0), 1))
    assert grouped < 1.2 < 1.5 < plain
    assert padded_share([3, 3], [[0, 1]]) == 1.0 and padded_share([1, 3], [[0, 1]]) == 1.5


def test_batches_are_seeded() -> None:
    lengths = _lengths()
    assert length_grouped_batches(lengths, 32, random.Random(5), 8) == length_grouped_batches(
        lengths, 32, random.Random(5), 8
    )
    assert length_grouped_batches(lengths, 32, random.Random(5), 8) != length_grouped_batches(
        lengths, 32, random.Random(6), 8
    )


def test_the_trainer_sampler_reshuffles_each_epoch_and_checks_its_lengths() -> None:
    lengths = _lengths(100)
    sampler = trainer_batch_sampler(lengths, 4)(list(range(100)), batch_size=16, drop_last=False, seed=3)
    first = list(sampler)
    assert len(first) == len(sampler) == batch_count(100, 16, 4)
    assert first == list(sampler)
    sampler.set_epoch(1)
    assert sorted(i for b in list(sampler) for i in b) == list(range(100)) and list(sampler) != first
    with pytest.raises(ValueError, match="99 lengths for 100 rows"):
        trainer_batch_sampler(lengths[:99], 4)(list(range(100)), batch_size=16, drop_last=False)
    with pytest.raises(ValueError, match="at least 1"):
        length_grouped_batches(lengths, 0, random.Random(0), 1)


def test_length_sorted_batches_cut_everything_in_length_order() -> None:
    lengths = [5, 3, 9, 3, 1, 7, 5]
    assert length_sorted_batches(lengths, 3) == [[4, 1, 3], [0, 6, 5], [2]]
    assert length_sorted_batches([], 3) == []
    with pytest.raises(ValueError, match="batch_size must be at least 1"):
        length_sorted_batches(lengths, 0)
