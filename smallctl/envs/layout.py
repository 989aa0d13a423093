"""What the entries of a flat observation or state mean to a network: numbers, or codes.

Some envs write categories as numbers: LaMaSafe-Grid's view holds minigrid's (object,
colour, state) codes, where "lava" (9) is no closer to "agent" (10) than to "wall" (2). An
env that declares an :class:`InputLayout` for its observations (an ``obs_layout``
attribute) lets a learner one-hot encode those entries, as minigrid's one-hot
wrappers do, while the env itself keeps returning the compact codes its ParallelEnv API
promises. Entries no group names pass through as numbers. Envs that declare nothing are read
as numbers throughout.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class CodeGroup:
    """Entries of a flat vector that each hold one code out of the same closed set.

    Attributes:
        name: What the codes are, e.g. ``"object"``.
        entries: Indices of the entries in the flat vector.
        values: Every code they can hold; an entry becomes ``len(values)`` one-hot features.
    """

    name: str
    entries: tuple[int, ...]
    values: tuple[int, ...]


@dataclass(frozen=True)
class InputLayout:
    """Which entries of a flat vector of ``size`` values are codes (:class:`CodeGroup` s).

    Attributes:
        size: Length of the vector.
        groups: The code groups; no entry may be in two.
    """

    size: int
    groups: tuple[CodeGroup, ...]

    def __post_init__(self) -> None:
        coded = [i for group in self.groups for i in group.entries]
        if len(set(coded)) != len(coded) or any(not 0 <= i < self.size for i in coded):
            raise ValueError("code groups must name distinct entries inside the vector")

    @property
    def numeric(self) -> tuple[int, ...]:
        """Indices of the entries no group names (read as numbers), in order."""
        coded = {i for group in self.groups for i in group.entries}
        return tuple(i for i in range(self.size) if i not in coded)

    @property
    def encoded_size(self) -> int:
        """Length of the encoded vector: the numeric entries, then every group's one-hots."""
        return len(self.numeric) + sum(len(g.entries) * len(g.values) for g in self.groups)
