"""The one-hot encoding of the observation entries an env declares as codes.

An :class:`~smallctl.envs.layout.InputLayout` names the entries of a flat input that hold
codes; :class:`OneHotEncoder` splits an input into its numeric entries and the one-hot
features of its codes (a code outside a group's values reads as all zeros), so a network
sees "lava" and "wall" as different features instead of the numbers 9 and 2.
"""

from __future__ import annotations

import torch
from torch import nn

from smallctl.envs.layout import InputLayout


class OneHotEncoder(nn.Module):
    """Numeric entries and one-hot codes of inputs laid out as ``layout`` says.

    Args:
        layout: Which entries are codes and which values they take.
    """

    def __init__(self, layout: InputLayout) -> None:
        super().__init__()
        self.layout = layout
        # Index tables derived from the layout (no state: nothing to checkpoint).
        self.numeric_entries = torch.tensor(layout.numeric, dtype=torch.int64)
        self._groups: list[tuple[torch.Tensor, torch.Tensor]] = [
            (torch.tensor(g.entries, dtype=torch.int64), torch.tensor(g.values, dtype=torch.float32))
            for g in layout.groups
        ]

    @property
    def numeric_size(self) -> int:
        """How many entries are read as numbers."""
        return len(self.layout.numeric)

    @property
    def encoded_size(self) -> int:
        """Numeric entries plus one-hot features."""
        return self.layout.encoded_size

    def numeric(self, x: torch.Tensor) -> torch.Tensor:
        """The numeric entries of inputs ``x`` [..., size]: [..., numeric_size]."""
        return x.index_select(-1, self.numeric_entries)

    def one_hot(self, x: torch.Tensor) -> torch.Tensor:
        """The one-hot features of inputs ``x`` [..., size], group after group, entry after
        entry: [..., encoded_size - numeric_size] float32."""
        parts = [(x.index_select(-1, entries).unsqueeze(-1) == values).flatten(-2) for entries, values in self._groups]
        return torch.cat(parts, dim=-1).to(torch.float32)
