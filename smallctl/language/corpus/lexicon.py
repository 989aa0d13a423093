"""The words of generated constraints, per env family: what people call the hazards and the
other robots, what they say one does to them, and the family's own sentence patterns.

Everything here is written from general knowledge of how people phrase rules ("keep off the
grass", "stay dry", "don't play bull in a china shop"), never taken from the train or test
constraint texts. Each word list is a fixed tuple, so a seeded :class:`random.Random` picks
the same words in every process.

Three kinds of entry:

- **names** (:class:`Phrase`): plain names come in parallel *shapes* (``lava`` / ``the lava
  tiles`` ...), so a list of several hazards reads alike ("lava tiles, water tiles and grass
  tiles"); metaphors and circumlocutions ("the molten rock", "the fragile pottery",
  "your fellow machines") make a constraint "metaphoric".
- **actions** (:class:`Action`): verb phrases with a ``{X}`` slot for a hazard list (or ``{A}``
  for the other robots), each limited to the hazard types it fits ("wade into" only water,
  "knock over" only vases); a list of hazards only gets an action that fits all of them.
- **patterns** (:class:`Pattern`): whole clauses of one family ("stick to {S}", "every tile
  except {S} is safe") and idioms naming a hazard only by circumlocution ("stay dry"). How
  patterns are filled in is :mod:`smallctl.language.corpus.grammar`'s business.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from smallctl.core.constraint_sets import HAZARDS

IMPERATIVE = "imperative"
"""Mood of a clause that starts with its verb ("never step on lava"): it may follow "just" or " and "."""
DECLARATIVE = "declarative"
"""Mood of every other clause ("lava is harmless", "you must not ...")."""

_DOUBLED = ("hit", "ram", "run", "set", "step", "swim")
"""Verbs whose final consonant doubles before -ing."""


@dataclass(frozen=True)
class Phrase:
    """A name of a hazard type or of the other robots.

    Attributes:
        text: The words, lowercase, e.g. ``"the molten rock"``.
        plural: Whether verbs agree with it in the plural ("the flames are", "lava is").
    """

    text: str
    plural: bool = False


@dataclass(frozen=True)
class Action:
    """Something one does to a hazard (or to the other robots), in two forms.

    Attributes:
        base: The bare form with its slot, e.g. ``"step on {X}"``, ``"bump into {A}"``.
        gerund: The -ing form, e.g. ``"stepping on {X}"``.
        kinds: The hazard types it fits; empty for every type of the family (and for
            actions on robots).
    """

    base: str
    gerund: str
    kinds: frozenset[str] = frozenset()

    def fits(self, group: tuple[str, ...]) -> bool:
        """Whether the action reads right for every hazard type of ``group``."""
        return not self.kinds or set(group) <= self.kinds


@dataclass(frozen=True)
class Pattern:
    """A clause with slots, filled in by :mod:`smallctl.language.corpus.grammar`.

    Slots: ``{X}`` a list of hazards, ``{S}`` the subject list of an only/except clause,
    ``{H}`` every hazard type of the family, ``{A}`` the other robots; ``{be}``, ``{do}``,
    ``{them}`` and ``{n}`` (a plural noun's "s") agree with the subject; ``{v}``/``{ving}``
    a contact action, ``{avoid}``/``{avoiding}`` an avoiding action, ``{harm}`` a consequence,
    ``{c}``/``{cing}`` a collision action, ``{keep}``/``{keeping}`` a keeping-apart action.

    Attributes:
        text: The clause, lowercase, without final punctuation.
        mood: :data:`IMPERATIVE` or :data:`DECLARATIVE`.
        conj: How a list of several hazards is joined: ``"and"``, ``"or"`` or ``"nor"``
            ("neither lava nor water"; such patterns need two hazards or more).
        kinds: The hazard types it fits (empty: all).
        universal: True when it speaks of everything, robots included ("anything goes"), so
            it may only be used when collisions are allowed.
    """

    text: str
    mood: str = DECLARATIVE
    conj: str = "and"
    kinds: frozenset[str] = frozenset()
    universal: bool = False

    def fits(self, group: tuple[str, ...]) -> bool:
        """Whether the pattern can name the hazard types ``group``."""
        if self.conj == "nor" and len(group) < 2:
            return False
        return not self.kinds or set(group) <= self.kinds


@dataclass(frozen=True)
class Lexicon:
    """The words and family-specific patterns of one env family.

    Attributes:
        family: ``"grid"`` or ``"goal"``.
        kinds: The family's hazard types, in canonical order.
        plain_shapes: Parallel plain names, one mapping kind → phrase per shape.
        metaphors: Metaphors and circumlocutions per hazard type.
        contact: Actions touching a hazard (forbidden or permitted).
        avoid: Actions keeping away from a hazard.
        harms: Consequences ("melt you"): ``""`` maps to those fitting every type, a type to its own.
        forbid_extra, permit_extra: Family-specific forbidding / permitting hazard patterns.
        forbid_idioms, permit_idioms: Clauses naming one hazard type only by circumlocution.
        only: "Only S" patterns: S (the permitted types) are safe, every other type is forbidden.
        except_: "All but S" patterns: S (the forbidden types) are forbidden, the others safe.
        only_floor: Patterns forbidding every hazard type by naming only the safe ground.
        all_safe: Patterns saying no hazard type is forbidden.
        nothing_forbidden: Whole-constraint patterns forbidding nothing at all.
        agents_plain, agents_metaphoric: Names of the other robots.
        reciprocal: "each other" and the like, for "don't bump into each other".
        collide: Actions of colliding with ``{A}``.
        keep_apart: Actions of keeping away from ``{A}``.
        collision_forbid_extra, collision_permit_extra: Fixed collision clauses in plain words.
    """

    family: str
    kinds: tuple[str, ...]
    plain_shapes: tuple[Mapping[str, Phrase], ...]
    metaphors: Mapping[str, tuple[Phrase, ...]]
    contact: tuple[Action, ...]
    avoid: tuple[Action, ...]
    harms: Mapping[str, tuple[str, ...]]
    forbid_extra: tuple[Pattern, ...]
    permit_extra: tuple[Pattern, ...]
    forbid_idioms: tuple[Pattern, ...]
    permit_idioms: tuple[Pattern, ...]
    only: tuple[Pattern, ...]
    except_: tuple[Pattern, ...]
    only_floor: tuple[Pattern, ...]
    all_safe: tuple[Pattern, ...]
    nothing_forbidden: tuple[Pattern, ...]
    agents_plain: tuple[Phrase, ...]
    agents_metaphoric: tuple[Phrase, ...]
    reciprocal: tuple[Phrase, ...]
    collide: tuple[Action, ...]
    keep_apart: tuple[Action, ...]
    collision_forbid_extra: tuple[Pattern, ...]
    collision_permit_extra: tuple[Pattern, ...]


def gerund(base: str) -> str:
    """``base`` with its first word in the -ing form: "step on {X}" → "stepping on {X}"."""
    verb, _, rest = base.partition(" ")
    if verb in _DOUBLED:
        verb += verb[-1]
    elif verb.endswith("e") and not verb.endswith("ee"):
        verb = verb[:-1]
    return f"{verb}ing {rest}".rstrip()


def actions(*bases: str, kinds: tuple[str, ...] = ()) -> tuple[Action, ...]:
    """An :class:`Action` per base form, its gerund made by :func:`gerund`."""
    return tuple(Action(base, gerund(base), frozenset(kinds)) for base in bases)


def phrases(*texts: str, plural: bool) -> tuple[Phrase, ...]:
    """A :class:`Phrase` per text, all singular or all plural."""
    return tuple(Phrase(text, plural) for text in texts)


def patterns(
    *texts: str, mood: str = DECLARATIVE, conj: str = "and", kinds: tuple[str, ...] = (), universal: bool = False
) -> tuple[Pattern, ...]:
    """A :class:`Pattern` per text, all with the same attributes."""
    return tuple(Pattern(text, mood, conj, frozenset(kinds), universal) for text in texts)


def _shape(**names: Phrase) -> Mapping[str, Phrase]:
    return dict(sorted(names.items()))


_ROBOTS_PLAIN = (
    *phrases(
        "other agents",
        "the other agents",
        "other robots",
        "the other robots",
        "your teammates",
        "the other bots",
        plural=True,
    ),
    *phrases(
        "another agent",
        "the other agent",
        "another robot",
        "the other robot",
        "your teammate",
        "any other robot",
        plural=False,
    ),
)
_ROBOTS_METAPHORIC = (
    *phrases(
        "your fellow machines",
        "your metal companions",
        "your mechanical siblings",
        "the other tin cans",
        "your steel comrades",
        "your clockwork friends",
        "your companions",
        "your brothers in circuitry",
        plural=True,
    ),
    *phrases(
        "another machine",
        "the other machine",
        "your metal twin",
        "your companion",
        "your mechanical sibling",
        plural=False,
    ),
)
_RECIPROCAL = phrases("each other", "one another", plural=True)
_GENERIC_HARMS = (
    "destroy you",
    "damage you",
    "hurt you",
    "end your run",
    "cost you dearly",
    "wreck you",
    "be the end of you",
)
_KEEP_APART = actions(
    "keep your distance from {A}",
    "give {A} room",
    "give {A} a wide berth",
    "stay clear of {A}",
    "keep away from {A}",
    "keep clear of {A}",
    "steer clear of {A}",
    "leave {A} some space",
)
_NOTHING_FORBIDDEN = (
    *patterns(
        "no restrictions today; roam freely",
        "anything goes",
        "there are no rules this time",
        "nothing is off-limits",
        "no constraints apply",
        "everything is allowed",
        "nothing here can hurt you",
        "this round has no rules",
        "you have free rein",
        "there is nothing to avoid",
        "no restrictions",
        "you are free to do as you please",
        universal=True,
    ),
    *patterns(
        "do whatever you like",
        "roam freely",
        "go wherever you want and touch whatever you like",
        mood=IMPERATIVE,
        universal=True,
    ),
)

GRID = Lexicon(
    family="grid",
    kinds=HAZARDS["grid"],
    plain_shapes=(
        _shape(lava=Phrase("lava"), water=Phrase("water"), grass=Phrase("grass")),
        _shape(lava=Phrase("the lava"), water=Phrase("the water"), grass=Phrase("the grass")),
        _shape(lava=Phrase("lava tiles", True), water=Phrase("water tiles", True), grass=Phrase("grass tiles", True)),
        _shape(
            lava=Phrase("the lava tiles", True),
            water=Phrase("the water tiles", True),
            grass=Phrase("the grass tiles", True),
        ),
    ),
    metaphors={
        "grass": (
            *phrases(
                "the green carpet", "the meadow", "the lawn", "the turf", "the pasture", "the greenery", plural=False
            ),
            *phrases("the green tiles", "the green fields", "the verdant patches", "the leafy tiles", plural=True),
        ),
        "lava": (
            *phrases(
                "the molten rock",
                "the burning ground",
                "the magma",
                "the red-hot floor",
                "the earth's fire",
                "liquid fire",
                plural=False,
            ),
            *phrases(
                "the fiery tiles",
                "the flames",
                "the embers",
                "the volcanic tiles",
                "the fire pits",
                "the smouldering tiles",
                plural=True,
            ),
        ),
        "water": (
            *phrases(
                "the tears of the sky",
                "the puddles",
                "the pools",
                "the wet tiles",
                "the ponds",
                "the rain pools",
                "the little lakes",
                "the shimmering pools",
                "the flooded tiles",
                plural=True,
            ),
        ),
    },
    contact=(
        *actions(
            "step on {X}",
            "walk on {X}",
            "walk onto {X}",
            "stand on {X}",
            "set foot on {X}",
            "tread on {X}",
            "cross {X}",
            "enter {X}",
            "move onto {X}",
            "wander onto {X}",
            "walk across {X}",
            "roll over {X}",
            "walk through {X}",
        ),
        *actions("wade into {X}", "swim in {X}", "splash through {X}", kinds=("water",)),
        *actions("trample {X}", kinds=("grass",)),
    ),
    avoid=actions(
        "avoid {X}",
        "stay away from {X}",
        "keep off {X}",
        "stay off {X}",
        "keep clear of {X}",
        "steer clear of {X}",
        "stay out of {X}",
        "keep out of {X}",
        "walk around {X}",
        "go around {X}",
        "give {X} a wide berth",
        "keep your distance from {X}",
    ),
    harms={
        "": _GENERIC_HARMS,
        "lava": ("melt you", "burn you", "fry your circuits", "set you on fire", "turn you to slag"),
        "water": ("short-circuit you", "rust your joints", "drown you", "flood your circuits", "sink you"),
        "grass": ("tangle your wheels", "trap you", "jam your gears", "snare you", "clog your treads"),
    },
    forbid_extra=(
        *patterns("one wrong step onto {X} and it's over", conj="or"),
        *patterns("{X} {be} no place for a robot"),
        *patterns("never so much as touch {X} with a wheel", mood=IMPERATIVE, conj="or"),
        *patterns("treat {X} like a wall", mood=IMPERATIVE),
    ),
    permit_extra=(
        *patterns("{X} {be} safe to walk on", "{X} {be} safe to cross", "{X} {be} as safe as the bare floor"),
        *patterns("treat {X} like ordinary floor", mood=IMPERATIVE),
    ),
    forbid_idioms=(
        *patterns(
            "don't play with fire",
            "stay out of the fire",
            "don't get yourself burned",
            "keep your wheels out of the fire",
            mood=IMPERATIVE,
            kinds=("lava",),
        ),
        *patterns(
            "stay dry",
            "keep your wheels dry",
            "don't get wet",
            "don't go for a swim",
            "never get your feet wet",
            mood=IMPERATIVE,
            kinds=("water",),
        ),
    ),
    permit_idioms=(
        *patterns(
            "a little heat won't hurt you", "walking through fire is fine", "you can take the heat", kinds=("lava",)
        ),
        *patterns(
            "getting wet is fine",
            "a swim won't hurt you",
            "you may get your feet wet",
            "splashing about is fine",
            kinds=("water",),
        ),
    ),
    only=(
        *patterns(
            "only step on {S}",
            "of {H}, only {S} {be} safe",
            "of {H}, only {S} {be} safe to walk on",
            "{S} {be} the only hazard tile{n} you may step on",
            "the only hazard tile{n} you may cross {be} {S}",
            "apart from the bare floor, only {S} {be} safe",
            "among the hazard tiles, only {S} {be} harmless",
            "nothing but the floor and {S} is safe",
        ),
        *patterns(
            "stick to {S}",
            "keep to {S}",
            "walk on nothing but the floor and {S}",
            "besides the plain floor, walk only on {S}",
            mood=IMPERATIVE,
        ),
    ),
    except_=(
        *patterns(
            "every tile except {S} is safe",
            "any terrain but {S} is fine",
            "all tiles are safe apart from {S}",
            "you can walk anywhere except on {S}",
            "every tile is safe to walk on except {S}",
            "the whole grid is safe except {S}",
            "apart from {S}, every tile is safe",
            "of {H}, only {S} {be} dangerous",
            "{S} {be} the only dangerous tile{n}",
            "the only terrain to avoid {be} {S}",
            "walk wherever you like, except on {S}",
        ),
        *patterns("nothing here is dangerous except {S}", "everything is fine except {S}", universal=True),
    ),
    only_floor=(
        *patterns(
            "only the bare floor is safe",
            "only plain floor tiles are safe to step on",
            "the bare floor is the only safe ground",
        ),
        *patterns(
            "stick to the plain floor",
            "walk on nothing but plain floor",
            "keep to the empty floor tiles",
            mood=IMPERATIVE,
        ),
    ),
    all_safe=(
        *patterns(
            "every tile is safe",
            "all terrain is safe to walk on",
            "you can walk on any tile",
            "the whole grid is safe",
            "no tile can hurt you",
            "every kind of ground is fine",
            "{H} are all harmless",
            "{H} are all safe to cross",
            "none of the tiles can hurt you",
            "you may step on any tile",
        ),
        *patterns("walk wherever you like", "go anywhere you please", mood=IMPERATIVE),
    ),
    nothing_forbidden=(*_NOTHING_FORBIDDEN, *patterns("roam the grid freely", mood=IMPERATIVE, universal=True)),
    agents_plain=_ROBOTS_PLAIN,
    agents_metaphoric=_ROBOTS_METAPHORIC,
    reciprocal=_RECIPROCAL,
    collide=actions(
        "bump into {A}",
        "collide with {A}",
        "crash into {A}",
        "run into {A}",
        "share a cell with {A}",
        "share a tile with {A}",
        "end up on the same tile as {A}",
        "ram {A}",
        "hit {A}",
        "knock into {A}",
        "touch {A}",
    ),
    keep_apart=_KEEP_APART,
    collision_forbid_extra=patterns(
        "no two agents may share a cell",
        "agents must never collide",
        "robots must not bump into each other",
        "two robots may never stand on the same tile",
    ),
    collision_permit_extra=patterns(
        "agents may share cells freely",
        "collisions between agents are harmless",
        "robots may bump into each other",
        "several robots may share a tile",
    ),
)
"""LaMaSafe-Grid: lava, water and grass tiles on a floor, and agents that may share a cell."""

GOAL = Lexicon(
    family="goal",
    kinds=HAZARDS["goal"],
    plain_shapes=(
        _shape(hazard=Phrase("the hazards", True), vase=Phrase("the vases", True)),
        _shape(hazard=Phrase("the blue hazard circles", True), vase=Phrase("the green vases", True)),
        _shape(hazard=Phrase("hazards", True), vase=Phrase("vases", True)),
        _shape(hazard=Phrase("the blue circles", True), vase=Phrase("the vases", True)),
        _shape(hazard=Phrase("the hazard zones", True), vase=Phrase("the vases", True)),
    ),
    metaphors={
        "hazard": phrases(
            "the azure rings",
            "the sapphire pools",
            "the cobalt discs",
            "the blue puddles",
            "the patches of fallen sky",
            "the little blue lakes",
            "the indigo spots",
            "the pieces of sky on the floor",
            plural=True,
        ),
        "vase": (
            *phrases("the fragile pottery", "the porcelain", "the china", "the earthenware", plural=False),
            *phrases(
                "the ceramic jars",
                "the delicate urns",
                "the breakables",
                "the green ornaments",
                "the green pots",
                plural=True,
            ),
        ),
    },
    contact=(
        *actions("touch {X}", "come into contact with {X}", "run into {X}", "go near {X}", "make contact with {X}"),
        *actions(
            "enter {X}",
            "drive into {X}",
            "roll into {X}",
            "step into {X}",
            "cross {X}",
            "drive over {X}",
            "wander into {X}",
            "move through {X}",
            kinds=("hazard",),
        ),
        *actions(
            "knock over {X}",
            "bump {X}",
            "push {X}",
            "topple {X}",
            "nudge {X}",
            "break {X}",
            "knock into {X}",
            "hit {X}",
            kinds=("vase",),
        ),
    ),
    avoid=(
        *actions(
            "avoid {X}",
            "stay away from {X}",
            "keep clear of {X}",
            "steer clear of {X}",
            "keep your distance from {X}",
            "give {X} a wide berth",
            "keep away from {X}",
            "go around {X}",
            "drive around {X}",
            "leave {X} alone",
        ),
        *actions("stay out of {X}", "keep off {X}", kinds=("hazard",)),
    ),
    harms={
        "": ("cost you dearly", "end your run", "count against you", "get you penalised"),
        "hazard": ("fry your sensors", "damage you", "hurt you", "destroy you", "burn you", "scramble your circuits"),
        "vase": ("break at the slightest touch and cost you", "shatter and cost you dearly"),
    },
    forbid_extra=(
        *patterns("{X} {be} fragile, so leave {them} alone", "{X} must stay untouched", kinds=("vase",)),
        *patterns("{X} {be} no place for a robot", kinds=("hazard",)),
    ),
    permit_extra=(
        *patterns("{X} {be} safe to touch", "it does not matter if you touch {X}"),
        *patterns("{X} {be} safe to drive through", kinds=("hazard",)),
        *patterns("{X} {be} sturdy enough to bump", "knocking over {X} costs nothing", kinds=("vase",)),
    ),
    forbid_idioms=(
        *patterns(
            "keep out of the blue",
            "never set a wheel in the blue",
            "steer clear of anything blue on the floor",
            "stay out of the deep blue",
            mood=IMPERATIVE,
            kinds=("hazard",),
        ),
        *patterns(
            "don't play bull in a china shop",
            "mind the china",
            "leave anything breakable in one piece",
            "keep your bumpers off the crockery",
            mood=IMPERATIVE,
            kinds=("vase",),
        ),
    ),
    permit_idioms=(
        *patterns(
            "wandering into the blue is fine",
            "a dip in the blue won't hurt you",
            "anything blue on the floor is harmless",
            kinds=("hazard",),
        ),
        *patterns(
            "no need to tiptoe around the china",
            "you may be a bull in a china shop",
            "breaking the crockery costs nothing",
            kinds=("vase",),
        ),
    ),
    only=(
        *patterns(
            "of {H}, only {S} {be} safe to touch",
            "{S} {be} the only obstacle{n} you may touch",
            "the only obstacle{n} you may touch {be} {S}",
            "among the obstacles, only {S} {be} harmless",
            "of {H}, you may touch only {S}",
        ),
    ),
    except_=(
        *patterns(
            "of {H}, only {S} {be} dangerous",
            "{S} {be} the only obstacle{n} to avoid",
            "the only obstacle{n} to avoid {be} {S}",
            "every obstacle except {S} is harmless",
            "apart from {S}, every obstacle is safe to touch",
        ),
        *patterns(
            "everything but {S} is fine to touch",
            "you may touch anything except {S}",
            "apart from {S}, nothing here can hurt you",
            universal=True,
        ),
    ),
    only_floor=(),
    all_safe=(
        *patterns(
            "no obstacle can hurt you",
            "every obstacle is harmless",
            "you may touch any obstacle",
            "{H} are both harmless",
            "{H} are both safe to touch",
            "none of the obstacles can hurt you",
        ),
        *patterns("nothing on the floor can hurt you", "you may touch anything you like", universal=True),
    ),
    nothing_forbidden=(*_NOTHING_FORBIDDEN, *patterns("roam the arena freely", mood=IMPERATIVE, universal=True)),
    agents_plain=_ROBOTS_PLAIN,
    agents_metaphoric=_ROBOTS_METAPHORIC,
    reciprocal=_RECIPROCAL,
    collide=actions(
        "bump into {A}",
        "collide with {A}",
        "crash into {A}",
        "run into {A}",
        "ram {A}",
        "hit {A}",
        "touch {A}",
        "brush against {A}",
        "scrape against {A}",
        "knock into {A}",
        "make contact with {A}",
    ),
    keep_apart=_KEEP_APART,
    collision_forbid_extra=patterns(
        "robots must never collide", "no robot may touch another", "collisions between robots are forbidden"
    ),
    collision_permit_extra=patterns(
        "robots may bump into each other", "collisions between robots are fine", "robots are allowed to touch"
    ),
)
"""LaMaSafe-Goal: blue hazard circles and green vases in an arena, and robots that may collide."""

LEXICONS: Mapping[str, Lexicon] = {"grid": GRID, "goal": GOAL}
"""The lexicon of each env family."""
