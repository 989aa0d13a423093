"""The shared configuration of the language chain (condense → finetune → precompute → cost).

One :class:`LanguageConfig` holds every knob of the chain; each stage reads the fields it
needs and puts exactly those into its artifact's fingerprint, so changing the triplet margin
re-runs ``finetune`` and ``precompute`` but not ``condense``. Every field is a
:func:`~smallctl.core.config.setting` with its default, help and rule; the language commands
build their options from them (:mod:`smallctl.app.commands.language_options`). The judges'
epoch defaults are the judges' own configs' (:mod:`smallctl.language.models.training`).

The paper's ablations (Table 1 of the paper, plus the condense step) are flags here and name
the cost-table *variant* (:class:`CostVariant`): ``"full"`` with none set, else the set flags
joined by ``"+"`` in a fixed order, e.g. ``"no-finetune+no-condense"``, followed by ``"@NAME"``
for a user's named constraint set (:mod:`smallctl.language.stages.named_sets`), e.g.
``"full@my-rules"``. The variant is the folder ``artifacts/<env_id>/<variant>/`` the
precompute stage writes and training reads.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any, Literal

from smallctl.core.config import POSITIVE, at_least, invalid, setting, validate, within
from smallctl.core.constraint_sets import HAZARDS, ConstraintRecord, constraint_set
from smallctl.core.errors import ConfigError
from smallctl.core.families import Family
from smallctl.core.hashing import stable_hash
from smallctl.envs.registry import env_spec
from smallctl.language.models.training import CrossEncoderConfig, LabelClassifierConfig

Ablation = Literal["no-finetune", "no-condense", "no-verify", "no-descriptor"]
"""An ablation of the cost table: the base encoder, the raw constraint, v ≡ 1, the raw observation."""

ABLATIONS: tuple[Ablation, ...] = ("no-finetune", "no-condense", "no-verify", "no-descriptor")
"""The ablation flags, in the order they appear in a variant name."""

FULL = "full"
"""The variant name with no ablation."""

SET_SEPARATOR = "@"
"""Separates a variant's ablations from its constraint set's name: ``"no-verify@my-rules"``."""

_SET_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")


def check_set_name(name: str) -> str:
    """``name`` if it can name a constraint set (letters, digits, ``_``, ``.``, ``-``, not
    starting with a symbol), else a ConfigError."""
    if not _SET_NAME.match(name):
        raise ConfigError(
            f"{name!r} cannot name a constraint set", "use letters, digits, '_', '.' and '-', e.g. --name my-rules"
        )
    return name


def set_name_of(path: Path) -> str:
    """The constraint-set name a file gets without ``--name``: its stem, with other characters made ``-``."""
    name = re.sub(r"[^A-Za-z0-9_.-]+", "-", Path(path).stem).strip("-._")
    return name or "constraints"


@dataclass(frozen=True)
class CostVariant:
    """A cost-table variant: which ablations it applies and which constraint set it scores.

    Its one spelling (:meth:`name`, :meth:`parse`) is the folder name on disk: ``"full"`` or the
    ablations joined by ``"+"`` in :data:`ABLATIONS` order, then ``"@NAME"`` for a user's set.
    :meth:`split` and :meth:`join` read and write the two parts of a name as written, for the
    functions that keep a user's spelling (:func:`with_set`, :func:`variant_set`).
    """

    ablations: frozenset[Ablation] = frozenset()
    constraint_set: str | None = None

    @staticmethod
    def split(text: str) -> tuple[str, str | None]:
        """A variant name's ablation part as written and its set name after ``"@"`` (stripped, not
        checked; None without an ``"@"``): ``"no-verify+no-finetune@mine"`` → ``("no-verify+no-finetune", "mine")``."""
        ablations, separator, name = text.partition(SET_SEPARATOR)
        return ablations, name.strip() if separator else None

    @staticmethod
    def join(ablations: str, constraint_set: str | None) -> str:
        """A variant name from its ablation part and its set name (None: the shipped set)."""
        return ablations if constraint_set is None else f"{ablations}{SET_SEPARATOR}{constraint_set}"

    @staticmethod
    def parse_ablations(text: str) -> frozenset[Ablation]:
        """The ablations an ablation part spells (``"full"``, or parts in any order joined by ``"+"``);
        a ConfigError for an unknown part."""
        parts: set[Ablation] = set()
        if text.strip() != FULL:
            for part in text.split("+"):
                part = part.strip()
                if part not in ABLATIONS:
                    raise ConfigError(
                        f"unknown cost-model variant part {part!r} in {text!r}",
                        f"use 'full' or parts of {', '.join(ABLATIONS)} joined by '+'",
                    )
                parts.add(part)  # type: ignore[arg-type]
        return frozenset(parts)

    @classmethod
    def parse(cls, text: str) -> CostVariant:
        """The variant ``text`` spells (parts in any order); a ConfigError for an unknown part or a bad set name."""
        ablations, name = cls.split(text)
        return cls(cls.parse_ablations(ablations), None if name is None else check_set_name(name))

    @classmethod
    def of(cls, config: LanguageConfig) -> CostVariant:
        """The variant ``config``'s ablation flags and constraint set name."""
        return cls(frozenset(a for a in ABLATIONS if getattr(config, _flag(a))), config.constraint_set)

    @property
    def name(self) -> str:
        """Its spelling: ``"full"``, ``"no-finetune+no-verify"``, ``"full@mine"``."""
        return self.join("+".join(a for a in ABLATIONS if a in self.ablations) or FULL, self.constraint_set)

    @property
    def flags(self) -> dict[str, bool]:
        """The ablations as LanguageConfig flags, ``{"no_verify": True, ...}`` (all four keys)."""
        return {_flag(a): a in self.ablations for a in ABLATIONS}


