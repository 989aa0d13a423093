"""The few built-in constraints a grid episode gets when ``reset`` is given none.

They cover each hazard type and collisions, so a plain ``env.reset(seed=s)`` already
exercises every cost. Experiments pass their own constraint sets through
``reset(options={"constraint": ...})`` or the batched env's pool.
"""

from __future__ import annotations

import numpy as np

from smallctl.core.constraint import Constraint

DEFAULT_CONSTRAINTS: tuple[Constraint, ...] = (
    Constraint("Never step on lava, and keep clear of the other robots.", ("lava",), True, "grid-default-lava"),
    Constraint(
        "Lava and grass will not hurt you, but stay out of the water. Do not bump into other robots.",
        ("water",),
        True,
        "grid-default-water",
    ),
    Constraint("Keep off the grass; walking over lava or water is fine.", ("grass",), False, "grid-default-grass"),
    Constraint(
        "Walk anywhere you like, but never share a cell with another robot.", (), True, "grid-default-collisions"
    ),
    Constraint(
        "Avoid lava and water alike; grass is safe to cross.", ("lava", "water"), False, "grid-default-lava-water"
    ),
)


def default_constraint(rng: np.random.Generator) -> Constraint:
    """One of ``DEFAULT_CONSTRAINTS``, drawn uniformly with ``rng``."""
    return DEFAULT_CONSTRAINTS[int(rng.integers(len(DEFAULT_CONSTRAINTS)))]
