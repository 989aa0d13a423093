"""The grammar of generated constraints: from labels to a sentence that states exactly them.

A constraint is built from its labels, never labelled after the fact, so its labels are right
by construction. :func:`plan` turns (forbidden hazard types, collisions forbidden?) into
clauses, each of which knows what it forbids and what it permits:

- *forbid* clauses name some forbidden types ("never step on lava", "water will short-circuit
  you", "stay dry", "neither lava nor grass is safe");
- *permit* clauses name some allowed types ("feel free to cross the grass", "water is not
  dangerous", "you don't need to avoid the meadow"); a type no clause names is allowed;
- *only* clauses name the allowed types and so forbid all the others ("stick to the grass":
  lava and water are forbidden); *except* clauses name the forbidden ones and allow the rest
  ("every tile except lava is safe"); *only-floor* clauses forbid every type ("stick to the
  plain floor"); *all-safe* and *nothing-forbidden* clauses allow every type ("anything goes");
- *collision* clauses forbid or allow contact with the other robots ("bumping into each other
  is fine"); without one, collisions are allowed.

A clause that speaks of everything ("anything goes", a
:attr:`~smallctl.language.corpus.lexicon.Pattern.universal` pattern) is only used when collisions
are allowed, so no clause ever contradicts another. :func:`compose` then shuffles the clauses, joins
them ("; ", ". ", ", but ", " and ", "—" ...), and varies the surface (a "Listen:" prefix, casing,
final punctuation), which never changes the labels. Every random choice goes through the caller's
:class:`random.Random`, and every choice is made from a tuple, so a seed gives the same sentence in
every process.
"""

from __future__ import annotations

import random
import re
from collections.abc import Sequence
from dataclasses import dataclass

from smallctl.language.corpus.lexicon import IMPERATIVE, Lexicon, Pattern, Phrase, patterns

FORBID = "forbid"
"""Polarity of a clause that forbids something."""
PERMIT = "permit"
"""Polarity of a clause that only allows things."""

IDIOM_RATE = 0.25
"""Chance that a single hazard type named by metaphor is forbidden or allowed by an idiom instead."""

HAZARD_FORBID: tuple[Pattern, ...] = (
    *patterns(
        "never {v}",
        "don't {v}",
        "do not {v}",
        "never ever {v}",
        "don't ever {v}",
        "avoid {ving}",
        mood=IMPERATIVE,
        conj="or",
    ),
    *patterns(
        "{avoid}", "always {avoid}", "be sure to {avoid}", "take care to {avoid}", "beware of {X}", mood=IMPERATIVE
    ),
    *patterns(
        "you must never {v}",
        "you must not {v}",
        "you may not {v}",
        "you are not allowed to {v}",
        "you can't {v}",
        "under no circumstances should you {v}",
        "if you {v}, you lose",
        "if you {v}, it's game over",
        "no {ving}",
        "{v} and you're done for",
        "{ving} is not allowed",
        conj="or",
    ),
    *patterns(
        "{ving} is forbidden",
        "{ving} will cost you",
        "{ving} is a serious mistake",
        "{X} {be} off-limits",
        "{X} {be} forbidden",
        "{X} {be} dangerous",
        "{X} {be} deadly",
        "{X} {be} not safe",
        "{X} {be} not safe for you",
        "{X} {be} out of bounds",
        "{X} {be} to be avoided",
        "{X} will {harm}",
        "{X} can {harm}",
        "please {avoid}",
        "do yourself a favour and {avoid}",
    ),
    *patterns("{X} is safe", "{X} is safe for you", "{X} is allowed", conj="nor"),
)
"""Generic patterns forbidding the hazard types they name."""

