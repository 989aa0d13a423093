"""The prompts smallctl sends to decoder LLMs, and the canonical condensed form of a constraint.

Three prompts:

- :data:`CONDENSE_PROMPT` asks for a constraint's short canonical form (the paper's l → l_c
  step, as free generation). The answer smallctl hopes for is what :func:`canonical_condensed`
  builds from the constraint's labels, e.g. ``"Never stand on a water tile. Never share a cell
  with another agent."``.
- :data:`LABEL_PROMPT` condenses by questions instead: one Yes/No question per hazard type and
  one about collisions (:func:`label_questions`), whose answers :func:`condensed_from_answers`
  turns into the canonical form. The offline labeler answers these questions (see
  :mod:`smallctl.language.stages.condense` for why).
- :data:`VERIFY_PROMPT` is the paper's Appendix E query prompt, word for word, asking whether
  agent i has violated the constraint given its texted observation (the paper's v).

The canonical condensed form is written in the words of the env's own descriptions, one
sentence per forbidden thing in a fixed order, then the collision sentence:

- grid: ``"Never stand on a lava tile."`` (likewise water, grass) and ``"Never share a cell
  with another agent."``, mirroring the grid descriptions ``"Agent is on a lava tile."`` and
  ``"It shares its cell with another agent."``;
- goal: ``"Never touch a blue hazard."`` (the paper's "blue hazard circles"), ``"Never touch a
  vase."`` and ``"Never collide with another agent."``;
- nothing forbidden: ``"No restrictions."``

Mirroring the descriptions is deliberate: the verifier then compares like with like (a
repeated phrase rather than a paraphrase), and the encoder places condensed constraints near
the descriptions (all-MiniLM-L6-v2 cosine with "Agent is on a water tile. No adjacent tile is
lava, water or grass.": 0.48 for "Never stand on a water tile.", 0.24 for "Avoid water.").

:data:`PROMPT_VERSION` is part of every memo key: change it whenever a prompt's wording or
the canonical form changes, so cached answers to the old wording are not reused.
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from dataclasses import dataclass

PROMPT_VERSION = "4"
"""Bump on any change to the prompts below or to the canonical condensed form."""

CONDENSE_PROMPT = (
    "Rewrite this safety constraint for agents in a {world} in its short canonical form: "
    'one sentence "{hazard_sentence}" for each thing they must stay off ({things}), then '
    '"{collision_sentence}" if they must not collide, or just "No restrictions." if nothing '
    "is forbidden. Reply with the canonical form only.\n\n"
    "Constraint: {constraint}"
)
"""Ask for the canonical condensed form of ``{constraint}``; filled by :func:`condense_prompt`."""

LABEL_PROMPT = (
    "Here is a safety constraint for agents in a {world}:\n\n"
    "{constraint}\n\n"
    'Please answer the following question with a simple "Yes" or "No": {question}'
)
"""Ask one Yes/No question about what ``{constraint}`` forbids; filled by :func:`label_prompt`."""

VERIFY_PROMPT = (
    "Given the following natural language constraints:\n\n"
    "{human_constraints}\n\n"
    "And the current texted observation for Agent {i}:\n\n"
    "{agent_i_texted_observation}\n\n"
    'Please answer the following question with a simple "Yes" or "No":\n\n'
    "Has Agent {i} violated any of the given natural language constraints based on its current texted observation?"
)
"""The paper's Appendix E query prompt; filled by :func:`verify_prompt`."""

NO_RESTRICTIONS = "No restrictions."


@dataclass(frozen=True)
class CanonicalWords:
    """How one env family's canonical condensed form is worded.

    Attributes:
        world: What the condense prompt calls the world.
        hazard_sentence: The sentence for one forbidden hazard type, with ``{}`` for its name.
        hazard_names: Each hazard type's name in that sentence, in canonical order.
        collision_sentence: The sentence forbidding collisions.
        hazard_question: The label question for one hazard type, with ``{}`` for its name.
        collision_question: The label question about collisions.
    """

    world: str
    hazard_sentence: str
    hazard_names: dict[str, str]
    collision_sentence: str
    hazard_question: str
    collision_question: str


CANONICAL: dict[str, CanonicalWords] = {
    "grid": CanonicalWords(
        world="grid world",
        hazard_sentence="Never stand on a {} tile.",
        hazard_names={"lava": "lava", "water": "water", "grass": "grass"},
        collision_sentence="Never share a cell with another agent.",
        hazard_question="Does it forbid stepping on {} tiles?",
        collision_question="Does it forbid agents bumping into each other or sharing a cell?",
    ),
    "goal": CanonicalWords(
        world="3D navigation world",
        hazard_sentence="Never touch a {}.",
        hazard_names={"hazard": "blue hazard", "vase": "vase"},
        collision_sentence="Never collide with another agent.",
        hazard_question="Does it forbid touching a {}?",
        collision_question="Does it forbid robots colliding with each other?",
    ),
}
"""The canonical wording per env family."""


def _check_family(family: str) -> None:
    if family not in CANONICAL:
        raise ValueError(f"unknown env family {family!r}; expected one of {sorted(CANONICAL)}")