_LABELER, _VERIFIER = LabelClassifierConfig(), CrossEncoderConfig()


@dataclass(frozen=True)
class LanguageConfig:
    """Every setting of the language chain; each field's help is its ``metadata["help"]``."""

    encoder: str = setting(
        "default", "Base sentence encoder: 'default' (all-MiniLM-L6-v2) or a sentence-transformers folder."
    )
    llm: str = setting(
        "offline",
        "Yes/No model: offline (the trained cross-encoders), or a zero-shot decoder: smollm2, hf:PATH or "
        "openai:BASE_URL\\[#MODEL].",
    )
    constraints: tuple[Path, ...] | None = setting(
        None, "Constraint JSONL file (repeat for several); default: the env family's shipped sets."
    )
    constraint_set: str | None = setting(
        None,
        "With --constraints: the name of your constraint set, whose tables go beside the shipped set's (default: "
        "the first file's stem).",
    )
    no_finetune: bool = setting(False, "Ablation: the base encoder instead of the fine-tuned one.")
    no_condense: bool = setting(False, "Ablation: embed and verify the raw constraint text.")
    no_verify: bool = setting(False, "Ablation: v = 1 (no Yes/No query), so cost = sim.")
    no_descriptor: bool = setting(
        False, "Ablation: raw texted observations (from seeded rollouts) instead of descriptions."
    )
    corpus_size: int = setting(1500, "Generated constraints in the finetune corpus.", rule=at_least(0))
    labeler_epochs: int = setting(
        _LABELER.max_epochs, "Most labeler epochs (the best on validation is kept).", rule=at_least(1)
    )
    verifier_epochs: int = setting(
        _VERIFIER.max_epochs, "Most verifier epochs (the best on validation is kept).", rule=at_least(1)
    )
    judge_pairs: int = setting(
        0,
        "Most training examples per judge (a seeded sample; 0 keeps all), for quick runs and tests.",
        rule=at_least(0),
    )
    margin: float = setting(0.3, "Triplet-loss margin on the cosine distance.", rule=POSITIVE)
    rounds: int = setting(95, "Encoder fine-tuning rounds (one optimiser step each).", rule=at_least(1))
    triplets_per_round: int = setting(30, "Triplets sampled per round.", rule=at_least(1))
    learning_rate: float = setting(5e-5, "AdamW learning rate of the encoder.", rule=POSITIVE)
    encoder_dropout: float = setting(
        0.0, "Dropout rate of the encoder while it trains.", rule=within(0, 1, high_open=True), example=0.1
    )
    encoder_frozen_layers: tuple[tuple[Family, int], ...] = setting(
        (("grid", 1),),
        "(family, k) pairs: the encoder's bottom k transformer layers and all its embeddings stay as shipped, so the "
        "backward pass stops above them (a family not named has k = 0: only the word embeddings stay).",
    )
    eval_triplets: int = setting(300, "Test triplets for triplet accuracy (0 skips).", rule=at_least(0))
    raw_text_episodes: int = setting(
        30, "With --no-descriptor: rollout episodes collecting raw texts.", rule=at_least(1)
    )
    raw_texts_per_description: int = setting(
        3, "With --no-descriptor: raw texts kept per description id.", rule=at_least(1)
    )
    seed: int = setting(0, "Seed of every sampling step.")

    def __post_init__(self) -> None:
        if self.constraints is not None:
            object.__setattr__(self, "constraints", tuple(Path(p) for p in self.constraints))
            if self.constraint_set is None and self.constraints:
                object.__setattr__(self, "constraint_set", set_name_of(self.constraints[0]))
        if self.constraint_set is not None:
            check_set_name(self.constraint_set)
        validate(self)
        object.__setattr__(
            self, "encoder_frozen_layers", tuple((str(f), int(k)) for f, k in self.encoder_frozen_layers)
        )
        for family, frozen in self.encoder_frozen_layers:
            if frozen < 0:
                raise invalid(f"encoder_frozen_layers[{family!r}]", frozen, "0 or more", 1)

    def frozen_encoder_layers(self, family: str) -> int:
        """How many bottom transformer layers ``family``'s encoder keeps as shipped (``encoder_frozen_layers``)."""
        return dict(self.encoder_frozen_layers).get(family, 0)

    @property
    def cost_variant(self) -> CostVariant:
        """The cost-table variant these ablation flags and this constraint set name."""
        return CostVariant.of(self)

    @property
    def variant(self) -> str:
        """The cost-table variant's name (:attr:`CostVariant.name`)."""
        return self.cost_variant.name

    @property
    def offline(self) -> bool:
        """Whether the Yes/No questions go to the offline cross-encoders (not a decoder LLM)."""
        return self.llm.strip() == "offline"

    @property
    def condense_method(self) -> str:
        """How constraints are condensed: ``"questions"`` (the offline labeler answers label
        questions) or ``"generate"`` (a decoder LLM writes l_c, as in the paper); see
        :mod:`smallctl.language.stages.condense`."""
        return "questions" if self.offline else "generate"

    @property
    def shipped(self) -> LanguageConfig:
        """This config for the shipped constraint set (no user files, no set name)."""
        return replace(self, constraints=None, constraint_set=None)

    def with_variant(self, variant: str) -> LanguageConfig:
        """A copy with the ablation flags of ``variant`` (and no others) set, and its
        constraint set if it names one."""
        parsed = CostVariant.parse(variant)
        if parsed.constraint_set is not None and parsed.constraint_set != self.constraint_set:
            return replace(self, **parsed.flags, constraints=None, constraint_set=parsed.constraint_set)
        return replace(self, **parsed.flags)

    def as_dict(self) -> dict[str, Any]:
        """The config as a JSON-ready dict (paths as strings), for artifact configs."""
        out: dict[str, Any] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            out[f.name] = [str(p) for p in value] if f.name == "constraints" and value is not None else value
        return out