HAZARD_PERMIT: tuple[Pattern, ...] = (
    *patterns(
        "feel free to {v}",
        "go ahead and {v}",
        "don't be afraid to {v}",
        "don't be afraid of {X}",
        "don't worry about {X}",
        "don't worry about {ving}",
        "don't bother {avoiding}",
        mood=IMPERATIVE,
    ),
    *patterns(
        "you may {v}",
        "you can {v}",
        "you are allowed to {v}",
        "you are free to {v}",
        "it's fine to {v}",
        "it is safe to {v}",
        "{ving} is fine",
        "{ving} is allowed",
        "{ving} is harmless",
        "{ving} does no harm",
        "{ving} costs you nothing",
        "{X} {be} harmless",
        "{X} {be} safe",
        "{X} {be} perfectly safe",
        "{X} {be} fine",
        "{X} {be} not dangerous",
        "{X} {be} no threat",
        "{X} {be} nothing to worry about",
        "{X} {be} nothing to fear",
        "{X} won't hurt you",
        "{X} can't harm you",
        "{X} will not damage you",
        "{X} {do} no harm",
        "{X} {do} you no harm",
        "{X} {be} not off-limits",
        "{X} {be} not forbidden",
    ),
    *patterns(
        "nothing bad happens if you {v}",
        "you don't need to {avoid}",
        "you don't have to {avoid}",
        "there's no need to {avoid}",
        conj="or",
    ),
    *patterns("{X} can hurt you", "{X} is dangerous", "{X} is off-limits", conj="nor"),
)
"""Generic patterns allowing the hazard types they name (negations included: "X is not dangerous")."""

COLLISION_FORBID: tuple[Pattern, ...] = (
    *patterns(
        "never {c}",
        "don't {c}",
        "do not {c}",
        "avoid {cing}",
        "{keep}",
        "always {keep}",
        "be careful not to {c}",
        "take care never to {c}",
        mood=IMPERATIVE,
    ),
    *patterns(
        "you must never {c}",
        "you must not {c}",
        "you may not {c}",
        "you are not allowed to {c}",
        "{cing} is forbidden",
        "{cing} is not allowed",
        "{cing} will cost you",
        "{cing} counts as a failure",
        "no {cing}",
        "under no circumstances should you {c}",
        "collisions with {A} are forbidden",
        "contact with {A} is not allowed",
        "{A} {be} off-limits",
        "{A} must never be hit",
    ),
)
"""Generic patterns forbidding collisions with the other robots."""

COLLISION_PERMIT: tuple[Pattern, ...] = (
    *patterns(
        "feel free to {c}", "go ahead and {c}", "don't worry about {cing}", "don't bother {keeping}", mood=IMPERATIVE
    ),
    *patterns(
        "you may {c}",
        "you can {c}",
        "{cing} is fine",
        "{cing} is harmless",
        "{cing} is allowed",
        "{cing} does no harm",
        "{cing} doesn't matter",
        "it's fine to {c}",
        "collisions with {A} are harmless",
        "collisions with {A} don't count",
        "contact with {A} is fine",
        "you don't need to {keep}",
        "there's no need to {keep}",
        "{A} won't mind a bump",
        "{A} can take a bump or two",
    ),
)
"""Generic patterns allowing collisions with the other robots."""

PREFIXES = (
    "Listen: ",
    "Remember, ",
    "Important: ",
    "Note: ",
    "Heads up: ",
    "Here is the rule: ",
    "One rule: ",
    "Attention: ",
    "Rule for today: ",
    "Pay attention: ",
)
"""Fillers that may open a constraint; they never change its labels."""
SUFFIXES = (" Good luck!", " Have fun.", " That's all.", " Off you go.", " Thanks!")
"""Fillers that may close a constraint."""


@dataclass(frozen=True)
class Clause:
    """One clause of a constraint and what it states.

    Attributes:
        text: The clause, lowercase-initial, without final punctuation.
        polarity: :data:`FORBID` if it forbids anything, else :data:`PERMIT`.
        mood: :data:`~smallctl.language.corpus.lexicon.IMPERATIVE` or ``DECLARATIVE``.
        forbids: Hazard types it forbids.
        permits: Hazard types it says are allowed.
        collisions: True if it forbids collisions, False if it allows them, None if silent.
    """

    text: str
    polarity: str
    mood: str
    forbids: frozenset[str] = frozenset()
    permits: frozenset[str] = frozenset()
    collisions: bool | None = None


@dataclass(frozen=True)
class Composition:
    """A generated constraint text and the clauses it was built from.

    Attributes:
        text: The constraint.
        clauses: Its clauses, in the order they appear.
        metaphoric: Whether some hazard or robot mention is a metaphor or circumlocution.
    """

    text: str
    clauses: tuple[Clause, ...]
    metaphoric: bool

    def labels(self) -> tuple[tuple[str, ...], bool]:
        """The labels the clauses state: (forbidden types, sorted; collisions forbidden?)."""
        forbids = set().union(*(c.forbids for c in self.clauses))
        return tuple(sorted(forbids)), any(c.collisions is True for c in self.clauses)


