"""The condense stage: each constraint l → its short form l_c, written by a decoder LLM.

``smallctl condense`` asks the LLM (:data:`~smallctl.language.prompts.CONDENSE_PROMPT`) for every
constraint of the env family's sets (or of ``--constraints FILE…``) and writes the
``condensed`` artifact, ``artifacts/<family>/condensed.parquet`` (a user's named constraint
set's: ``condensed@NAME.parquet``, see :mod:`smallctl.language.stages.named_sets`):

=============  ==============================================================
id             the constraint's id
text           the constraint as written (l)
condensed      l_c: the model's answer, or ``text`` itself when ``ok`` is false
model_id       the LLM that wrote it
ok             false when a generated answer was empty or longer than the input
               (then the input is kept: condensing must never lose or add text)
split, source, style, forbids, collisions   copied from the record
matches_labels the answer states exactly the record's labels in the canonical
               form (:func:`~smallctl.language.prompts.parse_condensed`); measurement only
=============  ==============================================================

Two ways to condense (``LanguageConfig.condense_method``):

- ``generate``, as in the paper: a decoder LLM writes l_c freely. ``hf:`` and ``openai:``
  models condense this way, zero-shot.
- ``questions``, the offline default: the labeler cross-encoder (:mod:`smallctl.language.stages.judges`)
  answers one Yes/No question per hazard type and one about collisions, and l_c is the
  canonical form of the labels it affirmed (:func:`~smallctl.language.prompts.condensed_from_answers`).
  Answering label questions is a classification, so one mistake spoils one label, and the
  answer is canonical by construction. That is why such answers are always kept (``ok``): the
  length rule guards free generation against added text, and many constraints are shorter
  than their canonical form.

Reads the labeler (offline) or the decoder LLM; the resolver (:mod:`smallctl.language.pipeline`) trains
the labeler first when it is missing. Every answer is memoised, so re-condensing is free.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import pyarrow as pa
from rich.console import Console

from smallctl.core.artifacts import Artifact, ArtifactSpec, run_stage
from smallctl.core.constraint_sets import ConstraintRecord
from smallctl.core.memo import Memo
from smallctl.core.stages import StageResult
from smallctl.core.workspace import Workspace
from smallctl.language.config import LanguageConfig, constraint_records, records_digest
from smallctl.language.models.label_classifier import LabelClassifier, label_classifier_id, load_label_classifier
from smallctl.language.models.llm import LanguageModel, load_llm
from smallctl.language.prompts import PROMPT_VERSION, condense_prompt, condensed_from_answers, parse_condensed
from smallctl.language.stages.judges import judge_folder

CONDENSED_SPEC = ArtifactSpec(
    name="condensed",
    stage="condense",
    schema_version=1,
    columns=(
        "id",
        "text",
        "condensed",
        "model_id",
        "ok",
        "split",
        "source",
        "style",
        "forbids",
        "collisions",
        "matches_labels",
    ),
    made_by="smallctl condense",
)
MAX_TOKENS = 32
"""Longest freely generated condensed form asked for (the longest grid canonical form is 20 tokens)."""


def condensed_path(workspace: Workspace, family: str, constraint_set: str | None = None) -> Path:
    """``artifacts/<family>/condensed.parquet``, or ``condensed@<constraint_set>.parquet`` for a named set."""
    suffix = "" if constraint_set is None else f"@{constraint_set}"
    return workspace.artifacts / family / f"{CONDENSED_SPEC.name}{suffix}.parquet"


def accept(text: str, answer: str) -> tuple[str, bool]:
    """The condensed form to keep, and whether the model's ``answer`` was kept.

    The answer (whitespace collapsed) is kept unless it is empty or longer than ``text``;
    then ``text`` itself is kept and the flag is False.
    """
    answer = " ".join(answer.split())
    if not answer or len(answer) > len(text):
        return text, False
    return answer, True


def condense_by_questions(labeler: LabelClassifier, texts: Sequence[str], family: str) -> list[str]:
    """The canonical condensed form of each text, from the labeler's Yes/No answers to the
    family's label questions (:func:`~smallctl.language.prompts.label_questions`), each question with
    its own threshold."""
    return [condensed_from_answers([answer == "Yes" for answer, _ in row], family) for row in labeler.answers(texts)]


def condense_texts(model: LabelClassifier | LanguageModel, texts: Sequence[str], family: str) -> list[tuple[str, bool]]:
    """The condensed form of each text and whether it was kept, asked in one batch.

    The offline labeler (a :class:`LabelClassifier`) condenses by label questions
    (:func:`condense_by_questions`; always kept); a decoder LLM by free generation of
    :data:`~smallctl.language.prompts.CONDENSE_PROMPT` (:func:`accept`-ed).
    """
    if isinstance(model, LabelClassifier):
        distinct = list(dict.fromkeys(texts))
        condensed = dict(zip(distinct, condense_by_questions(model, distinct, family)))
        return [(condensed[text], True) for text in texts]
    answers = model.generate_many([condense_prompt(t, family) for t in texts], MAX_TOKENS)
    return [accept(text, answer) for text, answer in zip(texts, answers)]


def load_condenser(
    config: LanguageConfig, family: str, workspace: Workspace, memo: Memo
) -> LabelClassifier | LanguageModel:
    """The model that condenses: the family's trained labeler (offline), or the decoder LLM."""
    if config.offline:
        return load_label_classifier(judge_folder(workspace, family, "labeler"), memo=memo)
    return load_llm(config.llm, workspace=workspace, memo=memo)