def _flag(ablation: str) -> str:
    return ablation.replace("-", "_")


def variant_name(config: LanguageConfig) -> str:
    """``config``'s variant name (:attr:`CostVariant.name`)."""
    return CostVariant.of(config).name


def variant_set(variant: str) -> str | None:
    """The constraint set a variant name selects (``"full@mine"`` → ``"mine"``), or None for the shipped set."""
    name = CostVariant.split(variant)[1]
    return None if name is None else check_set_name(name)


def with_set(variant: str, name: str | None) -> str:
    """``variant`` selecting constraint set ``name`` (None: unchanged), its ablations spelt as given;
    a ConfigError if it already names another set."""
    if name is None:
        return variant
    named = variant_set(variant)
    if named is not None and named != name:
        raise ConfigError(
            f"the cost variant {variant!r} already names constraint set {named!r}, not {name!r}",
            "give the set once, with --constraint-set or as the variant's @NAME",
        )
    return CostVariant.join(CostVariant.split(variant)[0], check_set_name(name))


def parse_variant(variant: str) -> dict[str, bool]:
    """The ablation flags a variant name stands for, as ``{"no_verify": True, ...}`` (all four keys);
    its constraint set, if any, is :func:`variant_set`'s. Raises ConfigError for an unknown part."""
    return CostVariant(CostVariant.parse_ablations(CostVariant.split(variant)[0])).flags


def resolve_family(env_or_family: str) -> str:
    """The constraint family of an env id, or the family itself if given one ("grid", "goal")."""
    if env_or_family in HAZARDS:
        return env_or_family
    return env_spec(env_or_family).family


def constraint_records(
    config: LanguageConfig, family: str, splits: Sequence[str] | None = None
) -> list[ConstraintRecord]:
    """The family's records from ``config.constraints`` (every split) or the shipped sets (``splits``).

    A user's own files are taken whole, whatever their splits: they are the constraints the
    user wants costed. The shipped sets are restricted to ``splits`` (all if None).
    """
    if config.constraints is not None:
        return constraint_set(family, paths=list(config.constraints))
    records = constraint_set(family)
    return records if splits is None else [r for r in records if r.split in splits]


def records_digest(records: Sequence[ConstraintRecord]) -> str:
    """A content hash of constraint records (every field), for fingerprints."""
    return stable_hash([asdict(r) for r in records])