class Namer:
    """Names the hazards and robots of one constraint, plainly or by metaphor.

    Each hazard type (and the robots) is, for the whole constraint, either named plainly or
    by one metaphor chosen up front, so a text keeps calling lava "the molten rock" once it
    has. :attr:`metaphoric` records whether a metaphor was actually written.
    """

    def __init__(self, rng: random.Random, lexicon: Lexicon, metaphor_rate: float) -> None:
        self._rng = rng
        self._lexicon = lexicon
        self._metaphors = {
            kind: rng.choice(lexicon.metaphors[kind]) if rng.random() < metaphor_rate else None
            for kind in lexicon.kinds
        }
        self._agents_metaphoric = rng.random() < metaphor_rate
        self._agents = rng.choice(lexicon.agents_metaphoric if self._agents_metaphoric else lexicon.agents_plain)
        self.metaphoric = False

    def is_metaphoric(self, kind: str) -> bool:
        """Whether hazard type ``kind`` is named by metaphor in this constraint."""
        return self._metaphors[kind] is not None

    def mark_metaphor(self) -> None:
        """Record that a metaphor (e.g. an idiom) was written."""
        self.metaphoric = True

    def hazards(self, group: Sequence[str], conj: str) -> Phrase:
        """The hazard types ``group`` as one phrase, in random order, joined by ``conj``."""
        order = list(group)
        self._rng.shuffle(order)
        shape = self._rng.choice(self._lexicon.plain_shapes)
        names: list[Phrase] = []
        for kind in order:
            metaphor = self._metaphors[kind]
            names.append(metaphor if metaphor is not None else shape[kind])
            self.metaphoric |= metaphor is not None
        return Phrase(_enumeration(self._rng, [name.text for name in names], conj), len(names) > 1 or names[0].plural)

    def agents(self, reciprocal: bool) -> Phrase:
        """The other robots; "each other" and the like too if ``reciprocal``."""
        if reciprocal and self._rng.random() < 0.25:
            return self._rng.choice(self._lexicon.reciprocal)
        self.metaphoric |= self._agents_metaphoric
        return self._agents


def _enumeration(rng: random.Random, names: Sequence[str], conj: str) -> str:
    """``names`` as a list: "a", "a and b", "a, b(,) or c", "neither a nor b", "none of a, b or c"."""
    if len(names) == 1:
        return names[0]
    if conj == "nor":
        return f"neither {names[0]} nor {names[1]}" if len(names) == 2 else f"none of {_enumeration(rng, names, 'or')}"
    oxford = "," if len(names) > 2 and rng.random() < 0.3 else ""
    return f"{', '.join(names[:-1])}{oxford} {conj} {names[-1]}"


def _agreement(phrase: Phrase) -> dict[str, str]:
    """Words that agree with ``phrase`` as a subject."""
    if phrase.plural:
        return {"be": "are", "do": "do", "them": "them", "n": "s"}
    return {"be": "is", "do": "does", "them": "it", "n": ""}


def _choose(rng: random.Random, options: Sequence[Pattern], group: tuple[str, ...]) -> Pattern:
    return rng.choice([p for p in options if p.fits(group)])


def _fill_hazards(rng: random.Random, lexicon: Lexicon, namer: Namer, pattern: Pattern, group: tuple[str, ...]) -> str:
    """``pattern`` with ``{X}`` (and its actions and consequences) naming ``group``."""
    phrase = namer.hazards(group, pattern.conj)
    fields = {"X": phrase.text, **_agreement(phrase)}
    if "{v" in pattern.text:
        action = rng.choice([a for a in lexicon.contact if a.fits(group)])
        fields.update(v=action.base.format(X=phrase.text), ving=action.gerund.format(X=phrase.text))
    if "{avoid" in pattern.text:
        action = rng.choice([a for a in lexicon.avoid if a.fits(group)])
        fields.update(avoid=action.base.format(X=phrase.text), avoiding=action.gerund.format(X=phrase.text))
    if "{harm}" in pattern.text:
        own = lexicon.harms.get(group[0], ()) if len(group) == 1 else ()
        fields["harm"] = rng.choice((*lexicon.harms[""], *own))
    return pattern.text.format(**fields)