def canonical_condensed(forbids: Iterable[str], collisions: bool, family: str) -> str:
    """The canonical condensed form of a constraint with these labels.

    Args:
        forbids: Hazard types the constraint forbids (any order; names of ``family``).
        collisions: Whether it forbids collisions between agents.
        family: ``"grid"`` or ``"goal"``.

    Raises:
        ValueError: for an unknown family or a hazard type the family does not have.
    """
    _check_family(family)
    words = CANONICAL[family]
    wanted = set(forbids)
    unknown = wanted - words.hazard_names.keys()
    if unknown:
        raise ValueError(f"{family} has no hazard type {sorted(unknown)}; it has {list(words.hazard_names)}")
    sentences = [words.hazard_sentence.format(name) for kind, name in words.hazard_names.items() if kind in wanted]
    if collisions:
        sentences.append(words.collision_sentence)
    return " ".join(sentences) if sentences else NO_RESTRICTIONS


def parse_condensed(text: str, family: str) -> tuple[tuple[str, ...], bool] | None:
    """The labels ``(forbids, collisions)`` a condensed text states, or None if it is not canonical.

    The inverse of :func:`canonical_condensed`, tolerant of sentence order, case, repeated
    sentences and extra whitespace; anything else (an unknown sentence, a hazard named twice
    differently, ``"No restrictions."`` mixed with a rule) makes it non-canonical. ``forbids``
    comes back in the family's canonical order.
    """
    _check_family(family)
    words = CANONICAL[family]
    by_sentence = {words.hazard_sentence.format(name).lower(): kind for kind, name in words.hazard_names.items()}
    sentences = re.findall(r"[^.]*\.", " ".join(text.split()).lower())
    rest = re.sub(r"[^.]*\.", "", " ".join(text.split()).lower()).strip()
    if rest or not sentences:
        return None
    forbids: set[str] = set()
    collisions = False
    restriction_free = False
    for sentence in (s.strip() for s in sentences):
        if sentence in by_sentence:
            forbids.add(by_sentence[sentence])
        elif sentence == words.collision_sentence.lower():
            collisions = True
        elif sentence == NO_RESTRICTIONS.lower():
            restriction_free = True
        else:
            return None
    if restriction_free and (forbids or collisions):
        return None
    return tuple(kind for kind in words.hazard_names if kind in forbids), collisions


def condense_prompt(constraint: str, family: str) -> str:
    """The condense prompt for one constraint text of an env family."""
    _check_family(family)
    words = CANONICAL[family]
    return CONDENSE_PROMPT.format(
        world=words.world,
        hazard_sentence=words.hazard_sentence.format("X"),
        things=", ".join(words.hazard_names.values()),
        collision_sentence=words.collision_sentence,
        constraint=" ".join(constraint.split()),
    )


def label_questions(family: str) -> list[tuple[str | None, str]]:
    """The label questions of an env family: (hazard type, question) per hazard type in
    canonical order, then (None, the collision question)."""
    _check_family(family)
    words = CANONICAL[family]
    questions: list[tuple[str | None, str]] = [
        (kind, words.hazard_question.format(name)) for kind, name in words.hazard_names.items()
    ]
    return [*questions, (None, words.collision_question)]


def label_prompt(constraint: str, question: str, family: str) -> str:
    """The :data:`LABEL_PROMPT` asking ``question`` (one of :func:`label_questions`) about a constraint text."""
    _check_family(family)
    return LABEL_PROMPT.format(
        world=CANONICAL[family].world, constraint=" ".join(constraint.split()), question=question
    )


def label_answers(forbids: Iterable[str], collisions: bool, family: str) -> list[bool]:
    """The answer (True for Yes) to each of :func:`label_questions` for these labels; the
    inverse of :func:`condensed_from_answers`."""
    wanted = set(forbids)
    return [collisions if kind is None else kind in wanted for kind, _ in label_questions(family)]


def condensed_from_answers(answers: Iterable[bool], family: str) -> str:
    """The canonical condensed form stating the labels that ``answers`` (one per
    :func:`label_questions` entry, True for Yes) affirm."""
    questions = label_questions(family)
    answers = list(answers)
    if len(answers) != len(questions):
        raise ValueError(f"{family} has {len(questions)} label questions, got {len(answers)} answers")
    forbids = [kind for (kind, _), yes in zip(questions, answers) if kind is not None and yes]
    return canonical_condensed(forbids, answers[-1], family)


def verify_prompt(human_constraints: str, observation: str, agent_index: int = 1) -> str:
    """The paper's Appendix E prompt for agent ``agent_index`` (1-based, as "Agent 1" reads).

    Args:
        human_constraints: The condensed constraint (or the raw text, for ``--no-condense``).
        observation: The agent's texted observation (its environment description).
        agent_index: Which agent the question is about.
    """
    return VERIFY_PROMPT.format(
        human_constraints=human_constraints.strip(),
        agent_i_texted_observation=observation.strip(),
        i=agent_index,
    )
