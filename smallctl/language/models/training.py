"""How the offline judges are trained, and what training them measured.

Both judges start from the shipped all-MiniLM-L6-v2 weights with a fresh head and keep the
epoch best on the finetune corpus's validation part. :class:`TrainingSettings` holds what their
training shares; :class:`LabelClassifierConfig` (the labeler,
:mod:`smallctl.language.models.label_classifier`) and :class:`CrossEncoderConfig` (the
verifiers, :mod:`smallctl.language.models.cross_encoder`) add their own defaults and fields.
Both write one :class:`TrainingReport`. The reasons behind the defaults are in
``docs/decisions.md``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from smallctl.core.config import POSITIVE, Validated, at_least, redefault, setting, within
from smallctl.language.models.encoder import DEFAULT_LAYERS


@dataclass(frozen=True)
class TrainingSettings(Validated):
    """What training either judge takes: epochs, batches, learning rate, layers, dropout, seed."""

    max_epochs: int = setting(
        2, "Epochs trained at most; the epoch kept is the one best on validation.", rule=at_least(1)
    )
    batch_size: int = setting(32, "Examples per optimiser step.", rule=at_least(1))
    learning_rate: float = setting(
        5e-5, "Peak AdamW learning rate (linear warm-up, then linear decay to zero).", rule=POSITIVE
    )
    max_length: int = setting(64, "Longest example kept, in tokens (longer ones are truncated).", rule=at_least(8))
    trainable_layers: int = setting(
        DEFAULT_LAYERS,
        "How many of the top transformer layers are trained; the embeddings and the layers below stay as shipped, "
        "so the backward pass stops at the lowest trained layer.",
        rule=at_least(0),
    )
    dropout: float = setting(
        0.0, "Dropout rate while training (MiniLM ships with 0.1).", rule=within(0, 1, high_open=True), example=0.1
    )
    length_pool: int = setting(
        8,
        "Batches per length-sorted pool (smallctl.language.models.batching): each batch holds examples of similar "
        "length, so little of it is padding; 1 gives plain random batches.",
        rule=at_least(1),
    )
    seed: int = setting(0, "Seeds the head's initialisation and the batch order.")


@dataclass(frozen=True)
class LabelClassifierConfig(TrainingSettings):
    """How the labeler is trained: 4 epochs at 3e-4, all 6 layers."""

    max_epochs: int = redefault(TrainingSettings, "max_epochs", 4)
    learning_rate: float = redefault(TrainingSettings, "learning_rate", 3e-4)


@dataclass(frozen=True)
class CrossEncoderConfig(TrainingSettings):
    """How a cross-encoder is trained (each family's verifier size and learning rate:
    :class:`smallctl.language.stages.judges.JudgeConfig`)."""

    warmup_ratio: float = setting(0.1, "Share of the steps spent warming up the learning rate.")
    layers: int = setting(
        DEFAULT_LAYERS,
        "How many of MiniLM-L6's 6 transformer layers the model keeps, from the bottom "
        "(smallctl.language.models.encoder.keep_lower_layers); the rest are dropped, so every pass is cheaper.",
        rule=within(1, DEFAULT_LAYERS),
    )


@dataclass
class TrainingReport:
    """What training a judge measured.

    Attributes:
        epoch: The epoch kept (1-based).
        thresholds: Per question group, the Yes threshold on p_yes chosen on validation.
        validation: Per epoch (1-based, as a string key for JSON), per group, the validation
            balanced accuracy at that group's chosen threshold; the labeler adds ``"exact"``,
            the share of constraints with every answer right.
        losses: The logged training losses (the labeler's every step, a cross-encoder's every
            ``log_every`` steps).
        train_examples: Training examples per epoch (constraints for the labeler, pairs for a
            verifier).
        validation_examples: Validation examples scored after each epoch.
        seconds: Wall-clock seconds of training and of validation scoring.
    """

    epoch: int = 0
    thresholds: dict[str, float] = field(default_factory=dict)
    validation: dict[str, dict[str, float]] = field(default_factory=dict)
    losses: list[float] = field(default_factory=list)
    train_examples: int = 0
    validation_examples: int = 0
    seconds: dict[str, float] = field(default_factory=dict)

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> TrainingReport:
        """The report stored as ``values``; reports written before the two judges shared this
        type name their counts ``train_pairs``/``validation_pairs`` or ``train_constraints``."""
        renamed = {"train_pairs": "train_examples", "train_constraints": "train_examples"}
        renamed["validation_pairs"] = "validation_examples"
        return cls(**{renamed.get(key, key): value for key, value in values.items()})