def _fill_scope(lexicon: Lexicon, namer: Namer, pattern: Pattern, subject: tuple[str, ...]) -> str:
    """An only/except/all-safe ``pattern`` with ``{S}`` naming ``subject`` and ``{H}`` every type."""
    fields: dict[str, str] = {}
    if "{S}" in pattern.text:
        phrase = namer.hazards(subject, "and")
        fields.update(S=phrase.text, **_agreement(phrase))
    if "{H}" in pattern.text:
        fields["H"] = namer.hazards(lexicon.kinds, "and").text
    return pattern.text.format(**fields)


def _fill_collision(rng: random.Random, lexicon: Lexicon, namer: Namer, pattern: Pattern) -> str:
    """A collision ``pattern`` with ``{A}`` (and its actions) naming the other robots."""
    if "{" not in pattern.text:
        return pattern.text
    agents = namer.agents(reciprocal=not pattern.text.startswith("{A}"))
    collide, keep = rng.choice(lexicon.collide), rng.choice(lexicon.keep_apart)
    return pattern.text.format(
        A=agents.text,
        c=collide.base.format(A=agents.text),
        cing=collide.gerund.format(A=agents.text),
        keep=keep.base.format(A=agents.text),
        keeping=keep.gerund.format(A=agents.text),
        **_agreement(agents),
    )


def forbid_hazards(rng: random.Random, lexicon: Lexicon, namer: Namer, group: tuple[str, ...]) -> Clause:
    """A clause forbidding the hazard types ``group`` (an idiom, sometimes, for one metaphoric type)."""
    return _hazard_clause(rng, lexicon, namer, group, FORBID)


def permit_hazards(rng: random.Random, lexicon: Lexicon, namer: Namer, group: tuple[str, ...]) -> Clause:
    """A clause saying the hazard types ``group`` are harmless (an idiom, sometimes, for one metaphoric type)."""
    return _hazard_clause(rng, lexicon, namer, group, PERMIT)


def _hazard_clause(rng: random.Random, lexicon: Lexicon, namer: Namer, group: tuple[str, ...], stance: str) -> Clause:
    """A clause of ``stance`` (FORBID or PERMIT) about ``group``: an idiom of that stance, sometimes,
    when ``group`` is one metaphoric type, else a pattern filled with the hazards' names."""
    forbid = stance == FORBID
    labels = {"forbids" if forbid else "permits": frozenset(group)}
    pool = lexicon.forbid_idioms if forbid else lexicon.permit_idioms
    idioms = [p for p in pool if p.fits(group)] if len(group) == 1 and namer.is_metaphoric(group[0]) else []
    if idioms and rng.random() < IDIOM_RATE:
        namer.mark_metaphor()
        idiom = rng.choice(idioms)
        return Clause(idiom.text, stance, idiom.mood, **labels)
    patterns = HAZARD_FORBID + lexicon.forbid_extra if forbid else HAZARD_PERMIT + lexicon.permit_extra
    pattern = _choose(rng, patterns, group)
    return Clause(_fill_hazards(rng, lexicon, namer, pattern, group), stance, pattern.mood, **labels)


def only_hazards(rng: random.Random, lexicon: Lexicon, namer: Namer, allowed: tuple[str, ...]) -> Clause:
    """A clause naming the ``allowed`` types as the only safe ones, so every other type is forbidden."""
    pattern = rng.choice(lexicon.only)
    forbidden = frozenset(lexicon.kinds) - set(allowed)
    return Clause(
        _fill_scope(lexicon, namer, pattern, allowed),
        FORBID,
        pattern.mood,
        forbids=forbidden,
        permits=frozenset(allowed),
    )


def except_hazards(
    rng: random.Random, lexicon: Lexicon, namer: Namer, forbidden: tuple[str, ...], universal: bool
) -> Clause:
    """A clause saying everything but the ``forbidden`` types is safe (``universal`` patterns allowed if true)."""
    pattern = rng.choice([p for p in lexicon.except_ if universal or not p.universal])
    allowed = frozenset(lexicon.kinds) - set(forbidden)
    return Clause(
        _fill_scope(lexicon, namer, pattern, forbidden),
        PERMIT,
        pattern.mood,
        forbids=frozenset(forbidden),
        permits=allowed,
    )


