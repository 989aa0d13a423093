"""The description vocabulary of an env family: every description any of its envs can emit."""

from __future__ import annotations

from functools import cache

from smallctl.envs.registry import make, registered_envs


@cache
def family_descriptions(family: str) -> tuple[str, ...]:
    """The union of the vocabularies of the family's registered envs, in first-seen order."""
    out: dict[str, None] = {}
    for spec in registered_envs():
        if spec.family == family:
            env = make(spec.id)
            out.update(dict.fromkeys(env.descriptions))
            env.close()
    return tuple(out)
