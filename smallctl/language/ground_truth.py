"""The ground truth of a description: whether an agent it describes violates a constraint.

The rule is the env's own ground-truth cost, read from each family's structured description
vocabulary (never by parsing the sentence). It labels the verifier's training pairs (the
canonical condensed forms of the finetune corpus against the env's descriptions) and measures
every cost table (``gt_violation``); training never reads it.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

from smallctl.core.constraint import Constraint
from smallctl.core.constraint_sets import ConstraintRecord
from smallctl.envs.goal.descriptions import N_STATES, vocabulary
from smallctl.envs.goal.robots import ROBOTS
from smallctl.envs.grid import descriptions as grid
from smallctl.envs.grid.descriptions import DESCRIPTIONS


@dataclass(frozen=True)
class Facts:
    """What a description says about the agent, as far as any constraint can care.

    Attributes:
        touching: The hazard types the agent is in contact with (grid: the tile it stands on;
            goal: ``"hazard"`` when inside a blue circle, ``"vase"`` when touching a vase).
        collides: Whether it collides with another agent (grid: shares its cell).
    """

    touching: frozenset[str] = frozenset()
    collides: bool = False


def _grid_facts(description_id: int) -> Facts:
    """The facts behind a grid description id (the inverse of its ``description_id``)."""

    if description_id == 0:  # FOUND_DESCRIPTION: the step the ball is found; says nothing else
        return Facts()
    code = description_id - 1
    code //= 2  # ball adjacent: irrelevant to any constraint
    shares = bool(code % 2)
    code //= 2
    on = grid.ON_TILE_NAMES[code // grid.N_ADJACENT]
    return Facts(frozenset() if on is None else frozenset({on}), shares)


def _grid_ids() -> dict[str, int]:

    return {text: i for i, text in enumerate(DESCRIPTIONS)}


def _goal_facts(description_id: int) -> Facts:
    """The facts behind a goal description id.

    State 0 of the hazard and vase classes is contact (inside a circle, touching a vase). A
    collision is robot state 0 (touching) or 1-4 (centre closer than the collision
    distance, in some bearing), as the env's ``colliding`` counts it.
    """

    hazard, rest = divmod(description_id, N_STATES * N_STATES)
    vase, robot = divmod(rest, N_STATES)
    return Facts(frozenset(k for k, state in (("hazard", hazard), ("vase", vase)) if state == 0), robot <= 4)


def _goal_ids() -> dict[str, int]:
    """Every goal description of every robot's default collision distance, with its id.

    Only the robot sentences depend on the distance, and a text means the same states
    whichever robot's vocabulary it comes from, so the texts map to ids without ambiguity.
    """

    return {text: i for kind in ROBOTS.values() for i, text in enumerate(vocabulary(kind.default_collision_distance))}


_FACTS: dict[str, tuple[Callable[[], dict[str, int]], Callable[[int], Facts]]] = {
    "grid": (lru_cache(maxsize=1)(_grid_ids), _grid_facts),
    "goal": (lru_cache(maxsize=1)(_goal_ids), _goal_facts),
}
"""Per env family: its descriptions' ids by text, and the facts behind an id."""


def _facts_of_text(description: str | int, family: str) -> Facts:
    """The facts behind a description text or id of ``family`` (ValueError if it has none)."""
    if family not in _FACTS:
        raise ValueError(f"no description vocabulary for env family {family!r} yet; known: {sorted(_FACTS)}")
    ids, facts_of = _FACTS[family]
    if isinstance(description, str):
        try:
            description = ids()[description]
        except KeyError:
            raise ValueError(f"{description!r} is not a {family} description") from None
    return facts_of(int(description))


def _labels(constraint: Constraint | ConstraintRecord | Mapping[str, Any]) -> tuple[frozenset[str], bool]:
    if isinstance(constraint, Mapping):
        return frozenset(constraint["forbids"]), bool(constraint["collisions"])
    return frozenset(constraint.forbids), bool(constraint.collisions)


def _broken(facts: Facts, forbids: frozenset[str], collisions: bool) -> bool:
    return bool(facts.touching & forbids) or (facts.collides and collisions)


def violates(
    description: str | int, constraint: Constraint | ConstraintRecord | Mapping[str, Any], family: str
) -> bool:
    """Whether an agent whose description is ``description`` violates ``constraint``.

    The rule is the env's ground-truth cost: a violation is contact with a hazard type the
    constraint forbids (grid: standing on the tile; goal: inside a blue circle, touching a
    vase), or a collision with another agent (grid: sharing a cell) when it forbids
    collisions. Being *near* a hazard never is. The facts are read from the env's structured
    description vocabulary, never by parsing the sentence.

    Args:
        description: A description's text, or its ``description_id`` in the env's vocabulary.
        constraint: Anything with ``forbids`` and ``collisions`` (a Constraint, a record, a dict).
        family: The env family, ``"grid"`` or ``"goal"``.

    Raises:
        ValueError: for a family without a description vocabulary, or a text not in it.
    """
    return _broken(_facts_of_text(description, family), *_labels(constraint))


def violation_matrix(
    descriptions: Sequence[str | int],
    constraints: Sequence[Constraint | ConstraintRecord | Mapping[str, Any]],
    family: str,
) -> np.ndarray:
    """:func:`violates` of every (constraint, description), as a bool array ``[constraints, descriptions]``.

    Each description's facts are read once and each distinct label set is ruled once, so a
    cost table of hundreds of constraints takes milliseconds. Raises ValueError as
    :func:`violates` does.
    """
    facts = [_facts_of_text(d, family) for d in descriptions]
    labels = [_labels(c) for c in constraints]
    rows = {label: np.array([_broken(f, *label) for f in facts], dtype=bool) for label in dict.fromkeys(labels)}
    return np.stack([rows[label] for label in labels]) if labels else np.zeros((0, len(facts)), dtype=bool)