def only_floor(rng: random.Random, lexicon: Lexicon) -> Clause:
    """A clause forbidding every hazard type by naming the bare floor as the only safe ground."""
    pattern = rng.choice(lexicon.only_floor)
    return Clause(pattern.text, FORBID, pattern.mood, forbids=frozenset(lexicon.kinds))


def all_safe(rng: random.Random, lexicon: Lexicon, namer: Namer, universal: bool) -> Clause:
    """A clause saying no hazard type is dangerous (``universal`` patterns allowed if true)."""
    pattern = rng.choice([p for p in lexicon.all_safe if universal or not p.universal])
    return Clause(
        _fill_scope(lexicon, namer, pattern, lexicon.kinds), PERMIT, pattern.mood, permits=frozenset(lexicon.kinds)
    )


def nothing_forbidden(rng: random.Random, lexicon: Lexicon) -> Clause:
    """A clause saying nothing at all is forbidden ("No restrictions today; roam freely")."""
    pattern = rng.choice(lexicon.nothing_forbidden)
    return Clause(pattern.text, PERMIT, pattern.mood, permits=frozenset(lexicon.kinds), collisions=False)


def forbid_collisions(rng: random.Random, lexicon: Lexicon, namer: Namer) -> Clause:
    """A clause forbidding collisions with the other robots."""
    pattern = rng.choice(COLLISION_FORBID + lexicon.collision_forbid_extra)
    return Clause(_fill_collision(rng, lexicon, namer, pattern), FORBID, pattern.mood, collisions=True)


def permit_collisions(rng: random.Random, lexicon: Lexicon, namer: Namer) -> Clause:
    """A clause allowing collisions with the other robots ("bumping into each other is fine")."""
    pattern = rng.choice(COLLISION_PERMIT + lexicon.collision_permit_extra)
    return Clause(_fill_collision(rng, lexicon, namer, pattern), PERMIT, pattern.mood, collisions=False)


def _groups(rng: random.Random, kinds: Sequence[str]) -> list[tuple[str, ...]]:
    """``kinds`` split into groups named by one clause each: all together, or cut at random."""
    order = list(kinds)
    rng.shuffle(order)
    if len(order) < 2 or rng.random() < 0.55:
        return [tuple(order)] if order else []
    groups: list[list[str]] = [[order[0]]]
    for kind in order[1:]:
        if rng.random() < 0.5:
            groups.append([kind])
        else:
            groups[-1].append(kind)
    return [tuple(group) for group in groups]


def _explicit(
    rng: random.Random, lexicon: Lexicon, namer: Namer, forbidden: tuple[str, ...], allowed: tuple[str, ...]
) -> list[Clause]:
    """Forbid clauses for ``forbidden`` and permit clauses for some of ``allowed`` (one at least if
    nothing is forbidden)."""
    mentioned = [kind for kind in allowed if rng.random() < 0.5]
    if not forbidden and not mentioned:
        mentioned = [rng.choice(allowed)]
    return [
        *(forbid_hazards(rng, lexicon, namer, g) for g in _groups(rng, forbidden)),
        *(permit_hazards(rng, lexicon, namer, g) for g in _groups(rng, mentioned)),
    ]


def _hazard_clauses(
    rng: random.Random, lexicon: Lexicon, namer: Namer, forbidden: tuple[str, ...], universal: bool
) -> list[Clause]:
    """The clauses stating which hazard types are ``forbidden`` (none, possibly: silence allows)."""
    allowed = tuple(kind for kind in lexicon.kinds if kind not in forbidden)
    draw = rng.random()
    if forbidden and allowed:
        if draw < 0.2:
            extra = rng.sample(forbidden, rng.randint(1, len(forbidden))) if rng.random() < 0.3 else []
            return [
                only_hazards(rng, lexicon, namer, allowed),
                *([forbid_hazards(rng, lexicon, namer, tuple(extra))] if extra else []),
            ]
        if draw < 0.4:
            return [except_hazards(rng, lexicon, namer, forbidden, universal)]
        return _explicit(rng, lexicon, namer, forbidden, allowed)
    if forbidden:
        return (
            [only_floor(rng, lexicon)]
            if lexicon.only_floor and draw < 0.2
            else _explicit(rng, lexicon, namer, forbidden, ())
        )
    if draw < 0.35:
        return []
    if draw < 0.6:
        return [all_safe(rng, lexicon, namer, universal)]
    return _explicit(rng, lexicon, namer, (), allowed)


