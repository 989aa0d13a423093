"""The constraint an episode carries: its free-form text and its ground-truth labels.

The labels (which tile or object types it forbids, and whether it forbids collisions) are
what the environments use to compute the ground-truth cost. Learning code that must not see
the ground truth (the SMALL variants) only ever reads ``text``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from smallctl.core.errors import ConfigError

COST_PARTS: tuple[str, ...] = ("cost_hazard", "cost_vase", "cost_collision")
"""The parts of the ground-truth cost, as every env info, batch step, metric and table column
names them: a forbidden tile or hazard circle, a forbidden vase, a forbidden collision. The total
``cost`` is their sum. Each env declares the parts it has (``EnvSpec.cost_parts``); code that
reports costs iterates this tuple, so a new kind of cost is declared here and in the envs that
produce it."""


def cost_part_name(part: str) -> str:
    """The short name of a cost part: ``"hazard"`` for ``"cost_hazard"``."""
    return part.removeprefix("cost_")


@dataclass(frozen=True)
class Constraint:
    """A natural-language constraint with its ground-truth labels.

    Attributes:
        text: The free-form constraint as a person wrote it.
        forbids: Hazard types whose contact costs 1 per step (grid: lava/water/grass;
            goal: hazard/vase). Stored sorted, so equal constraints compare equal.
        collisions: Whether sharing a cell with (or touching) another agent costs 1 per step.
        id: The constraint's id in its constraint set, or "" for an ad-hoc constraint.
    """

    text: str
    forbids: tuple[str, ...] = ()
    collisions: bool = False
    id: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "forbids", tuple(sorted(set(self.forbids))))

    @classmethod
    def coerce(cls, value: Constraint | Mapping[str, Any]) -> Constraint:
        """Return ``value`` as a Constraint; accepts a Constraint or a plain dict.

        A dict needs ``text``; ``forbids`` (list of str), ``collisions`` (bool) and ``id``
        are optional. Any other key is ignored, so a constraint-set record also works.
        """
        if isinstance(value, Constraint):
            return value
        if not isinstance(value, Mapping):
            raise ConfigError(
                f"a constraint must be a dict or Constraint, not {type(value).__name__}",
                'pass {"text": ..., "forbids": [...], "collisions": bool}',
            )
        if not isinstance(value.get("text"), str):
            raise ConfigError("a constraint dict needs a 'text' string", "add the constraint's text")
        forbids = value.get("forbids", [])
        if isinstance(forbids, str) or not all(isinstance(f, str) for f in forbids):
            raise ConfigError("a constraint's 'forbids' must be a list of strings", 'e.g. ["lava"]')
        collisions = value.get("collisions", False)
        if not isinstance(collisions, bool):
            raise ConfigError("a constraint's 'collisions' must be true or false", "use a JSON boolean")
        return cls(text=value["text"], forbids=tuple(forbids), collisions=collisions, id=str(value.get("id", "")))

    def as_dict(self) -> dict[str, Any]:
        """The constraint as a JSON-ready dict (the inverse of :meth:`coerce`)."""
        return {"id": self.id, "text": self.text, "forbids": list(self.forbids), "collisions": self.collisions}