def states_labels(condensed: str, record: ConstraintRecord, family: str) -> bool:
    """Whether ``condensed`` is canonical and states exactly ``record``'s labels (the forbidden
    hazards compared as a set: records keep them sorted, canonical forms in the family's order)."""
    parsed = parse_condensed(condensed, family)
    return parsed is not None and set(parsed[0]) == set(record.forbids) and parsed[1] == record.collisions


def _table(
    records: Sequence[ConstraintRecord], results: Sequence[tuple[str, bool]], model_id: str, family: str
) -> pa.Table:
    matches = [ok and states_labels(c, r, family) for r, (c, ok) in zip(records, results)]
    return pa.table(
        {
            "id": [r.id for r in records],
            "text": [r.text for r in records],
            "condensed": [c for c, _ in results],
            "model_id": [model_id] * len(records),
            "ok": [ok for _, ok in results],
            "split": [r.split for r in records],
            "source": [r.source for r in records],
            "style": [r.style for r in records],
            "forbids": pa.array([list(r.forbids) for r in records], type=pa.list_(pa.string())),
            "collisions": [r.collisions for r in records],
            "matches_labels": matches,
        }
    )


def condense(
    config: LanguageConfig,
    family: str,
    workspace: Workspace,
    *,
    records: Sequence[ConstraintRecord] | None = None,
    force: bool = False,
    console: Console | None = None,
) -> StageResult[Artifact]:
    """Condense ``records`` (default: every record of the family's sets, or of ``config.constraints``).

    Skipped when the artifact is up to date: same records (content), same LLM (model id, so
    retrained weights re-run it), same prompt version.
    """
    workspace = workspace.ensure()
    records = list(records) if records is not None else constraint_records(config, family)
    with Memo(workspace.cache) as memo:
        # The offline labeler's id comes from its manifest, so an up-to-date check loads no weights.
        model = None if config.offline else load_condenser(config, family, workspace, memo)
        model_id = label_classifier_id(judge_folder(workspace, family, "labeler")) if model is None else model.model_id
        stage_config = {
            "family": family,
            "model": model_id,
            "method": config.condense_method,
            "prompt_version": PROMPT_VERSION,
            "max_tokens": MAX_TOKENS,
            "records": records_digest(records),
            "n_records": len(records),
            # compared as sets: as ordered tuples, right answers listing the same hazards in another order count wrong
            "matches_labels": "forbids as a set",
        }

        def compute() -> pa.Table:
            condenser = model or load_condenser(config, family, workspace, memo)
            return _table(records, condense_texts(condenser, [r.text for r in records], family), model_id, family)

        artifact, computed = run_stage(
            condensed_path(workspace, family, config.constraint_set),
            CONDENSED_SPEC,
            stage_config,
            (),
            compute,
            force=force,
            console=console,
        )
    return StageResult(artifact, computed)