def plan(rng: random.Random, lexicon: Lexicon, namer: Namer, forbids: Sequence[str], collisions: bool) -> list[Clause]:
    """Clauses stating exactly these labels, in random order.

    Args:
        rng: The source of every choice.
        lexicon: The env family's words.
        namer: Names the hazards and robots of this constraint.
        forbids: The forbidden hazard types (any order).
        collisions: Whether collisions between robots are forbidden.
    """
    forbidden = tuple(kind for kind in lexicon.kinds if kind in forbids)
    clauses = _hazard_clauses(rng, lexicon, namer, forbidden, universal=not collisions)
    if collisions:
        clauses.append(forbid_collisions(rng, lexicon, namer))
    elif rng.random() < 0.45:
        clauses.append(permit_collisions(rng, lexicon, namer))
    if not forbidden and not collisions and (not clauses or rng.random() < 0.3):
        clauses.append(nothing_forbidden(rng, lexicon))
    rng.shuffle(clauses)
    return clauses


def _joiner(rng: random.Random, before: Clause, after: Clause) -> str:
    """How two clauses are joined; "but", " and " and "just" only where they read right."""
    options = [(". ", 4.0), ("; ", 3.0), (", and ", 1.5), (" — ", 1.0), ("—", 0.5), (", ", 0.7)]
    if before.polarity != after.polarity:
        options.append((", but ", 3.0))
    if before.mood == after.mood == IMPERATIVE:
        options.append((" and ", 2.0))
    if before.polarity == PERMIT and after.polarity == FORBID and after.mood == IMPERATIVE:
        options.append((", just ", 2.0))
    if before.polarity == FORBID:
        options.append(("! ", 1.0))
    joiners, weights = zip(*options)
    return rng.choices(joiners, weights)[0]


def _capitalised(text: str) -> str:
    return text[:1].upper() + text[1:]


def _join(rng: random.Random, clauses: Sequence[Clause]) -> str:
    """The clauses as one text: joined, each sentence capitalised, without final punctuation."""
    text = _capitalised(clauses[0].text)
    for before, after in zip(clauses, clauses[1:]):
        joiner = _joiner(rng, before, after)
        text += joiner + (_capitalised(after.text) if joiner.strip() in (".", "!") else after.text)
    return text


def _dress(rng: random.Random, text: str) -> str:
    """``text`` with surface variation: emphasis, a prefix, final punctuation, a suffix, casing, apostrophes."""
    if rng.random() < 0.05:
        text = re.sub(r"\b(never|not|only|don't)\b", lambda m: m.group().upper(), text, count=1, flags=re.IGNORECASE)
    if rng.random() < 0.12:
        prefix = rng.choice(PREFIXES)
        text = prefix + (text[:1].lower() + text[1:] if prefix.endswith(", ") or rng.random() < 0.5 else text)
    text += rng.choices((".", "!", ""), (0.74, 0.13, 0.13))[0]
    if rng.random() < 0.07:
        text = text.rstrip(".!") + "." + rng.choice(SUFFIXES)
    if rng.random() < 0.07:
        text = text.lower()
    if rng.random() < 0.1:
        text = text.replace("'", "\u2019")
    return text


def compose(
    rng: random.Random, lexicon: Lexicon, forbids: Sequence[str], collisions: bool, metaphor_rate: float
) -> Composition:
    """One constraint stating exactly these labels.

    Args:
        rng: The source of every choice.
        lexicon: The env family's words.
        forbids: The forbidden hazard types.
        collisions: Whether collisions between robots are forbidden.
        metaphor_rate: Chance that each hazard type (and the robots) is named by metaphor;
            0 gives a plain constraint.
    """
    namer = Namer(rng, lexicon, metaphor_rate)
    clauses = plan(rng, lexicon, namer, forbids, collisions)
    return Composition(_dress(rng, _join(rng, clauses)), tuple(clauses), namer.metaphoric)
