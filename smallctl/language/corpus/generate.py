"""Seeded generation of labelled constraints: the corpus behind the offline cost model.

:func:`generate_constraints` draws each constraint's labels first, cycling through every
label set of the family (grid: 2^3 hazard subsets x collisions = 16, goal: 2^2 x 2 = 8) and
both styles in shuffled blocks, so label sets and styles come out balanced; the grammar
(:mod:`smallctl.language.corpus.grammar`) then writes a text stating exactly those labels. A text is
redrawn when it repeats an earlier one or any shipped constraint of the family (after
:func:`~smallctl.core.constraint_sets.normalise_text`), so a generated corpus never holds a
train or test text, nor a copy of a hand-written one. It is also redrawn when it is a near
copy of a test text with the same labels (word overlap |A ∩ B| / |A ∪ B| of
:data:`NEAR_COPY` or more), the rule ``data/constraints/README.md`` sets for the hand-written
finetune texts: short plain sentences ("Water, grass and lava are deadly.") would otherwise
come close to held-out ones now and then.
"""

from __future__ import annotations

import itertools
import random
from collections.abc import Iterator

from smallctl.core.constraint_sets import HAZARDS, STYLES, ConstraintRecord, constraint_set, normalise_text
from smallctl.core.errors import ConfigError
from smallctl.language.corpus.grammar import compose
from smallctl.language.corpus.lexicon import LEXICONS

GENERATOR_VERSION = 1
"""Bump on any change to the lexicon, the grammar or the sampling: it is part of the corpus fingerprint."""

SOURCE = "generated"
"""The ``source`` of every generated record."""

METAPHOR_RATE = 0.6
"""Chance that each hazard type (and the robots) of a metaphoric constraint is named by metaphor."""

NEAR_COPY = 0.6
"""Word overlap with a same-label test text from which a generated text counts as a near copy."""

MAX_ATTEMPTS = 500
"""Draws allowed for one constraint before giving up (a new text is found in a few)."""

Label = tuple[tuple[str, ...], bool]
"""A label set: (forbidden hazard types, sorted; collisions forbidden?)."""


def label_sets(family: str) -> list[Label]:
    """Every label set of an env family: (forbidden hazard types, sorted; collisions forbidden?)."""
    kinds = HAZARDS[family]
    subsets = [
        tuple(k for k, keep in zip(kinds, mask) if keep) for mask in itertools.product((False, True), repeat=len(kinds))
    ]
    return [(subset, collisions) for subset in subsets for collisions in (False, True)]


def _schedule(rng: random.Random, family: str, n: int) -> Iterator[tuple[Label, str]]:
    """``n`` (label set, style) pairs: every combination once per block, each block shuffled
    only when it is reached, so a smaller corpus is the start of a larger one."""
    block = [(label, style) for label in label_sets(family) for style in STYLES]
    for start in range(0, n, len(block)):
        rng.shuffle(block)
        yield from block[: n - start]


def _test_words(family: str) -> dict[Label, list[frozenset[str]]]:
    """The word sets of the family's shipped test texts, by label."""
    words: dict[Label, list[frozenset[str]]] = {}
    for record in constraint_set(family, "test"):
        words.setdefault((record.forbids, record.collisions), []).append(frozenset(normalise_text(record.text).split()))
    return words


def _near_copy(key: str, others: list[frozenset[str]]) -> bool:
    words = set(key.split())
    return any(len(words & other) >= NEAR_COPY * len(words | other) for other in others)


def _text(
    rng: random.Random, family: str, label: Label, style: str, taken: set[str], near: list[frozenset[str]]
) -> tuple[str, str]:
    """A new text with these labels in this style, and its normalised form.

    New: its normalised form is not in ``taken``, and it is no near copy of the word sets ``near``.
    """
    metaphoric = style == "metaphoric"
    forbids, collisions = label
    for _ in range(MAX_ATTEMPTS):
        composition = compose(rng, LEXICONS[family], forbids, collisions, METAPHOR_RATE if metaphoric else 0.0)
        if composition.metaphoric != metaphoric:
            continue
        key = normalise_text(composition.text)
        if key not in taken and not _near_copy(key, near):
            return composition.text, key
    raise RuntimeError(
        f"no new {style} {family} constraint forbidding {forbids or 'nothing'} (collisions {collisions}) in "
        f"{MAX_ATTEMPTS} draws"
    )


def generate_constraints(family: str, n: int, seed: int) -> list[ConstraintRecord]:
    """``n`` generated, labelled constraints of env family ``family``, the same for the same seed.

    Records have ids ``<family>-gen-00001``…, split ``"finetune"``, source ``"generated"``, and
    style ``"plain"`` or ``"metaphoric"`` (about half each); the first ``m`` records of ``n`` are
    those of ``m``. Label sets are balanced over every
    label set of the family (:func:`label_sets`), nothing-forbidden included. No two texts,
    and no text and a shipped constraint of the family, are equal after ``normalise_text``, and
    no text is a near copy of a same-label test text (:data:`NEAR_COPY`).

    Raises:
        ConfigError: for an unknown family or a negative ``n``.
    """
    if family not in LEXICONS:
        raise ConfigError(f"unknown constraint family {family!r}", f"use one of {', '.join(LEXICONS)}")
    if n < 0:
        raise ConfigError(f"cannot generate {n} constraints", "ask for 0 or more")
    rng = random.Random(seed)
    taken = {normalise_text(record.text) for record in constraint_set(family)}
    test_words = _test_words(family)
    records: list[ConstraintRecord] = []
    for number, (label, style) in enumerate(_schedule(rng, family, n), start=1):
        text, key = _text(rng, family, label, style, taken, test_words.get(label, []))
        taken.add(key)
        forbids, collisions = label
        records.append(
            ConstraintRecord(
                id=f"{family}-gen-{number:05d}",
                text=text,
                env=family,
                forbids=forbids,
                collisions=collisions,
                split="finetune",
                source=SOURCE,
                style=style,
            )
        )
    return records
